"""Motor-power statistics over windows of whole motor cycles (MODEL.md §5, live use).

The live graph samples P_m = A + κ1·B at every command. :class:`PowerWindow` integrates the
samples in time (trapezoids), splitting the sample interval at each motor-phase wrap so that a
window spans exactly a whole number of cycles; the moments then estimate the same cycle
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


class PowerWindow:
    """Accumulate (t, φm, A, B, P, ω) samples; emit :class:`PowerStats` every ``cycles`` cycles.

    Windows start at the first motor-phase wrap (φm passing 2π → 0) after a reset and follow
    one another without gaps. The motor must turn forward (ω > 0).
    """

    def __init__(self, cycles: int, *, aes_stiffness: float, pes_stiffness: float,
                 power_source: PowerSource = PowerSource.MODEL) -> None:
        if cycles < 1:
            raise ValueError("cycles must be >= 1")
        self.cycles = cycles
        self.aes_stiffness = aes_stiffness
        self.pes_stiffness = pes_stiffness
        self.power_source = power_source
        self._last: _Sample | None = None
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
        self._last = None
        self._open = False
        self._clear()

    def _accumulate(self, s0: _Sample, s1: _Sample) -> None:
        h = 0.5 * (s1.t - s0.t)
        pairs = ((s0.p, s1.p), (s0.p * s0.p, s1.p * s1.p), (s0.a, s1.a), (s0.a * s0.a, s1.a * s1.a),
                 (s0.b, s1.b), (s0.b * s0.b, s1.b * s1.b), (s0.a * s0.b, s1.a * s1.b), (s0.omega, s1.omega))
        for i, (x0, x1) in enumerate(pairs):
            self._sums[i] += h * (x0 + x1)
        self._duration += s1.t - s0.t
        self._pmin = min(self._pmin, s0.p, s1.p)
        self._pmax = max(self._pmax, s0.p, s1.p)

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
        """
        new = _Sample(t, phase, a, b, p, omega)
        last, self._last = self._last, new
        if last is None or new.t <= last.t:
            return None
        wrapped = new.phase < last.phase - math.pi
        if not wrapped:
            if self._open:
                self._accumulate(last, new)
            return None
        # Split the interval where the unwrapped phase crosses 2π.
        span = new.phase + 2.0 * math.pi - last.phase
        f = (2.0 * math.pi - last.phase) / span if span > 0 else 1.0
        cross = _Sample(last.t + f * (new.t - last.t), 0.0, *(
            x0 + f * (x1 - x0) for x0, x1 in ((last.a, new.a), (last.b, new.b), (last.p, new.p),
                                             (last.omega, new.omega))))
        out = None
        if self._open:
            self._accumulate(last, cross)
            self._done += 1
            if self._done >= self.cycles:
                out = self._emit()
                self._clear()
        else:
            self._open = True
        if self._done == 0:
            self._start = cross.t
        self._accumulate(cross, new)
        return out
