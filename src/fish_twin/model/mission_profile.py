"""A mission profile: the tail-beat frequency as a piecewise-linear function of time.

Knots (t_k [s], f_k [Hz]) with non-decreasing times; between knots f ramps linearly, two knots
at the same time make a step, and after the last knot f holds. The motor angle is the exact
integral φm(t) = φ0 + 2π ∫_0^t f(s) ds (piecewise quadratic), so a commander that follows the
profile keeps φm continuous through ramps and steps, and ω = 2π f(t) (MODEL.md §2 with a
slowly varying ω). Written on the command line as ``t:f`` pairs, e.g.
``0:2,4:2,6:8,10:8,10:4,14:4`` (2 Hz, a ramp to 8 Hz, a step down to 4 Hz).
"""

from __future__ import annotations

import bisect
import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass

from fish_twin.model.mission import Mission, MissionError

__all__ = ["FrequencyProfile"]


@dataclass(frozen=True)
class FrequencyProfile:
    """Knot times [s] (from 0, non-decreasing) and frequencies [Hz] (≥ 0) of a mission profile."""

    times_s: tuple[float, ...]
    frequencies_hz: tuple[float, ...]
    _phase: tuple[float, ...] = ()             # 2π ∫ f up to each knot [rad]

    @classmethod
    def of(cls, times_s: Sequence[float], frequencies_hz: Sequence[float]) -> FrequencyProfile:
        """A validated profile; raises :class:`MissionError` with the reason."""
        t = [float(x) for x in times_s]
        f = [float(x) for x in frequencies_hz]
        if not t or len(t) != len(f):
            raise MissionError(f"a profile needs as many frequencies as times (got {len(t)} and {len(f)})")
        if any(not math.isfinite(x) for x in (*t, *f)):
            raise MissionError("profile times and frequencies must be finite")
        if t[0] != 0.0:
            raise MissionError(f"a profile starts at t = 0 s, not {t[0]:g} s")
        if any(b < a for a, b in itertools.pairwise(t)):
            raise MissionError(f"profile times must not decrease, got {t}")
        if any(x < 0.0 or x > 30.0 for x in f):
            raise MissionError(f"profile frequencies must lie in [0, 30] Hz, got {f}")
        phase = [0.0]
        for k in range(1, len(t)):
            phase.append(phase[-1] + math.pi * (f[k - 1] + f[k]) * (t[k] - t[k - 1]))
        return cls(tuple(t), tuple(f), tuple(phase))

    @classmethod
    def parse(cls, text: str) -> FrequencyProfile:
        """From ``"t:f,t:f,..."`` (seconds, Hz); a single number is a constant frequency."""
        text = text.strip()
        try:
            if ":" not in text:
                return cls.of([0.0], [float(text)])
            pairs = [item.split(":") for item in text.split(",") if item.strip()]
            if any(len(p) != 2 for p in pairs):
                raise MissionError(f"a profile is t:f pairs separated by commas, got {text!r}")
            return cls.of([float(p[0]) for p in pairs], [float(p[1]) for p in pairs])
        except ValueError as exc:
            if isinstance(exc, MissionError):
                raise
            raise MissionError(f"a profile is t:f pairs of numbers, got {text!r}") from exc

    @property
    def duration_s(self) -> float:
        """Time of the last knot [s] (the frequency holds after it)."""
        return self.times_s[-1]

    def _segment(self, t: float) -> int:
        """Index k of the knot that starts the segment holding t (right-continuous at steps)."""
        return max(bisect.bisect_right(self.times_s, t) - 1, 0)

    def frequency_at(self, t: float) -> float:
        """f(t) [Hz] (the later value at a step)."""
        k = self._segment(t)
        if t <= 0.0:
            return self.frequencies_hz[0]
        if k >= len(self.times_s) - 1:
            return self.frequencies_hz[-1]
        t0, t1 = self.times_s[k], self.times_s[k + 1]
        f0, f1 = self.frequencies_hz[k], self.frequencies_hz[k + 1]
        return f0 + (f1 - f0) * (t - t0) / (t1 - t0)

    def phase_at(self, t: float) -> float:
        """2π ∫_0^t f(s) ds [rad] (exact for the piecewise-linear f; f holds before 0 and after the end)."""
        if t <= 0.0:
            return 2.0 * math.pi * self.frequencies_hz[0] * t
        k = self._segment(t)
        f_now = self.frequency_at(t)
        return self._phase[k] + math.pi * (self.frequencies_hz[k] + f_now) * (t - self.times_s[k]) \
            if k < len(self.times_s) - 1 else self._phase[-1] + 2.0 * math.pi * f_now * (t - self.times_s[-1])

    def dwell(self, bin_hz: float = 0.25, start_s: float = 0.0, end_s: float | None = None) -> Mission:
        """The time spent in each frequency bin of width ``bin_hz`` [Hz], as a :class:`Mission`.

        Over [``start_s``, ``end_s``] [s] (default the whole profile); bin centres, weights ∝
        time: the offline, steady-state stand-in for the profile in ``design``.
        """
        end = self.duration_s if end_s is None else end_s
        n = max(math.ceil((end - start_s) / 1e-3), 1)           # 1 ms midpoints
        weights: dict[int, float] = {}
        for j in range(n):
            f = self.frequency_at(start_s + (j + 0.5) * (end - start_s) / n)
            if f > 0:
                b = round(f / bin_hz)
                weights[b] = weights.get(b, 0.0) + 1.0
        if not weights:
            raise MissionError("the profile never moves the motor (every frequency is 0)")
        keys = sorted(weights)
        return Mission.of([max(k * bin_hz, bin_hz / 2) for k in keys], [weights[k] for k in keys])
