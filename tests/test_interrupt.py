"""The stop protocol's counting of signals (idrl.interrupt), with real signals to this process."""

from __future__ import annotations

import os
import signal
from collections.abc import Iterator

import pytest

from idrl import interrupt


@pytest.fixture
def handlers() -> Iterator[None]:
    """idrl's handlers for SIGINT and SIGTERM during the test; pytest's own (and a clear state) after."""
    saved = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    interrupt.install()
    try:
        yield
    finally:
        interrupt.install()  # clears the request and the signal count
        for s, handler in saved.items():
            signal.signal(s, handler)


def _signal(sig: signal.Signals = signal.SIGINT) -> None:
    """Send `sig` to this process; its Python handler runs at once (before the next bytecode)."""
    os.kill(os.getpid(), sig)


def test_a_signal_after_the_programs_own_request_is_still_a_first_one(handlers: None) -> None:
    """A sweep's worker is asked to stop twice by one Ctrl-C: by its own signal and by the sweep's
    stop flag, whichever comes first. The flag's `request()` first must not turn the signal into a
    second one, which would stop the cell at once, without its checkpoint (a race seen under load)."""
    with interrupt.cooperative():
        interrupt.request()  # the sweep's flag, read by a watcher thread, came first
        try:
            _signal()  # the worker's own Ctrl-C: deferred like any first one
        except KeyboardInterrupt:
            pytest.fail("a first signal after request() stopped at once")
        assert interrupt.requested()
        with pytest.raises(KeyboardInterrupt):
            interrupt.check()  # the loop's next safe point stops it


def test_a_second_signal_stops_at_once(handlers: None) -> None:
    with interrupt.cooperative():
        _signal(signal.SIGTERM)
        with interrupt.shielded():
            interrupt.check()  # an evaluation under way is not cut short by a first one
            with pytest.raises(KeyboardInterrupt):
                _signal()


def test_a_signal_outside_a_cooperative_section_stops_at_once(handlers: None) -> None:
    with pytest.raises(KeyboardInterrupt):
        _signal()


def test_install_clears_a_past_stop_unless_asked_to_keep_it(handlers: None) -> None:
    with interrupt.cooperative():
        _signal()
        interrupt.install(clear=False)  # a worker handed its next cell after being asked to stop
        assert interrupt.requested()
        with pytest.raises(KeyboardInterrupt):
            _signal()  # still its second signal
        interrupt.install()
        assert not interrupt.requested()
        _signal()  # a fresh run's first
        assert interrupt.requested()
