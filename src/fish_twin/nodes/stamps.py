"""Message stamps ↔ the seconds the live layer works in."""

from __future__ import annotations

import time
from typing import Any

from fish_twin.interfaces import Stamp, set_stamp, stamp_ns

__all__ = ["BurstClock", "StampOrigin", "s_to_stamp"]


class BurstClock:
    """A node's clock read once per drained burst of messages [ns].

    The messages a draining subscription takes in one wake-up arrived together, so they share
    one receive time; a read of the rclpy clock costs ~3 µs, a tenth of a message's work at
    max speed in sim mode. :meth:`end_burst` (the subscription's ``on_drained``) ends the burst;
    a value older than ``max_age_s`` of wall time is read again (messages handled outside
    the executor, or a long burst).
    """

    def __init__(self, node: Any, max_age_s: float = 0.002) -> None:
        self._clock = node.get_clock()
        self._max_age_ns = round(max_age_s * 1e9)
        self._now_ns: int | None = None
        self._read_at_ns = 0

    def now_ns(self) -> int:
        """The node clock [ns] at the burst being handled."""
        tick = time.monotonic_ns()
        if self._now_ns is None or tick - self._read_at_ns > self._max_age_ns:
            self._now_ns, self._read_at_ns = self._clock.now().nanoseconds, tick
        return self._now_ns

    def end_burst(self) -> None:
        """The burst is over: the next message reads the clock again."""
        self._now_ns = None


class StampOrigin:
    """Seconds since a node's first stamp, from integer nanoseconds.

    Epoch stamps as float seconds (~1.8e9 s) resolve only ~0.24 µs, a 2.4e-4 error on a 1 ms
    step; the model therefore sees times relative to the first stamp it was given.
    """

    def __init__(self) -> None:
        self.origin_ns: int | None = None

    def seconds(self, stamp: Stamp) -> float:
        """``stamp`` as seconds since the origin (set by the first stamp seen)."""
        return self.seconds_of_ns(stamp_ns(stamp))

    def seconds_of_ns(self, ns: int) -> float:
        """A time ``ns`` [ns since the clock's epoch] as seconds since the origin (the first one seen)."""
        if self.origin_ns is None:
            self.origin_ns = ns - ns % 1_000_000_000
        return (ns - self.origin_ns) * 1e-9

    def absolute(self, t: float) -> float:
        """Back to seconds since the clock's epoch (for reports)."""
        return t + (self.origin_ns or 0) * 1e-9

    def text(self, t: float | None) -> str:
        """``t`` (relative s, or None) as absolute seconds for a log line."""
        return "none" if t is None else f"{self.absolute(t):.6f} s"


def s_to_stamp(t: float, msg_stamp: Stamp) -> Stamp:
    """Write seconds ``t`` into a builtin_interfaces/Time (in place) and return it."""
    return set_stamp(msg_stamp, round(t * 1e9))
