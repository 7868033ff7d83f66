"""A fixed-bin latency histogram: constant memory and O(1) per sample, for a 1 kHz stream."""

from __future__ import annotations

import math

__all__ = ["LatencyHistogram"]


class LatencyHistogram:
    """Latencies [s] in bins of ``resolution_s`` up to ``max_s`` (larger ones in an overflow bin)."""

    def __init__(self, resolution_s: float = 1e-4, max_s: float = 1.0) -> None:
        self.resolution_s = resolution_s
        self._bins = [0] * (math.ceil(max_s / resolution_s) + 1)
        self.count = 0
        self.max_s = 0.0

    def add(self, latency_s: float) -> None:
        """Count one latency [s]."""
        i = min(max(int(latency_s / self.resolution_s), 0), len(self._bins) - 1)
        self._bins[i] += 1
        self.count += 1
        self.max_s = max(self.max_s, latency_s)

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
        self.max_s = 0.0
