"""Rate and loss of a stamped stream, from the stamps alone (no clock needed).

The period is the slope of the floor under the last 512 stamps (a restart's stop left out),
each placed at its tick: its place in the window plus the messages counted missing since the
window's first. A controller's loop under load falls behind, then sends its backlog at once or
catches up over hundreds of messages, each stamped as it goes out: its steps scatter from
microseconds to several periods, and a window can start or end hundreds of ms behind the
schedule, but no stamp goes out before its tick. The lower convex hull of (tick, stamp) lies on
the stamps that went out on time; the median of its edge slopes, weighted by the ticks each
spans, is the period, whatever lag the window starts or ends in, as long as the sender was on
its schedule for more than half of it (:mod:`.floor`). A median of
steps is not: half a window of backlog 50 µs apart reads as a rate many times the sender's (a
CI run beside a CPU hog reported 610 Hz for 500 Hz). Nor is the window's steps plus losses
over its span, used before: it reads the change of the lag over the window wherever a catch-up
goes unseen, and two CI runs beside a CPU hog reported 525 and 645 Hz for 500 Hz. A sender
that is behind its schedule for a whole window has no floor there; the estimate is then as far
off as the change of its lag over the window.

Losses: a step of k periods p (over 1.5 p) leaves k − 1 messages missing. After such a gap the
stream's lag behind that count is followed (leaking in ~8 steps, so a period a few % off does
not add up) until 64 steps more than the gaps' messages still outstanding (a second stall in
the first's backlog extends it): each time a short step (< 0.8 p) brings the stream half a
period ahead of it, one of the gap's messages has arrived late, not been lost, and the count is
taken back (a *catch-up*). The same holds after a restart (:meth:`StreamMonitor.reset`), whose
gap is not counted. Losses count from the 33rd message (the period must be known). On a uniform
grid (the commander's) they are counted exactly; with 20–40 % random loss within 0.5 % (steps
that are nearly all whole periods, one the most common, give the period then); a loss in
the steps right after a backlog can go unseen. A sender that slows down looks like one losing
messages until the median step of the last 64 exceeds 1.5 p (checked every 32 steps): the
window then restarts at the slower rate. The period gaps and catch-ups are measured in is the
floor's of the last check. A gap counted in a period taken too short shortens it further; the
lag of a period up to 6 % short leaks before it counts one (``EARLY`` · ``LEAK``), so a floor more
than ``SHORTER`` (1.0625×) below the median of the last 64 steps that were not catch-ups is not
taken for gaps: a period 9 % short after a catch-up at ~550 Hz made each counted gap count the next
(541.9 Hz and 188 "missing" on time, none lost). Above them a floor more than ``AGREE`` (1.25×)
off is not taken (a window all behind the schedule has no floor: a loop 1.4 s behind, catching
up, read 2× its rate and counted a loss at every step after; with 1.5× a controller's catch-up
after 125 slow sends gave 1.43 ms for 2 ms, and the losses it counted kept the rate at 601 Hz
once the loop was back on time).
When the median step says the sender slowed down, the gaps its slower steps were counted as are
taken back: they were its new period, not losses. Between the two factors a period can stick: a
loop that caught up at ~730 Hz for a second left 1.375 ms for 2 ms, its paced 2 ms steps then
1.45 of it, and their jitter counted as losses kept the floor as short (727 Hz and 746 "missing"
for 3.5 s on time). So when the paced steps are over ``SLOWER`` (1.375×) both the floor and the
period at ``STUCK`` (4) floor checks since the floor was last taken, the window restarts at the
paced step.
A grid of p/2 with every other message lost is taken for a grid of p (stamps cannot tell).

The stamp jitter is the robust spread of the last 512 steps, catch-ups left out,
1.4826 · MAD / √2: for stamps that scatter independently about their ticks with rms σ, the
steps scatter with rms √2 σ, and the median absolute deviation ignores the rare long step of a
lost message or a stalled loop.
"""

from __future__ import annotations

import itertools
import math
import statistics
from collections import deque

from .floor import StampFloor

__all__ = ["StreamMonitor"]

GAP = 1.5            # a step over GAP · p leaves round(step / p) − 1 messages missing
EARLY = 0.5          # a gap's message is taken back when the stream runs EARLY · p ahead of the count
RUN = 64             # steps after the outstanding gaps' messages over which they may still arrive
SHORT = 0.8          # ... by a step under SHORT · p (a sender catching up; not a period slightly off)
LEAK = 1.0 / 8.0     # the lag forgets in ~8 steps: a period a few % off does not add up to a catch-up
MIN_STEPS = 32       # steps in the window before losses are counted (its span gives the period)
CHECK_EVERY = 32     # steps between two checks that the median step is not over GAP · p
FLOOR_EVERY = 4      # checks between two updates of the period gaps are measured in (once the window is full)
GRID = 0.1           # a step within this fraction of a period of a whole number of periods is on a grid
GRID_AGREE = 0.02    # ... and a floor this far off a lossy grid's period is not its period
AGREE = 1.25         # a floor is taken for gaps when within this factor of the median of the recent paced steps ...
SHORTER = 1.0 + EARLY * LEAK   # ... and, below them, within this one (a period shorter leaks into false gaps)
SLOWER = 0.5 * (AGREE + GAP)   # paced steps this much over the floor and period, at STUCK floor checks ...
STUCK = 4            # ... since the floor was last taken: the window restarts at the paced step


