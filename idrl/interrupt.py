"""Reliable Ctrl-C and `kill`: a stop request is remembered, not only raised.

Python raises KeyboardInterrupt wherever the main thread happens to be; inside a finalizer (h5py
runs many) the exception is printed and swallowed, and a run would carry on. The handler here also
records the request, and long loops call `check()` at safe points, so the run always stops, and the
atomic writers remove their temporary folders on the way out.
"""

from __future__ import annotations

import signal
import threading
from types import FrameType

_requested = threading.Event()


def check() -> None:
    """Raise KeyboardInterrupt if a stop was requested since `install()`."""
    if _requested.is_set():
        raise KeyboardInterrupt


def _handler(signum: int, frame: FrameType | None) -> None:
    _requested.set()
    raise KeyboardInterrupt


def install() -> None:
    """Route SIGINT and SIGTERM through the handler (also where a parent had SIGINT ignored)."""
    _requested.clear()
    signal.signal(signal.SIGINT, _handler)
    signal.signal(signal.SIGTERM, _handler)
