"""Rate and loss of a stamped stream, from the stamps alone (no clock needed).

The typical period is the median of recent stamp steps; a step of k periods means k − 1
messages missing. For a stream on a uniform grid (the commander's) this counts losses exactly;
for a jittery real controller, steps under 1.5 periods count as none missing.

The stamp jitter is the robust spread of the last 512 steps, 1.4826 · MAD / √2: for stamps
that scatter independently about their ticks with rms σ, the steps scatter with rms √2 σ, and
the median absolute deviation ignores the rare long step of a lost message or a stalled loop.
"""

from __future__ import annotations

import math
import statistics
from collections import deque

__all__ = ["StreamMonitor"]


class StreamMonitor:
    """Counts received and missing messages of a stamped stream; times in s."""

    def __init__(self, window: int = 64, jitter_window: int = 512) -> None:
        self._steps: deque[float] = deque(maxlen=window)
        self._jitter_steps: deque[float] = deque(maxlen=jitter_window)
        self._period = 0.0
        self._since_update = 0
        self.received = 0
        self.missing = 0
        self.last_stamp: float | None = None

    @property
    def period_s(self) -> float:
        """The typical step between stamps [s] (0 until known)."""
        return self._period

    @property
    def rate_hz(self) -> float:
        """The typical rate [Hz] (0 until known)."""
        return 1.0 / self._period if self._period > 0 else 0.0

    @property
    def jitter_s(self) -> float:
        """The stamp jitter σ [s]: 1.4826 · MAD of the recent steps / √2 (0 until known)."""
        if len(self._jitter_steps) < 8:
            return 0.0
        steps = sorted(self._jitter_steps)
        middle = statistics.median(steps)
        mad = statistics.median(abs(x - middle) for x in steps)
        return 1.4826 * mad / math.sqrt(2.0)

    def add(self, stamp_s: float) -> None:
        """A message with this stamp arrived (stamps strictly increasing)."""
        self.received += 1
        last, self.last_stamp = self.last_stamp, stamp_s
        if last is None:
            return
        step = stamp_s - last
        self._steps.append(step)
        self._jitter_steps.append(step)
        self._since_update += 1
        if self._period == 0.0 or self._since_update >= self._steps.maxlen // 4:   # type: ignore[operator]
            self._period = statistics.median(self._steps)
            self._since_update = 0
        if self._period > 0 and step > 1.5 * self._period:
            self.missing += round(step / self._period) - 1

    def reset(self) -> None:
        """Forget the stream (after a restart the first step is not a loss)."""
        self.last_stamp = None
