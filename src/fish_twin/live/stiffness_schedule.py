"""A variable-stiffness AES following a κ1*(f) schedule: target, hysteresis, actuator rate limit.

The schedule is a table κ1*(f) within the bounds (``fish-twin schedule``: M14 inside M17–M18),
interpolated linearly in f and held beyond its ends. A live table can replace entries by the
κ1* = −cov(A, B)/var(B) of measured windows (M14 on live statistics).

The actuator is modelled by its time constant τ: it crosses its whole range [κ_min, κ_max] in
τ seconds, so the setpoint moves at most (κ_max − κ_min)/τ N·m/s (a spine whose effective
length is switched in ~0.26 s). The target changes only when the schedule's value leaves a band
of ± ``hysteresis`` (relative) about the current target, so a frequency that dithers (a jittery
controller) does not make the actuator hunt. Times are the stream's stamps [s]; no clock.
"""

from __future__ import annotations

import bisect
import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

from fish_twin.model.design import schedule
from fish_twin.model.errors import ParameterError
from fish_twin.model.kinematics import motor_angle_from_reel, reel_from_motor_angle
from fish_twin.model.params import FishParams, ModelConvention

__all__ = ["ScheduleSettings", "ScheduleTable", "StiffnessFollower", "StiffnessScheduler", "model_table"]


@dataclass
class ScheduleTable:
    """κ1*(f) [N m] at increasing frequencies [Hz]; linear in between, held beyond the ends."""

    frequencies_hz: list[float]
    aes_stiffness: list[float]
    learnt: dict[int, float] = field(default_factory=dict)   # live κ1* per bin of ``bin_hz``
    bin_hz: float = 0.25

    def __post_init__(self) -> None:
        f, k = self.frequencies_hz, self.aes_stiffness
        if not f or len(f) != len(k):
            raise ParameterError(f"a schedule needs as many stiffnesses as frequencies ({len(f)} and {len(k)})")
        if any(b <= a for a, b in itertools.pairwise(f)):
            raise ParameterError("schedule frequencies must increase")
        if any(not math.isfinite(x) or x < 0 for x in k):
            raise ParameterError(f"schedule stiffnesses must be finite and >= 0 N m, got {k}")

    @classmethod
    def of(cls, rows: Sequence[tuple[float, float]]) -> ScheduleTable:
        """From (frequency [Hz], κ1 [N m]) pairs."""
        rows = sorted(rows)
        return cls([r[0] for r in rows], [r[1] for r in rows])

    def learn(self, frequency_hz: float, aes_stiffness: float) -> None:
        """A window's κ1* [N m] at its frequency [Hz] replaces the table in that bin."""
        if math.isfinite(frequency_hz) and frequency_hz > 0 and math.isfinite(aes_stiffness):
            self.learnt[round(frequency_hz / self.bin_hz)] = aes_stiffness

    def at(self, frequency_hz: float) -> float:
        """κ1*(f) [N m]: a learnt value for f's bin if any, else the interpolated table."""
        learnt = self.learnt.get(round(frequency_hz / self.bin_hz))
        if learnt is not None:
            return learnt
        f, k = self.frequencies_hz, self.aes_stiffness
        if frequency_hz <= f[0]:
            return k[0]
        if frequency_hz >= f[-1]:
            return k[-1]
        i = bisect.bisect_right(f, frequency_hz) - 1
        u = (frequency_hz - f[i]) / (f[i + 1] - f[i])
        return k[i] + u * (k[i + 1] - k[i])


class StiffnessFollower:
    """The setpoint κ1(t) [N m] of an actuator with time constant τ [s] chasing a target.

    ``update(t, target)`` clamps the target to [``lower``, ``upper``], keeps the current target
    while the new one is within ± ``hysteresis`` of it (relative), and moves the setpoint toward
    it by at most (upper − lower)/τ · Δt. Stamps that do not advance move nothing.
    """

    def __init__(self, *, lower: float, upper: float, time_constant_s: float, hysteresis: float,
                 initial: float | None = None) -> None:
        if not (math.isfinite(lower) and math.isfinite(upper) and 0.0 <= lower < upper):
            raise ParameterError(f"actuator range must be 0 <= lower < upper N m, got [{lower}, {upper}]")
        if not (math.isfinite(time_constant_s) and time_constant_s > 0.0):
            raise ParameterError(f"actuator time constant must be > 0 s, got {time_constant_s}")
        if not (math.isfinite(hysteresis) and 0.0 <= hysteresis < 1.0):
            raise ParameterError(f"hysteresis must lie in [0, 1), got {hysteresis}")
        self.lower, self.upper = lower, upper
        self.max_rate = (upper - lower) / time_constant_s          # [N m / s]
        self.hysteresis = hysteresis
        start = min(max(lower if initial is None else initial, lower), upper)
        self.value = start           # the setpoint [N m]
        self.target = start          # what it moves toward [N m]
        self.t: float | None = None  # stamp of the last update [s]
        self.retargets = 0

    def clamp(self, stiffness: float) -> float:
        """``stiffness`` [N m] inside the actuator's range."""
        return min(max(stiffness, self.lower), self.upper)

    def update(self, t: float, target: float) -> float:
        """The setpoint at stamp ``t`` [s] while chasing ``target`` [N m]."""
        if not math.isfinite(target):
            return self.value
        goal = self.clamp(target)
        if abs(goal - self.target) > self.hysteresis * max(abs(self.target), 1e-9):
            self.target = goal
            self.retargets += 1
        if self.t is None:
            self.t = t
        dt = t - self.t
        if dt > 0.0:
            self.t = t
            step = self.max_rate * dt
            self.value += min(max(self.target - self.value, -step), step)
        return self.value


