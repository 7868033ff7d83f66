"""Statistics from a real motor's measured power (MODEL.md §5, live use).

With measured motor power P_meas and the installed κ1, A = P_meas − κ1,inst·B, where B = g β φ̇D
needs only the reel kinematics — here the twin's tail stream (the same commands drive both).
Measured samples arrive on their own clock and rate: each is matched to the tail stream by
linear interpolation of B, the motor angle and ω at its time, and waits while the tail stream
has not reached it yet. The windows are whole motor cycles, as for the twin's own power.
"""

from __future__ import annotations

import bisect
import math
from collections import deque

from fish_twin.live.command import CommandRejected, JointArrays, joint_map
from fish_twin.live.power_window import PowerSource, PowerStats, PowerWindow

__all__ = ["MAX_MEASURED_POWER", "MeasuredPower", "checked_power", "measured_power_of"]

TWO_PI = 2.0 * math.pi
MAX_MEASURED_POWER = 1e5
"""Largest |P_meas| [W] taken for a measurement (the fish's motor allows 147 W)."""


def measured_power_of(msg: JointArrays, joint: str) -> float:
    """P = T_m ω [W] (M12) of ``joint`` in a measured motor state: its effort [N m] × velocity [rad/s].

    Other joints are left out. Raises CommandRejected (reason ``bad_measured``) with why.
    """
    try:
        values = joint_map(msg, (joint,), others=True)
    except CommandRejected as exc:
        raise CommandRejected("bad_measured", str(exc)) from None
    if joint not in values:
        raise CommandRejected("bad_measured", f"no joint {joint!r} (measured_joint) in {list(msg.name)}")
    _, velocity, effort = values[joint]
    if velocity is None or effort is None:
        raise CommandRejected("bad_measured", "a measured motor state needs velocity and effort")
    return checked_power(effort * velocity)


def checked_power(power: float) -> float:
    """``power`` [W] if it is a plausible measurement; raises CommandRejected (``bad_measured``)."""
    if not math.isfinite(power) or abs(power) > MAX_MEASURED_POWER:
        raise CommandRejected("bad_measured", f"measured power {power!r} W refused")
    return power


class MeasuredPower:
    """Pair measured P_meas(t) with the tail's B(t); emit statistics per window of whole cycles."""

    def __init__(self, cycles: int, *, aes_stiffness: float, pes_stiffness: float, history: int = 5000) -> None:
        self.window = PowerWindow(cycles, aes_stiffness=aes_stiffness, pes_stiffness=pes_stiffness,
                                  power_source=PowerSource.MEASURED)
        self._t: deque[float] = deque(maxlen=history)
        self._rows: deque[tuple[float, float, float]] = deque(maxlen=history)   # unwrapped φm, ω, B
        self._pending: deque[tuple[float, float]] = deque(maxlen=history)
        self.too_old = 0
        self.used = 0

    def reset(self, *, aes_stiffness: float, pes_stiffness: float) -> None:
        """Start over with installed κ1 and κ2 [N m]; pending samples are dropped."""
        self.window.reset(aes_stiffness=aes_stiffness, pes_stiffness=pes_stiffness)

    def add_tail(self, t: float, phase: float, omega: float, b: float) -> list[PowerStats]:
        """A tail sample (t [s], φm [rad] in [0, 2π), ω [rad/s], B [rad²/s]); stamps increasing."""
        if self._rows:
            last = self._rows[-1][0]
            phase = last + ((phase - last) % TWO_PI)
        self._t.append(t)
        self._rows.append((phase, omega, b))
        return self._drain()

    def add_measured(self, t: float, power: float) -> list[PowerStats]:
        """A measured motor power P_meas [W] at time t [s]."""
        self._pending.append((t, power))
        return self._drain()

    def _drain(self) -> list[PowerStats]:
        out: list[PowerStats] = []
        while self._pending and self._t and self._pending[0][0] <= self._t[-1]:
            t, p = self._pending.popleft()
            if t < self._t[0]:
                self.too_old += 1
                continue
            i = max(1, bisect.bisect_left(self._t, t))
            t0, t1 = self._t[i - 1], self._t[i] if i < len(self._t) else self._t[i - 1]
            (p0, w0, b0), (p1, w1, b1) = self._rows[i - 1], self._rows[min(i, len(self._rows) - 1)]
            f = 0.0 if t1 == t0 else (t - t0) / (t1 - t0)
            phase, omega, b = p0 + f * (p1 - p0), w0 + f * (w1 - w0), b0 + f * (b1 - b0)
            a = p - self.window.aes_stiffness * b
            self.used += 1
            stats = self.window.add(t, phase % TWO_PI, a, b, p, omega)
            if stats is not None:
                out.append(stats)
        return out
