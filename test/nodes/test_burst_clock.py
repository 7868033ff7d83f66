"""BurstClock (fish_twin.nodes.stamps): one clock read per drained burst, fresh after end_burst or max age."""

from __future__ import annotations

import time
from types import SimpleNamespace

from fish_twin.nodes.stamps import BurstClock


class CountingClock:
    """Stands for a node's clock: each read returns the next value and is counted."""

    def __init__(self) -> None:
        self.reads = 0

    def now(self) -> SimpleNamespace:
        self.reads += 1
        return SimpleNamespace(nanoseconds=1_000 * self.reads)


def _node(clock: CountingClock) -> SimpleNamespace:
    return SimpleNamespace(get_clock=lambda: clock)


def test_a_burst_shares_one_read_and_the_next_burst_reads_again() -> None:
    clock = CountingClock()
    burst = BurstClock(_node(clock), max_age_s=60.0)
    first = [burst.now_ns() for _ in range(50)]
    assert first == [1_000] * 50 and clock.reads == 1
    burst.end_burst()
    assert burst.now_ns() == 2_000 and clock.reads == 2


def test_a_value_older_than_max_age_is_read_again_without_end_burst() -> None:
    clock = CountingClock()
    burst = BurstClock(_node(clock), max_age_s=1e-3)
    assert burst.now_ns() == 1_000
    time.sleep(5e-3)                      # messages handled outside the executor: no end_burst
    assert burst.now_ns() == 2_000