@dataclass(frozen=True)
class ScheduleSettings:
    """The actuator and publication of a variable-stiffness AES (SI units).

    ``lower``/``upper`` [N m]: the actuator's range (0 = the schedule's own lowest bound and
    highest κ1*); ``time_constant_s`` [s]: it crosses the range in this time; ``hysteresis``
    (relative) about the target; ``publish_period_s`` [s]: least stamp time between setpoints.
    """

    time_constant_s: float = 0.26
    hysteresis: float = 0.02
    publish_period_s: float = 0.01
    lower: float = 0.0
    upper: float = 0.0


class StiffnessScheduler:
    """Setpoints κ1(t) [N m] for a stream of motor speeds: the table's κ1*(ω/2π), rate-limited.

    Fed from the command stream (``on_command``), beside the tail's integration rather than after
    it, so that a setpoint reaches motor_power about when the tail state of its stamp does.
    ``on_motor(t, ω)`` returns a setpoint to publish, or None: at most one per
    ``publish_period_s`` of stamp time, and only when it moved (a setpoint that reached its
    target is published once). The live node and the offline run share it.
    """

    def __init__(self, table: ScheduleTable, settings: ScheduleSettings, *, minimum: Sequence[float] = (),
                 eccentric_ratio: float = 0.5) -> None:
        lower = settings.lower or (min(minimum) if minimum else min(table.aes_stiffness))
        upper = settings.upper or max(table.aes_stiffness)
        if upper <= lower:
            upper = lower * 1.000001 + 1e-9
        self.table = table
        self.settings = settings
        self.follower = StiffnessFollower(lower=lower, upper=upper, time_constant_s=settings.time_constant_s,
                                          hysteresis=settings.hysteresis)
        self.eccentric_ratio = eccentric_ratio        # a of M1, for reel-only commands
        self._reel_speed: float | None = None
        self._sent: float | None = None
        self._sent_t = -math.inf
        self.published = 0

    def on_command(self, t: float, *, motor_speed: float | None = None, reel_angle: float | None = None,
                   reel_rate: float | None = None) -> float | None:
        """A command (stamp [s]; ω [rad/s], or φD [rad] and φ̇D [rad/s]) → a setpoint [N m], or None.

        Without ω, ω = φ̇D / (dφD/dφm) at the φm that M1 gives for φD (branch by the sign of
        φ̇D), held near the reel's turnarounds where the quotient is ill-conditioned.
        """
        if motor_speed is None and reel_angle is not None and reel_rate is not None:
            a = self.eccentric_ratio
            ratio = float(reel_from_motor_angle(motor_angle_from_reel(reel_angle, reel_rate, a), a)[1])
            if abs(ratio) > 0.3 * a:
                self._reel_speed = reel_rate / ratio
            motor_speed = self._reel_speed
        return None if motor_speed is None else self.on_motor(t, motor_speed)

    def on_motor(self, t: float, omega: float) -> float | None:
        """Stamp ``t`` [s] and motor speed ω [rad/s] → a setpoint [N m] to publish now, or None."""
        if not (math.isfinite(t) and math.isfinite(omega)) or omega <= 0.0:
            return None
        value = self.follower.update(t, self.table.at(omega / (2.0 * math.pi)))
        if self._sent is not None and (t - self._sent_t < self.settings.publish_period_s or value == self._sent):
            return None
        self._sent, self._sent_t = value, t
        self.published += 1
        return value


def model_table(params: FishParams, pes_stiffness: float, frequencies_hz: Sequence[float],
                convention: ModelConvention | None = None) -> tuple[ScheduleTable, list[float]]:
    """The offline κ1*(f) at κ2 [N m] and each frequency's lower bound κ1_min [N m].

    ``fish-twin schedule``'s table (M14 within M17–M18), one batch of steady states.
    """
    rows = schedule(params, frequencies_hz, pes_stiffness, convention=convention)
    return (ScheduleTable.of([(r.frequency_hz, r.aes_stiffness_optimal) for r in rows]),
            [r.aes_stiffness_min for r in rows])
