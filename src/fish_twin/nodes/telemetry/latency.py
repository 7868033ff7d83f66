"""A fixed-bin latency histogram: constant memory and O(1) per sample, for a 1 kHz stream."""

from __future__ import annotations

import math

__all__ = ["LatencyHistogram"]


class LatencyHistogram:
    """Latencies [s] in bins of ``resolution_s`` up to ``max_s`` (larger ones in an overflow bin).

    A latency here is a receive time less a stamp: it means one only if the stamps are on this
    clock. Negative ones, and ones past ``max_s``, are counted as ``outside``; when they are most of
    the stream (a replayed bag, a controller on another clock), :meth:`on_this_clock` says so and
    ``last_s`` holds the offset seen.
    """

    def __init__(self, resolution_s: float = 1e-4, max_s: float = 1.0) -> None:
        self.resolution_s = resolution_s
        self.limit_s = max_s
        self._bins = [0] * (math.ceil(max_s / resolution_s) + 1)
        self.count = 0
        self.outside = 0
        self.max_s = 0.0
        self.last_s = math.nan

    def add(self, latency_s: float) -> None:
        """Count one latency [s]."""
        i = min(max(int(latency_s / self.resolution_s), 0), len(self._bins) - 1)
        self._bins[i] += 1
        self.count += 1
        self.max_s = max(self.max_s, latency_s)
        self.last_s = latency_s
        if latency_s < 0 or latency_s >= self.limit_s:
            self.outside += 1

    def on_this_clock(self) -> bool:
        """Whether the stamps look like this clock's: at most half the latencies negative or past ``max_s``."""
        return 2 * self.outside <= self.count

    def quantile(self, q: float) -> float:
        """The q-quantile [s] (upper edge of its bin); NaN with no samples."""
        if not self.count:
            return math.nan
        target = q * self.count
        seen = 0
        for i, n in enumerate(self._bins):
            seen += n
            if seen >= target:
                return (i + 1) * self.resolution_s
        return self.max_s

    def reset(self) -> None:
        """Forget the stream; the next input starts afresh."""
        self._bins = [0] * len(self._bins)
        self.count = 0
        self.outside = 0
        self.max_s = 0.0
        self.last_s = math.nan