class StreamMonitor:
    """Counts received and missing messages of a stamped stream; times in s."""

    def __init__(self, window: int = 512, jitter_window: int = 512) -> None:
        self._stamps = StampFloor(window + 1)   # (stamp, missing so far) of the last window + 1
        self._jitter_steps: deque[float] = deque(maxlen=jitter_window)
        self._fillable = 0           # messages counted missing that may still arrive late
        self._uncounted = 0          # the same of a restart's stop, not counted missing
        self._lag = 0.0              # stamp time behind (> 0) or ahead of the count while some may [s]
        self._run = 0                # steps left to follow the lag
        self._resumed_after: float | None = None
        self._excluded = 0.0         # stamp time left out of the rate: restarts' stops [s]
        self._since_check = 0
        self._checks = 0
        self._slower = 0             # floor checks since the floor was last taken with paced steps over SLOWER×
        self._recent: deque[float] = deque(maxlen=2 * CHECK_EVERY)   # every step, catch-ups too
        self._reference = 0.0        # the period gaps are measured in [s], updated at checks (FLOOR_EVERY)
        self._period: float | None = None   # period_s, kept until the next check or restart
        self.received = 0
        self.missing = 0
        self.catch_up = 0            # messages that arrived late, after a gap that counted them
        self.last_stamp: float | None = None

    @property
    def period_s(self) -> float:
        """The sender's period [s]: the slope of the floor under the recent stamps (0 until known).

        Each of the last 512 stamps is placed at its tick (its place in the window plus the losses
        counted since the window's first; a late message taken back shares its tick). A loop that
        runs late only raises stamps over the schedule, never below it, so the lower convex hull
        of (tick, stamp) lies on the stamps that went out on time; the tick-weighted median of its
        edge slopes is the period, whatever lag the window starts or ends in.
        """
        if self._period is None:
            self._period = self._stamps.period_s()
        return self._period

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
        p = self._reference if len(self._stamps) > MIN_STEPS else 0.0
        if last is None:
            self._after_restart(stamp_s, p)
        else:
            step = stamp_s - last
            self._recent.append(step)
            if p > 0 and self._follow(step, p):
                self.catch_up += 1
            else:
                self._jitter_steps.append(step)
            self._since_check += 1
            if self._since_check >= CHECK_EVERY:
                self._check_period(p)
        self._stamps.append(stamp_s - self._excluded, self.missing)
        if self._since_check == 0 or len(self._stamps) <= MIN_STEPS + 1:
            self._period = None

    def _check_period(self, p: float) -> None:
        # Most recent steps over 1.5 periods: the sender slowed down (or a grid of p/2 was taken for
        # one with half its messages lost); stamps cannot tell which, so take the simpler one: the
        # window starts again. The period gaps are measured in follows the window's.
        self._since_check = 0
        self._period = None
        if p > 0 and statistics.median(self._recent) > GAP * p and not self._lossy_grid(p) > 0:
            self._restart_window(statistics.median(self._recent))
        elif self._checks % FLOOR_EVERY == 0 or len(self._stamps) <= FLOOR_EVERY * CHECK_EVERY:
            floor, paced = self.period_s, self._paced_step()
            grid = self._lossy_grid(paced) if paced > 0 else 0.0
            if grid > 0 and abs(floor / grid - 1.0) > GRID_AGREE:
                # Under heavy loss the floor over gaps not yet counted is the mean step, 1/(1 − loss)
                # periods (and a window that began before they were counted stays off), while the
                # steps are whole periods, mostly one.
                self._reference = grid
            elif not paced > 0 or paced / SHORTER < floor < AGREE * paced:
                self._reference = floor
                self._slower = 0
            elif paced > SLOWER * max(floor, p):
                self._slower += 1
                if self._slower >= STUCK:
                    self._slower = 0
                    self._restart_window(paced)
        self._checks += 1

    def _restart_window(self, period: float) -> None:
        """Start the window again, gaps measured in ``period`` [s]: those still outstanding were its steps."""
        self.missing -= self._fillable       # steps of the slower sender, counted as gaps: not lost
        self._stamps.clear(keep_last=True, missing=self.missing)
        self._fillable = self._uncounted = 0
        self._reference = period

    def _lossy_grid(self, p: float) -> float:
        """The period [s] of the grid with losses the recent steps are on, near ``p``; 0 if they are not.

        On it: nearly all steps whole multiples of p, one period the most common (a sender at half
        the rate steps two), some of two or more. Its period: the steps' sum over their multiples'.
        """
        on = [(step, round(step / p)) for step in self._recent
              if step > 0.5 * p and abs(step / p - round(step / p)) < GRID]
        multiples = [k for _, k in on]
        if not (len(on) >= 0.9 * len(self._recent) and 1 in statistics.multimode(multiples)
                and sum(k > 1 for k in multiples) >= 0.05 * len(on)):
            return 0.0
        return sum(step for step, _ in on) / sum(multiples)

    def _paced_step(self) -> float:
        """The median of the last 64 steps that were not catch-ups [s] (0 if none)."""
        steps = list(itertools.islice(reversed(self._jitter_steps), 2 * CHECK_EVERY))
        return statistics.median(steps) if steps else 0.0

    def _follow(self, step: float, p: float) -> bool:
        """Count a gap, or take one back; whether this message was a gap's, arriving late."""
        outstanding = self._fillable + self._uncounted > 0
        self._lag = (1.0 - LEAK) * self._lag + step - p if outstanding else step - p
        if self._lag > (GAP - 1.0) * p:
            k = round(self._lag / p)
            self.missing += k
            self._fillable += k
            self._lag -= k * p
            self._run = max(self._run, self._fillable + self._uncounted + RUN)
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
