"""Motor-power statistics over windows of whole motor cycles (MODEL.md §5, live use).

The live graph samples P_m = A + κ1·B at every command. :class:`PowerWindow` integrates the
samples in time with the cubic through each interval's four neighbouring samples (4th-order
accurate on the uneven sample times of a jittery stream, where trapezoids scatter a window's
variance by a few per cent at 100 Hz), splitting the interval at each motor-phase wrap so that
a window spans exactly a whole number of cycles; the moments then estimate the same cycle
averages as the offline model. :class:`PowerStats` is the one definition of the layout of
``motor/power_stats`` (std_msgs/Float64MultiArray).
"""

from __future__ import annotations

import enum
import math
from dataclasses import astuple, dataclass, fields
from typing import Any

__all__ = ["POWER_STATS_FIELDS", "PowerSource", "PowerStats", "PowerWindow"]


class PowerSource(enum.IntEnum):
    """Where a window's P_m comes from; the integer is its code in the ``motor/power_stats`` layout."""

    MODEL = 0
    """The twin's own P_m (M12)."""
    MEASURED = 1
    """The real fish's measured motor power (MODEL.md §5, live use)."""

    @property
    def label(self) -> str:
        """The lower-case name, as the ``power_source`` parameter spells it."""
        return self.name.lower()


@dataclass(frozen=True)
class PowerStats:
    """Statistics of one window of whole cycles. The field order is the message layout.

    Units: W (power), W² (variances), rad²/s (B), W·rad²/s (cov), N m (κ), Hz, s.
    ``power_source``: :class:`PowerSource` (0 = the twin's own P_m, 1 = measured motor power).
    """

    power_mean: float
    power_var: float
    power_min: float
    power_max: float
    a_mean: float
    a_var: float
    b_var: float
    ab_cov: float
    aes_stiffness: float
    frequency_hz: float
    cycles: float
    window_start_s: float
    window_duration_s: float
    pes_stiffness: float
    power_source: PowerSource

    def to_list(self) -> list[float]:
        """The message's data (the enum as its code)."""
        return [float(x) for x in astuple(self)]

    @classmethod
    def from_list(cls, values: list[float] | tuple[float, ...]) -> PowerStats:
        """Parse a message's data; raises ValueError on a wrong length or non-finite value."""
        n = len(POWER_STATS_FIELDS)
        if len(values) != n:
            raise ValueError(f"power stats need {n} values ({', '.join(POWER_STATS_FIELDS)}), got {len(values)}")
        if not all(math.isfinite(v) for v in values):
            raise ValueError("power stats hold NaN or inf")
        named: dict[str, Any] = {name: float(v) for name, v in zip(POWER_STATS_FIELDS, values, strict=True)}
        source = named.pop("power_source")
        if source not in (float(s) for s in PowerSource):
            raise ValueError(f"power_source must be one of {[int(s) for s in PowerSource]}, got {source:g}")
        return cls(**named, power_source=PowerSource(int(source)))


POWER_STATS_FIELDS: tuple[str, ...] = tuple(f.name for f in fields(PowerStats))
"""Names of ``motor/power_stats`` data, in order (also the message's layout dim labels)."""


@dataclass
class _Sample:
    t: float
    phase: float
    a: float
    b: float
    p: float
    omega: float
    values: tuple[float, ...]      # the integrands: P, P², A, A², B, B², AB, ω


_HOLE_SPACINGS = 8.0
"""A hole in the samples: more than this many typical spacings ..."""
_HOLE_CYCLE = 1.0 / 32.0
"""... and more than this fraction of a motor cycle."""
_BURST = 0.25
"""A step shorter than this fraction of the typical spacing (a stalled source's backlog, sent
back to back) moves the learnt spacing at ``_BURST_RATE`` of the usual rate: a backlog of 75
steps 50 µs apart moves it by 14 % (by 98 % at the usual rate, after which the source's next
ordinary step looked like a hole), and a real rise of the rate is learnt within ~1000 steps."""
_BURST_RATE = 1.0 / 25.0


