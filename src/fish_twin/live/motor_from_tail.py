"""Motor torque and power from the tail's joint state alone (what motor_power computes, M1–M12).

The reel follows from the AES joint: φD = β/g = 2θ1/g and φ̇D = 2θ̇1/g (M2); the motor angle
from inverting M1 (branch by the sign of φ̇D), ω = φ̇D / (dφD/dφm) where that is well
conditioned (held through the reel's turnarounds), and the drive (φ̈D, dφD/dφm) from M1 at
that angle and speed. Nothing is differentiated over stamps, which may be microseconds apart.
Used by the motor_power node and by ``fish-twin simulate --bag`` so that both give the same numbers.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from fish_twin.model.kinematics import Drive, drive_from_motor, motor_angle_from_reel, reel_from_motor_angle
from fish_twin.model.params import FishParams, ModelConvention
from fish_twin.model.transmission import aes_energy, motor_torque, power_split

__all__ = ["MotorFromTail", "MotorSample"]

MAX_GAP_S = 0.5
"""A longer gap between tail states: the speed is not re-estimated across it."""

_WELL_CONDITIONED = 0.3
"""|dφD/dφm| above this fraction of its largest value (a) gives ω from the reel rate."""


@dataclass(frozen=True)
class MotorSample:
    """φm [rad] in [0, 2π), ω [rad/s], A [W], B [rad²/s], P_m [W], T_m [N m], E_aes [J]."""

    phase: float
    omega: float
    drive: Drive
    a: float
    b: float
    power: float
    torque: float
    energy: float


class MotorFromTail:
    """Turns a stream of (t, θ1, θ̇1, τJ1) into motor samples for an installed κ1."""

    def __init__(self, params: FishParams) -> None:
        self.params = params
        self._last: tuple[float, float] | None = None
        self._omega = 0.0

    def reset(self) -> None:
        """Forget the stream; the next input starts afresh."""
        self._last = None

    def _speed(self, t: float, phase: float, reel_rate: float) -> float:
        """ω [rad/s] from the tail's own rate: φ̇D / (dφD/dφm) (M1), never from stamp differences.

        Near the reel's turnaround dφD/dφm → 0 and the quotient is ill-conditioned: there the last
        good ω is kept (the motor's speed is smooth), or, with none yet, the phase advance is used.
        """
        ratio = float(reel_from_motor_angle(phase, self.params.transmission.eccentric_ratio)[1])
        if abs(ratio) > _WELL_CONDITIONED * self.params.transmission.eccentric_ratio:
            self._omega = reel_rate / ratio
        elif self._last is not None and 0.0 < t - self._last[0] <= MAX_GAP_S and self._omega == 0.0:
            t0, p0 = self._last
            self._omega = ((phase - p0) % (2.0 * math.pi)) / (t - t0)
        return self._omega

    def sample(self, t: float, theta1: float, theta1_rate: float, joint_torque: float, aes_stiffness: float,
               convention: ModelConvention | None = None) -> MotorSample:
        """The motor at time ``t`` [s] (strictly after the previous sample)."""
        if self._last is not None and t <= self._last[0]:
            raise ValueError(f"tail state at {t:.9f} s is not after the last {self._last[0]:.9f} s")
        tr = self.params.transmission
        reel_rate = 2.0 * theta1_rate / tr.reel_ratio
        phase = float(motor_angle_from_reel(2.0 * theta1 / tr.reel_ratio, reel_rate, tr.eccentric_ratio)) % (
            2.0 * math.pi)
        omega = self._speed(t, phase, reel_rate)
        self._last = (t, phase)
        drive = drive_from_motor(phase, omega, self.params)
        a, b = power_split(joint_torque, drive, self.params, convention)
        return MotorSample(phase, omega, drive, float(a), float(b), float(a) + aes_stiffness * float(b),
                           float(motor_torque(joint_torque, drive, aes_stiffness, self.params, convention)),
                           float(aes_energy(aes_stiffness, drive.beta)))
