"""Rate and loss of a stamped stream, from the stamps alone (no clock needed).

The rate is the number of steps, plus the messages counted missing, over the stamp time they
span, over the last 512 stamps (a restart's stop left out): the sender's rate. A controller's
loop under load falls behind, then sends its backlog at once or catches up over tens of
messages, each stamped as it goes out: its steps scatter from microseconds to several periods,
but their sum does not, so the rate stays the sender's to the change of its lag over the
window. A median of steps would not: half a window of backlog 50 µs apart reads as a rate many
times the sender's (a CI run beside a CPU hog reported 610 Hz for 500 Hz), and each normal step
after it as tens of losses (8912 "missing", none lost). The stamps of three local runs of that
test, replayed: 498-502 Hz from the 600th message on, 0-1 missing of 4500 (the median:
433-4188 Hz, 945-1453 missing).

Losses: a step of k periods p (over 1.5 p) leaves k − 1 messages missing. After such a gap the
stream's lag behind that count is followed (leaking in ~8 steps, so a period a few % off does
not add up) for k − 1 + 64 steps: each time a short step (< 0.8 p) brings the stream half a
period ahead of it, one of the gap's messages has arrived late, not been lost, and the count is
taken back (a *catch-up*). The same holds after a restart (:meth:`StreamMonitor.reset`), whose
gap is not counted. Losses count from the 33rd message (the period must be known). On a uniform
grid (the commander's) they are counted exactly; with 20 % random loss within a few %; a loss in
the steps right after a backlog can go unseen. A sender that slows down looks like one losing
messages until the median step of the last 64 exceeds 1.5 p (checked every 32 steps): the
window then restarts at the slower rate. The losses counted lower the period by at most a third,
so a grid of p/2 with every other message lost is never taken for the stream.

The stamp jitter is the robust spread of the last 512 steps, catch-ups left out,
1.4826 · MAD / √2: for stamps that scatter independently about their ticks with rms σ, the
steps scatter with rms √2 σ, and the median absolute deviation ignores the rare long step of a
lost message or a stalled loop.
"""

from __future__ import annotations

import math
import statistics
from collections import deque

__all__ = ["StreamMonitor"]

GAP = 1.5            # a step over GAP · p leaves round(step / p) − 1 messages missing
EARLY = 0.5          # a gap's message is taken back when the stream runs EARLY · p ahead of the count
RUN = 64             # steps after a gap's k − 1 over which its messages may still arrive
SHORT = 0.8          # ... by a step under SHORT · p (a sender catching up; not a period slightly off)
LEAK = 1.0 / 8.0     # the lag forgets in ~8 steps: a period a few % off does not add up to a catch-up
MIN_STEPS = 32       # steps in the window before losses are counted (its span gives the period)
CHECK_EVERY = 32     # steps between two checks that the median step is not over GAP · p
MAX_LOSS = 1.0 / 3.0  # the losses counted lower the period by at most this fraction: never a p/2 grid


class StreamMonitor:
    """Counts received and missing messages of a stamped stream; times in s."""

    def __init__(self, window: int = 512, jitter_window: int = 512) -> None:
        self._stamps: deque[tuple[float, int]] = deque(maxlen=window + 1)   # (stamp, missing so far)
        self._jitter_steps: deque[float] = deque(maxlen=jitter_window)
        self._fillable = 0           # messages counted missing that may still arrive late
        self._uncounted = 0          # the same of a restart's stop, not counted missing
        self._lag = 0.0              # stamp time behind (> 0) or ahead of the count while some may [s]
        self._run = 0                # steps left to follow the lag
        self._resumed_after: float | None = None
        self._excluded = 0.0         # stamp time left out of the rate: restarts' stops [s]
        self._since_check = 0
        self._recent: deque[float] = deque(maxlen=2 * CHECK_EVERY)   # every step, catch-ups too
        self.received = 0
        self.missing = 0
        self.catch_up = 0            # messages that arrived late, after a gap that counted them
        self.last_stamp: float | None = None

    @property
    def period_s(self) -> float:
        """The sender's period [s]: the recent stamps' span over their steps and losses (0 until known)."""
        if len(self._stamps) < 2:
            return 0.0
        (first, lost_before), (last, lost) = self._stamps[0], self._stamps[-1]
        steps = len(self._stamps) - 1
        # Losses counted in the window add to its ticks (at most MAX_LOSS of them), and a backlog
        # taking back a gap's count from before the window removes them (catch-ups share ticks).
        ticks = steps + min(lost - lost_before, MAX_LOSS / (1.0 - MAX_LOSS) * steps)
        return (last - first) / max(ticks, 1.0)

    @property
    def rate_hz(self) -> float:
        """The sender's rate [Hz] (0 until known)."""
        p = self.period_s
        return 1.0 / p if p > 0 else 0.0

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
        p = self.period_s if len(self._stamps) > MIN_STEPS else 0.0
        if last is None:
            self._after_restart(stamp_s, p)
        else:
            self._recent.append(stamp_s - last)
            if p > 0 and self._follow(stamp_s - last, p):
                self.catch_up += 1
            else:
                self._jitter_steps.append(stamp_s - last)
            self._since_check += 1
            if self._since_check >= CHECK_EVERY:
                self._check_period(p)
        self._stamps.append((stamp_s - self._excluded, self.missing))

    def _check_period(self, p: float) -> None:
        # Most recent steps over 1.5 periods: the sender slowed down (or a grid of p/2 was taken for
        # one with half its messages lost); stamps cannot tell which, so take the simpler one.
        self._since_check = 0
        if p > 0 and statistics.median(self._recent) > GAP * p:
            last = self._stamps[-1]
            self._stamps.clear()
            self._stamps.append(last)
            self._fillable = self._uncounted = 0

    def _follow(self, step: float, p: float) -> bool:
        """Count a gap, or take one back; whether this message was a gap's, arriving late."""
        outstanding = self._fillable + self._uncounted > 0
        self._lag = (1.0 - LEAK) * self._lag + step - p if outstanding else step - p
        if self._lag > (GAP - 1.0) * p:
            k = round(self._lag / p)
            self.missing += k
            self._fillable += k
            self._lag -= k * p
            self._run = max(self._run, k + RUN)
            return False
        filled = outstanding and self._lag < -EARLY * p and step < SHORT * p
        if filled:
            self._lag += p
            if self._uncounted > 0:
                self._uncounted -= 1
                self._excluded -= p          # it came in a restart's stop: one period of it is the rate's
            else:
                self._fillable -= 1
                self.missing -= 1
        self._run -= 1
        if self._run <= 0:
            self._fillable = self._uncounted = 0
        return filled

    def _after_restart(self, stamp_s: float, p: float) -> None:
        # The gap over a restart is not counted as lost, but its messages may still arrive late.
        since, self._resumed_after = self._resumed_after, None
        if since is None or not p > 0:
            self._stamps.clear()
            return
        stop = stamp_s - since
        self._excluded += stop - p           # the stop counts as one step in the rate
        if stop > GAP * p:
            self._uncounted = round(stop / p) - 1
            self._fillable, self._lag = 0, stop - (self._uncounted + 1) * p
            self._run = self._uncounted + RUN

    def reset(self) -> None:
        """Forget the stream (after a restart the first step is not a loss)."""
        if self.last_stamp is not None:
            self._resumed_after = self.last_stamp
        self.last_stamp = None