def _basis_integrals(nodes: tuple[float, ...], lo: float, hi: float) -> tuple[float, ...]:
    """∫_lo^hi of each Lagrange basis polynomial through ``nodes`` (3 or 4 distinct times) [s].

    With the roots r of a basis polynomial taken from ``lo``, ∫_0^u Π(x − r) dx in closed form.
    """
    u = hi - lo
    u2 = u * u
    if len(nodes) == 4:
        t0, t1, t2, t3 = nodes
        a0, a1, a2, a3 = t0 - lo, t1 - lo, t2 - lo, t3 - lo
        c4, c3, c2 = u2 * u2 / 4.0, u2 * u / 3.0, u2 / 2.0

        def cubic(r1: float, r2: float, r3: float) -> float:
            return c4 - (r1 + r2 + r3) * c3 + (r1 * r2 + r1 * r3 + r2 * r3) * c2 - r1 * r2 * r3 * u
        return (cubic(a1, a2, a3) / ((t0 - t1) * (t0 - t2) * (t0 - t3)),
                cubic(a0, a2, a3) / ((t1 - t0) * (t1 - t2) * (t1 - t3)),
                cubic(a0, a1, a3) / ((t2 - t0) * (t2 - t1) * (t2 - t3)),
                cubic(a0, a1, a2) / ((t3 - t0) * (t3 - t1) * (t3 - t2)))
    t0, t1, t2 = nodes
    a0, a1, a2 = t0 - lo, t1 - lo, t2 - lo
    c3, c2 = u2 * u / 3.0, u2 / 2.0

    def quadratic(r1: float, r2: float) -> float:
        return c3 - (r1 + r2) * c2 + r1 * r2 * u
    return (quadratic(a1, a2) / ((t0 - t1) * (t0 - t2)), quadratic(a0, a2) / ((t1 - t0) * (t1 - t2)),
            quadratic(a0, a1) / ((t2 - t0) * (t2 - t1)))


