"""Reliable Ctrl-C and `kill` during long writes.

Python raises KeyboardInterrupt wherever the main thread happens to be; inside a finalizer (h5py
runs many) the exception is printed and swallowed, and the run would carry on. Inside a
`cooperative()` section the handler therefore only records the request, and the section's loops
call `check()` at safe points, which raises; the atomic writers then remove their temporary
folders on the way out. A second signal, or one outside such a section, raises at once; a stop
requested by the program (`request()`) does not count as a signal, so a signal that reaches a
process after its own request, or races it (a Ctrl-C reaches a sweep's worker as a signal and as
the sweep's stop flag), is still a first one.
Inside a `shielded()` part (every evaluation: a training run's validation, a filing's) `check()`
lets a request wait for the next safe point after it, so that a stop never cuts them short.
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator
from types import FrameType

_requested = threading.Event()
_signalled = False  # a first signal came (a second one raises at once)
_depth = 0
_shields = 0


def check() -> None:
    """Raise KeyboardInterrupt if a stop was requested (outside a `shielded()` part)."""
    if _requested.is_set() and not _shields:
        raise KeyboardInterrupt


def request() -> None:
    """Ask for a stop from the program itself (a sweep's time limit), as a first signal inside a
    cooperative section does: the loops stop at their next safe point. Any thread may call it."""
    _requested.set()


def requested() -> bool:
    """Whether a stop was requested (for loops that first reach a safe point of their own)."""
    return _requested.is_set()


@contextlib.contextmanager
def cooperative() -> Iterator[None]:
    """A section whose loops call `check()`: a first signal is deferred to the next check."""
    global _depth
    _depth += 1
    try:
        yield
    finally:
        _depth -= 1


@contextlib.contextmanager
def shielded() -> Iterator[None]:
    """A part that a requested stop waits for: `check()` inside it does not raise (a signal outside
    a cooperative section, or a second one, still does)."""
    global _shields
    _shields += 1
    try:
        yield
    finally:
        _shields -= 1


def cooperate() -> None:
    """Make the rest of the process one `cooperative()` section, the handler installed: for a pool's
    worker, which a signal may reach between its tasks, where raising would kill it (and the pool)."""
    global _depth
    install(clear=False)
    _depth += 1


def _handler(signum: int, frame: FrameType | None) -> None:
    global _signalled
    if _depth and not _signalled:
        _signalled = True
        _requested.set()
        return
    raise KeyboardInterrupt


def install(clear: bool = True) -> None:
    """Route SIGINT and SIGTERM through the handler (also where a parent had SIGINT ignored).

    `clear=False` keeps a stop already requested: a sweep's worker process that was asked to stop
    stops the next cell it is handed too. Only the main thread can take signals; elsewhere a no-op.
    """
    global _signalled
    if threading.current_thread() is not threading.main_thread():
        return
    if clear:
        _requested.clear()
        _signalled = False
    signal.signal(signal.SIGINT, _handler)
    signal.signal(signal.SIGTERM, _handler)
