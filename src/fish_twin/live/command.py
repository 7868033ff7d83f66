"""From a stream of reel commands to the prescribed drive at any instant (MODEL.md §2).

A command carries the motor joint (φm, ω), the reel joint (φD, φ̇D), or both, stamped with its
time. Between two consecutive commands the drive is a cubic Hermite interpolation of the motor
angle (exact for a constant-speed motor) or, for reel-only commands, of the reel angle. Missing
rates are derived from the stamps. Pure Python: no ROS types; the nodes convert messages.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

from fish_twin.model.errors import FishTwinError
from fish_twin.model.kinematics import (
    Drive,
    ReelMotion,
    drive_from_motor,
    drive_from_reel,
    motor_angle_from_reel,
    reel_from_motor_angle,
)
from fish_twin.model.params import FishParams

__all__ = ["Command", "CommandRejected", "DriveJoint", "DriveTrack", "cubic", "hermite"]

TWO_PI = 2.0 * math.pi


class CommandRejected(FishTwinError, ValueError):
    """A command the tracker refuses; ``reason`` is a short machine-readable code."""

    def __init__(self, reason: str, message: str) -> None:
        super().__init__(message)
        self.reason = reason


@dataclass(frozen=True)
class Command:
    """One reel command. Angles in rad, rates in rad/s, stamp in s. ``None`` = not sent."""

    stamp_s: float
    motor_angle: float | None = None
    motor_speed: float | None = None
    reel_angle: float | None = None
    reel_rate: float | None = None


def hermite(t: float, t0: float, t1: float, x0: float, v0: float, x1: float, v1: float
            ) -> tuple[float, float, float]:
    """Cubic Hermite through (x0, v0) at t0 and (x1, v1) at t1: value, rate, acceleration at t."""
    h = t1 - t0
    s = (t - t0) / h
    s2, s3 = s * s, s * s * s
    value = (2 * s3 - 3 * s2 + 1) * x0 + (s3 - 2 * s2 + s) * h * v0 + (-2 * s3 + 3 * s2) * x1 + (s3 - s2) * h * v1
    rate = ((6 * s2 - 6 * s) * x0 + (-6 * s2 + 6 * s) * x1) / h + (3 * s2 - 4 * s + 1) * v0 + (3 * s2 - 2 * s) * v1
    acc = ((12 * s - 6) * (x0 - x1) / h + (6 * s - 4) * v0 + (6 * s - 2) * v1) / h
    return value, rate, acc


def cubic(t: float, ts: tuple[float, ...], xs: tuple[float, ...]) -> tuple[float, float, float]:
    """The cubic through four points (Newton form): value, rate and acceleration at t."""
    t0, t1, t2, t3 = ts
    c0 = xs[0]
    d01, d12, d23 = (xs[1] - xs[0]) / (t1 - t0), (xs[2] - xs[1]) / (t2 - t1), (xs[3] - xs[2]) / (t3 - t2)
    d012, d123 = (d12 - d01) / (t2 - t0), (d23 - d12) / (t3 - t1)
    c1, c2, c3 = d01, d012, (d123 - d012) / (t3 - t0)
    u0, u1, u2 = t - t0, t - t1, t - t2
    value = c0 + u0 * (c1 + u1 * (c2 + u2 * c3))
    rate = c1 + c2 * (u0 + u1) + c3 * (u0 * u1 + u0 * u2 + u1 * u2)
    acc = 2.0 * c2 + 2.0 * c3 * (u0 + u1 + u2)
    return value, rate, acc


def _derivative(x: tuple[float, ...], t: tuple[float, ...]) -> float:
    """Rate at the newest sample from the last two or three (non-uniform backward difference)."""
    if len(x) == 2:
        return (x[1] - x[0]) / (t[1] - t[0])
    h1, h2 = t[1] - t[0], t[2] - t[1]
    return (x[0] * h2 / (h1 * (h1 + h2)) - x[1] * (h1 + h2) / (h1 * h2)
            + x[2] * (h1 + 2 * h2) / (h2 * (h1 + h2)))


class DriveJoint(str, enum.Enum):
    """Which joint of a command defines the drive."""

    MOTOR = "motor"
    """φm and ω (the motor turns the eccentric; M1 gives the reel)."""
    REEL = "reel"
    """φD and φ̇D (reel-only streams)."""


@dataclass(frozen=True)
class _Knot:
    stamp_s: float
    mode: DriveJoint
    angle: float         # φm unwrapped (motor) or φD (reel) [rad]
    rate: float          # ω or φ̇D [rad/s]
    derived: bool        # the rate was derived from the stamps


class DriveTrack:
    """The drive between the two newest commands of a stream.

    ``push`` validates a command against the stream (stamps strictly increasing, gaps at most
    ``max_gap_s``, |ω| and |φ̇D| within ``max_rate``, angles within ``max_angle``) and raises
    :class:`CommandRejected` without changing anything if it is refused. A gap larger than
    ``max_gap_s`` restarts the track (:attr:`restarted` becomes True: the caller decides what a
    restart means, e.g. hold); a jump larger than ``max_jump_s`` is refused as a bad stamp.
    """

    def __init__(self, params: FishParams, *, max_gap_s: float = 0.5, max_rate: float = 1000.0,
                 max_jump_s: float = 3600.0, max_angle: float = 1e6) -> None:
        self.params = params
        self.max_gap_s = max_gap_s
        self.max_rate = max_rate
        self.max_jump_s = max_jump_s
        self.max_angle = max_angle
        self._knots: list[_Knot] = []
        self._raw: list[tuple[float, float]] = []      # (stamp, angle) history for rate estimates
        self.restarted = False

    @property
    def ready(self) -> bool:
        """True once two commands bracket an interval."""
        return len(self._knots) == 2

    @property
    def last_stamp(self) -> float | None:
        """Stamp [s] of the newest accepted command, or None."""
        return self._knots[-1].stamp_s if self._knots else None

    def reset(self) -> None:
        """Forget the stream; the next input starts afresh."""
        self._knots.clear()
        self._raw.clear()

    def push(self, cmd: Command) -> bool:
        """Accept a command (or raise :class:`CommandRejected` and keep the state).

        Returns False for a first motor command without a speed: it is kept to derive the next
        command's speed but defines no drive yet.
        """
        values = (cmd.stamp_s, cmd.motor_angle, cmd.motor_speed, cmd.reel_angle, cmd.reel_rate)
        if any(v is not None and not math.isfinite(v) for v in values):
            raise CommandRejected("non_finite", "command holds NaN or inf")
        mode = (DriveJoint.MOTOR if cmd.motor_angle is not None
                else DriveJoint.REEL if cmd.reel_angle is not None else None)
        if mode is None:
            raise CommandRejected("no_position", "command has neither a motor nor a reel position")
        rate = cmd.motor_speed if mode is DriveJoint.MOTOR else cmd.reel_rate
        angle = float(cmd.motor_angle if mode is DriveJoint.MOTOR else cmd.reel_angle)  # type: ignore[arg-type]
        if mode is DriveJoint.REEL and abs(angle) > math.asin(self.params.transmission.eccentric_ratio) + 1e-6:
            raise CommandRejected("out_of_range",
                                  f"reel angle {angle:.4g} rad beyond the eccentric's reach "
                                  f"±{math.asin(self.params.transmission.eccentric_ratio):.4g} rad")
        if rate is not None and abs(rate) > self.max_rate:
            raise CommandRejected("out_of_range", f"rate {rate:.4g} rad/s beyond ±{self.max_rate:g}")
        if abs(angle) > self.max_angle:
            raise CommandRejected("out_of_range", f"angle {angle:.4g} rad beyond ±{self.max_angle:g}")
        self.restarted = False
        if not self._knots and self._raw and cmd.stamp_s <= self._raw[-1][0]:
            raise CommandRejected("stamp_not_increasing",
                                  f"stamp {cmd.stamp_s:.9f} s is not after the last {self._raw[-1][0]:.9f} s")
        last = self._knots[-1] if self._knots else None
        if last is not None:
            dt = cmd.stamp_s - last.stamp_s
            if dt <= 0.0:
                raise CommandRejected("stamp_not_increasing",
                                      f"stamp {cmd.stamp_s:.9f} s is not after the last {last.stamp_s:.9f} s")
            if dt > self.max_jump_s:
                raise CommandRejected("stamp_jump", f"stamp jumps {dt:.4g} s ahead (more than {self.max_jump_s:g} s)")
            if dt > self.max_gap_s or mode != last.mode:
                self.reset()
                self.restarted = True
                last = None
        if mode is DriveJoint.MOTOR and last is not None:
            # Unwrap: pick the branch nearest to what the speeds predict.
            guess = last.angle + 0.5 * (last.rate + (rate if rate is not None else last.rate)) * (
                cmd.stamp_s - last.stamp_s)
            angle = angle + TWO_PI * round((guess - angle) / TWO_PI)
        if mode is DriveJoint.MOTOR and last is None and self._raw and rate is None:
            # The motor angle before this one came without a speed: unwrap against it.
            prev = self._raw[-1][1]
            angle = angle + TWO_PI * round((prev - angle) / TWO_PI)
            if angle <= prev:
                angle += TWO_PI
        history = [*self._raw[-3:], (cmd.stamp_s, angle)]
        derived = rate is None
        if rate is None:
            if len(history) < 2:
                if mode is DriveJoint.MOTOR:
                    self._raw = history
                    return False
                rate = 0.0
            else:
                rate = _derivative(tuple(a for _, a in history[-3:]), tuple(s for s, _ in history[-3:]))
            if abs(rate) > self.max_rate:
                raise CommandRejected("out_of_range", f"derived rate {rate:.4g} rad/s beyond ±{self.max_rate:g}")
        self._raw = history
        self._knots = [*self._knots[-1:], _Knot(cmd.stamp_s, mode, angle, float(rate), derived)]
        return True

    def interval(self) -> tuple[float, float]:
        """(t0, t1) [s] of the current interval."""
        return self._knots[0].stamp_s, self._knots[1].stamp_s

    def drive_at(self, t: float) -> Drive:
        """The prescribed drive at time ``t`` [s].

        ``t`` lies within the current interval, or the drive is the newest command's if only one is known.
        """
        if len(self._knots) == 1:
            k = self._knots[0]
            return self._drive(k.mode, k.angle, k.rate, 0.0)
        k0, k1 = self._knots
        if k1.derived and k1.mode is DriveJoint.REEL and len(self._raw) == 4:
            # Rates derived from positions: the cubic through the last four positions gives
            # consistent value, rate and acceleration (Hermite's acceleration would amplify
            # the derived rates' error by 4/h).
            x, v, a = cubic(t, tuple(s for s, _ in self._raw), tuple(x for _, x in self._raw))
        else:
            x, v, a = hermite(t, k0.stamp_s, k1.stamp_s, k0.angle, k0.rate, k1.angle, k1.rate)
        return self._drive(k0.mode, x, v, a)

    def motor_angle(self) -> float:
        """Motor angle φm [rad] at the newest command, in [0, 2π) (derived from the reel if needed)."""
        k = self._knots[-1]
        if k.mode is DriveJoint.MOTOR:
            return k.angle % TWO_PI
        return float(motor_angle_from_reel(k.angle, k.rate, self.params.transmission.eccentric_ratio)) % TWO_PI

    def _drive(self, mode: DriveJoint, x: float, v: float, a: float) -> Drive:
        if mode is DriveJoint.MOTOR:
            return drive_from_motor(x, v, self.params, a)
        # The eccentric's ratio dφD/dφm from the motor angle that the reel angle implies.
        ratio = reel_from_motor_angle(motor_angle_from_reel(x, v, self.params.transmission.eccentric_ratio),
                                      self.params.transmission.eccentric_ratio)[1]
        return drive_from_reel(ReelMotion(x, v, a, float(ratio)), self.params)
