"""A progress-bounded wait for the tests (no ROS here: the spin is passed in)."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any


def _never() -> bool:
    return False


def until_done_or_stalled(spin: Callable[[Callable[[], Any], float], bool], done: Callable[[], Any],
                          progress: Callable[[], Any], stall_s: float = 5.0, cap_s: float = 60.0,
                          costly: bool = False) -> bool:
    """Wait (``spin(predicate, timeout_s)``, e.g. ``TwinClient.spin_until``) until ``done()``, for as
    long as ``progress()`` keeps changing: a reader in this test process that takes every message in
    Python falls seconds behind its DDS reader beside a CPU hog (a clean CI run: 7160 of 17193 states
    after 10 s, none lost), and is given the time while it catches up. One that makes no progress for
    ``stall_s`` [s], or has not got there in ``cap_s`` [s], fails. A ``costly`` ``done`` (one that scans
    what was received) is checked every 0.5 s, not after each message: checked per message, it would
    itself keep the reader behind."""
    deadline = time.monotonic() + cap_s
    seen, since = progress(), time.monotonic()
    while time.monotonic() < deadline:
        if spin(_never if costly else done, min(0.5, max(0.0, deadline - time.monotonic()))) or (costly and done()):
            return True
        now = progress()
        if now != seen:
            seen, since = now, time.monotonic()
        elif time.monotonic() - since > stall_s:
            break
    return bool(done())
