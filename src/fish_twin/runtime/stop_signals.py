"""Stop signals (SIGINT/SIGTERM) that are recorded, never raised in the middle of work.

Python's default SIGINT handler raises ``KeyboardInterrupt`` at whatever bytecode runs next; in
the middle of writing a bag record that leaves a half-written record behind. Long-running
loops (``fish-twin simulate --bag``) and the nodes' ``main()`` therefore install handlers that
only record the signal, and stop at a point of their choosing.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

__all__ = ["StopRequest", "deferred_stop", "record_stop_signals"]

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


class StopRequest:
    """Which stop signals arrived (``requested`` is true after the first)."""

    def __init__(self) -> None:
        self.signals: list[int] = []

    @property
    def requested(self) -> bool:
        """True once SIGINT or SIGTERM arrived."""
        return bool(self.signals)

    def _handler(self, signum: int, _frame: Any) -> None:
        self.signals.append(signum)


def record_stop_signals() -> StopRequest:
    """Install recording handlers for SIGINT and SIGTERM for the rest of the process."""
    stop = StopRequest()
    for sig in STOP_SIGNALS:
        signal.signal(sig, stop._handler)
    return stop


@contextmanager
def deferred_stop() -> Iterator[StopRequest]:
    """Within the block SIGINT/SIGTERM only set ``requested``; the old handlers come back after.

    Outside the main thread (where handlers cannot be installed) it records nothing.
    """
    stop = StopRequest()
    if threading.current_thread() is not threading.main_thread():
        yield stop
        return
    previous = {sig: signal.signal(sig, stop._handler) for sig in STOP_SIGNALS}
    try:
        yield stop
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