class PowerWindow:
    """Accumulate (t, φm, A, B, P, ω) samples; emit :class:`PowerStats` every ``cycles`` cycles.

    Windows start at the first motor-phase wrap (φm passing 2π → 0) after a reset and follow
    one another without gaps. The motor must turn forward (ω > 0). An interval is integrated
    when the sample after it arrives (its cubic needs it), so a window is emitted one sample
    after its last wrap. A gap between samples longer than ``max_gap_s`` [s], or a hole of more
    than ``_HOLE_SPACINGS`` typical spacings and ``_HOLE_CYCLE`` of a cycle (a stalled source),
    drops the open window: its integrals would not rest on data over the whole cycles. The next
    window starts at the next wrap.
    """

    def __init__(self, cycles: int, *, aes_stiffness: float, pes_stiffness: float,
                 power_source: PowerSource = PowerSource.MODEL, max_gap_s: float = 0.5) -> None:
        if cycles < 1:
            raise ValueError("cycles must be >= 1")
        self.max_gap_s = max_gap_s
        self.gaps = 0
        self._spacing = math.inf               # typical time between samples [s], learnt
        self.cycles = cycles
        self.aes_stiffness = aes_stiffness
        self.pes_stiffness = pes_stiffness
        self.power_source = power_source
        self._recent: list[_Sample] = []       # the last four samples, oldest first
        self._open = False
        self._clear()

    def _clear(self) -> None:
        self._sums = [0.0] * 8          # ∫P, ∫P², ∫A, ∫A², ∫B, ∫B², ∫AB, ∫ω
        self._duration = 0.0
        self._done = 0
        self._pmin, self._pmax = math.inf, -math.inf
        self._start = 0.0

    def reset(self, *, aes_stiffness: float | None = None, pes_stiffness: float | None = None) -> None:
        """Drop the open window (e.g. κ1 changed); the next window starts at the next wrap."""
        if aes_stiffness is not None:
            self.aes_stiffness = aes_stiffness
        if pes_stiffness is not None:
            self.pes_stiffness = pes_stiffness
        self._recent.clear()
        self._open = False
        self._clear()

    def _accumulate(self, nodes: list[_Sample], lo: float, hi: float) -> None:
        """Add ∫_lo^hi of the cubic (or quadratic) through ``nodes`` of every integrand."""
        weights = _basis_integrals(tuple(s.t for s in nodes), lo, hi)
        sums = self._sums
        if len(nodes) == 4:
            w0, w1, w2, w3 = weights
            v0, v1, v2, v3 = (s.values for s in nodes)
            for i in range(8):
                sums[i] += w0 * v0[i] + w1 * v1[i] + w2 * v2[i] + w3 * v3[i]
        else:
            for i in range(8):
                sums[i] += sum(w * s.values[i] for w, s in zip(weights, nodes, strict=True))
        self._duration += hi - lo

    def _emit(self) -> PowerStats:
        d = self._duration
        p, p2, a, a2, b, b2, ab, w = (x / d for x in self._sums)
        return PowerStats(
            power_mean=p, power_var=max(p2 - p * p, 0.0), power_min=self._pmin, power_max=self._pmax,
            a_mean=a, a_var=max(a2 - a * a, 0.0), b_var=max(b2 - b * b, 0.0), ab_cov=ab - a * b,
            aes_stiffness=self.aes_stiffness, frequency_hz=w / (2.0 * math.pi),
            cycles=float(self._done), window_start_s=self._start, window_duration_s=d,
            pes_stiffness=self.pes_stiffness, power_source=self.power_source)

    def add(self, t: float, phase: float, a: float, b: float, p: float, omega: float) -> PowerStats | None:
        """Add a sample (t [s], φm in [0, 2π) [rad], A [W], B [rad²/s], P [W], ω [rad/s]).

        Returns the statistics of a window when this sample completes one, else None.
        A sample not after the previous one is ignored.
        """
        recent = self._recent
        if recent and t <= recent[-1].t:
            return None
        if recent:
            dt = t - recent[-1].t
            hole = dt > _HOLE_SPACINGS * self._spacing and dt * abs(omega) > _HOLE_CYCLE * 2.0 * math.pi
            if dt > self.max_gap_s or hole:
                self.gaps += 1
                self.reset()
                recent = self._recent
            elif math.isinf(self._spacing):
                self._spacing = dt
            else:
                self._spacing += (0.05 * _BURST_RATE if dt < _BURST * self._spacing else 0.05) * (dt - self._spacing)
        recent.append(_Sample(t, phase, a, b, p, omega, (p, p * p, a, a * a, b, b * b, a * b, omega)))
        if len(recent) > 4:
            del recent[0]
        if len(recent) < 3:
            return None
        # The interval before the newest sample's predecessor: [s1, s2], with its neighbours.
        s1, s2 = recent[-3], recent[-2]
        nodes = recent[-4:] if len(recent) == 4 else recent[-3:]
        if self._open:
            self._pmin, self._pmax = min(self._pmin, s1.p, s2.p), max(self._pmax, s1.p, s2.p)
        if not s2.phase < s1.phase - math.pi:
            if self._open:
                self._accumulate(nodes, s1.t, s2.t)
            return None
        # Split the interval where the unwrapped phase crosses 2π.
        span = s2.phase + 2.0 * math.pi - s1.phase
        cross = s1.t + ((2.0 * math.pi - s1.phase) / span if span > 0 else 1.0) * (s2.t - s1.t)
        out = None
        if self._open:
            self._accumulate(nodes, s1.t, cross)
            self._done += 1
            if self._done >= self.cycles:
                out = self._emit()
                self._clear()
        else:
            self._open = True
        if self._done == 0:
            self._start = cross
        self._accumulate(nodes, cross, s2.t)
        self._pmin, self._pmax = min(self._pmin, s2.p), max(self._pmax, s2.p)
        return out
