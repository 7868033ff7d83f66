"""Message stamps ↔ the seconds the live layer works in."""

from __future__ import annotations

from fish_twin.interfaces import Stamp, set_stamp, stamp_ns

__all__ = ["StampOrigin", "s_to_stamp"]


class StampOrigin:
    """Seconds since a node's first stamp, from integer nanoseconds.

    Epoch stamps as float seconds (~1.8e9 s) resolve only ~0.24 µs, a 2.4e-4 error on a 1 ms
    step; the model therefore sees times relative to the first stamp it was given.
    """

    def __init__(self) -> None:
        self.origin_ns: int | None = None

    def seconds(self, stamp: Stamp) -> float:
        """``stamp`` as seconds since the origin (set by the first stamp seen)."""
        ns = stamp_ns(stamp)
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
