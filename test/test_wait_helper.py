"""The tests' progress-bounded wait (waiting.until_done_or_stalled), without a graph."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

from .waiting import until_done_or_stalled


def fake_spin(tick: Callable[[], None]) -> Callable[[Callable[[], Any], float], bool]:
    """A ``spin(predicate, timeout_s)`` that delivers one 'message' (``tick``) per 10 ms."""
    def spin(predicate: Callable[[], Any], timeout_s: float) -> bool:
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            if predicate():
                return True
            tick()
            time.sleep(0.01)
        return bool(predicate())
    return spin


def test_a_slow_reader_that_keeps_catching_up_is_waited_for_past_the_stall_time() -> None:
    got = [0]
    spin = fake_spin(lambda: got.__setitem__(0, got[0] + 1))
    t0 = time.monotonic()
    assert until_done_or_stalled(spin, lambda: got[0] >= 150, lambda: got[0], stall_s=0.3, cap_s=10)
    assert time.monotonic() - t0 > 0.3 * 3             # ~1.5 s: far past stall_s, since it progressed


def test_a_reader_without_progress_fails_after_the_stall_time_and_a_costly_check_is_polled() -> None:
    got, checks = [0], [0]
    def done() -> bool:
        checks[0] += 1
        return False
    spin = fake_spin(lambda: got.__setitem__(0, min(got[0] + 1, 20)))       # stops at 20
    t0 = time.monotonic()
    assert not until_done_or_stalled(spin, done, lambda: got[0], stall_s=0.4, cap_s=10, costly=True)
    took = time.monotonic() - t0
    assert 0.4 < took < 5.0                            # not the 10 s cap
    assert checks[0] <= took / 0.5 + 2                 # every 0.5 s, not per message (~100 messages)


def test_the_cap_bounds_a_reader_that_never_gets_there() -> None:
    got = [0]
    spin = fake_spin(lambda: got.__setitem__(0, got[0] + 1))
    t0 = time.monotonic()
    assert not until_done_or_stalled(spin, lambda: False, lambda: got[0], stall_s=5, cap_s=0.6)
    assert time.monotonic() - t0 < 4.0
