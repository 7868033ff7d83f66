"""From a stream of reel commands to the prescribed drive at any instant (MODEL.md §2).

A command carries the motor joint (φm and/or ω), the reel joint (φD and/or φ̇D), or both,
stamped with its time. :class:`DriveTrack` checks each command against the stream (order,
duplicates, gaps, restarts, ranges) and fuses it into a :class:`~fish_twin.live.drive_estimator.DriveEstimator`;
the drive over the interval since the previous command is the estimate's smooth polynomial.
What the twin assumes about the stream is in :mod:`fish_twin.live.drive_estimator`.
Pure Python: no ROS types; the nodes convert messages.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

from fish_twin.live.drive_estimator import DriveEstimate, DriveEstimator
from fish_twin.model.errors import FishTwinError
from fish_twin.model.kinematics import Drive, drive_from_motor, motor_angle_from_reel, reel_from_motor_angle
from fish_twin.model.params import FishParams

__all__ = ["MAX_ACCELERATION", "Command", "CommandRejected", "DriveTrack", "JointArrays", "StreamEvent",
           "joint_map"]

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

    @classmethod
    def of_joints(cls, stamp_s: float, values: dict[str, tuple[float | None, float | None, float | None]],
                  joints: tuple[str, str]) -> Command:
        """From :func:`joint_map`'s values of the (motor, reel) joints named ``joints``, stamped ``stamp_s`` [s]."""
        motor, reel = values.get(joints[0]), values.get(joints[1])
        return cls(stamp_s=stamp_s,
                   motor_angle=motor[0] if motor else None, motor_speed=motor[1] if motor else None,
                   reel_angle=reel[0] if reel else None, reel_rate=reel[1] if reel else None)


class JointArrays(Protocol):
    """What a sensor_msgs/JointState holds, whoever deserialized it (rclpy, rosbags)."""

    @property
    def name(self) -> Sequence[str]:
        """Joint names."""
    @property
    def position(self) -> Sequence[float]:
        """Positions [rad], one per name or none."""
    @property
    def velocity(self) -> Sequence[float]:
        """Velocities [rad/s], one per name or none."""
    @property
    def effort(self) -> Sequence[float]:
        """Efforts [N m], one per name or none."""


def joint_map(msg: JointArrays, allowed: tuple[str, ...], *, others: bool = False
              ) -> dict[str, tuple[float | None, float | None, float | None]]:
    """name → (position, velocity, effort), each None when the array is empty; raises CommandRejected on bad arrays.

    Joints not in ``allowed`` are refused (``unknown_joint``), or, with ``others``, left out.
    """
    names = list(msg.name)
    n = len(names)
    if n == 0:
        raise CommandRejected("empty", "JointState has no joints")
    if len(set(names)) != n:
        raise CommandRejected("duplicate_joint", f"duplicate joint names {names}")
    unknown = [x for x in names if x not in allowed]
    if unknown and not others:
        raise CommandRejected("unknown_joint", f"unknown joint(s) {unknown} (expected {', '.join(allowed)})")
    pos, vel, eff = list(msg.position), list(msg.velocity), list(msg.effort)
    if len(pos) not in (0, n) or len(vel) not in (0, n) or len(eff) not in (0, n):
        raise CommandRejected("mismatched_arrays",
                              f"{n} names but {len(pos)} positions, {len(vel)} velocities, {len(eff)} efforts")
    keep = [i for i, name in enumerate(names) if name in allowed]
    values = [a[i] for a in (pos, vel, eff) if a for i in keep]
    if not all(math.isfinite(v) for v in values):
        raise CommandRejected("non_finite", "JointState holds NaN or inf")
    return {names[i]: (float(pos[i]) if pos else None, float(vel[i]) if vel else None, float(eff[i]) if eff else None)
            for i in keep}


class StreamEvent(str, enum.Enum):
    """What a command did to the stream (besides being fused)."""

    CONTINUED = "continued"
    """The next command of the stream: the tail integrates up to it."""
    STARTED = "started"
    """The first command of a stream (or after a gap, or a controller restart): the tail starts from rest."""
    PENDING = "pending"
    """Kept, but the drive is not known yet (e.g. a first motor angle without a speed)."""


MAX_ACCELERATION = 1e5
"""Largest motor acceleration the drive is given [rad/s²] (0 → 1000 rad/s in 10 ms)."""

_RESTART_RUN = 10
"""Consecutive out-of-order (or far-ahead) commands that form a stream of their own: a controller restart."""


class DriveTrack:
    """The drive of a command stream, estimated from its commands.

    ``push`` validates a command against the stream and raises :class:`CommandRejected` without
    changing anything if it is refused: non-finite values, |rate| > ``max_rate``, |angle| >
    ``max_angle``, a reel angle beyond the eccentric's reach, a duplicate (same stamp), a stamp
    before the last (``stamp_out_of_order``), or one more than ``max_jump_s`` ahead
    (``stamp_jump``). A gap longer than ``max_gap_s`` starts the stream again; so does a
    controller restart: stamps that jump back by more than ``max_gap_s``, or
    ``_RESTART_RUN`` consecutive refused commands that follow one another as a stream.
    """

    def __init__(self, params: FishParams, *, max_gap_s: float = 0.5, max_rate: float = 1000.0,
                 max_jump_s: float = 3600.0, max_angle: float = 1e6) -> None:
        self.params = params
        self.max_gap_s = max_gap_s
        self.max_rate = max_rate
        self.max_jump_s = max_jump_s
        self.max_angle = max_angle
        self.a = params.transmission.eccentric_ratio
        self._reach = math.asin(self.a)          # the eccentric's largest reel angle (M1) [rad]
        self.estimator = DriveEstimator(self.a, max_late_s=max_gap_s)
        self._last: float | None = None          # stamp of the newest accepted command [s]
        self._previous: float | None = None      # the one before (start of the current interval)
        self._pending: Command | None = None      # a first command that did not fix φm and ω
        self._refused_run: list[float] = []      # stamps of consecutive out-of-order/far-ahead commands
        self._after: DriveEstimate | None = None    # the estimate at the newest command
        self.restarts = 0
        self.duplicates = 0
        self.without_rates = 0                   # accepted commands that carried no motor speed or reel rate
        self.last_had_rates = False              # whether the newest accepted one did

    @property
    def ready(self) -> bool:
        """True once two commands bracket an interval."""
        return self._previous is not None

    @property
    def last_stamp(self) -> float | None:
        """Stamp [s] of the newest accepted command, or None."""
        return self._last

    def reset(self) -> None:
        """Forget the stream; the next command starts it again (the tail from rest)."""
        self.estimator.reset()
        self._last = self._previous = None
        self._pending = None
        self._refused_run.clear()

    def _check_values(self, cmd: Command) -> None:
        values = (cmd.stamp_s, cmd.motor_angle, cmd.motor_speed, cmd.reel_angle, cmd.reel_rate)
        given = [v for v in values if v is not None]
        if not all(map(math.isfinite, given)):
            raise CommandRejected("non_finite", "command holds NaN or inf")
        if len(given) == 1:                      # the stamp alone
            raise CommandRejected("no_data", "command has neither a motor nor a reel position or rate")
        for rate in (cmd.motor_speed, cmd.reel_rate):
            if rate is not None and abs(rate) > self.max_rate:
                raise CommandRejected("out_of_range", f"rate {rate:.4g} rad/s beyond ±{self.max_rate:g}")
        for angle in (cmd.motor_angle, cmd.reel_angle):
            if angle is not None and abs(angle) > self.max_angle:
                raise CommandRejected("out_of_range", f"angle {angle:.4g} rad beyond ±{self.max_angle:g}")
        reach = self._reach
        if cmd.reel_angle is not None and abs(cmd.reel_angle) > reach + 1e-6:
            raise CommandRejected("out_of_range",
                                  f"reel angle {cmd.reel_angle:.4g} rad beyond the eccentric's reach ±{reach:.4g} rad")

    def _check_order(self, t: float) -> bool:
        """Whether ``t`` starts the stream again; raises for a command the stream refuses."""
        last = self._last
        if last is None:
            return True
        dt = t - last
        if dt > self.max_gap_s and dt <= self.max_jump_s:
            return True
        if 0.0 < dt <= self.max_jump_s:
            self._refused_run.clear()
            return False
        if dt == 0.0:
            self.duplicates += 1
            raise CommandRejected("duplicate", f"stamp {t:.9f} s repeats the last one")
        if dt < -self.max_gap_s:
            return True                                   # stamps jumped back: the controller restarted
        run = self._refused_run
        if run and not (0.0 < t - run[-1] <= self.max_gap_s):
            run.clear()
        run.append(t)
        if len(run) >= _RESTART_RUN:
            return True
        if dt > 0.0:
            raise CommandRejected("stamp_jump", f"stamp jumps {dt:.4g} s ahead (more than {self.max_jump_s:g} s)")
        raise CommandRejected("stamp_out_of_order", f"stamp {t:.9f} s is before the last {last:.9f} s")

    def push(self, cmd: Command) -> StreamEvent:
        """Accept a command (or raise :class:`CommandRejected` and keep the state)."""
        self._check_values(cmd)
        restart = self._check_order(cmd.stamp_s)
        self.last_had_rates = cmd.motor_speed is not None or cmd.reel_rate is not None
        if not self.last_had_rates:
            self.without_rates += 1
        if restart:
            if self._last is not None:
                self.restarts += 1
            self.reset()
            return self._start(cmd)
        if not self.estimator.ready:
            return self._start(cmd)
        self.estimator.predict(cmd.stamp_s)
        self._fuse(cmd)
        self._after = self.estimator.estimate()
        self._previous, self._last = self._last, cmd.stamp_s
        return StreamEvent.CONTINUED

    def _fuse(self, cmd: Command) -> None:
        # Rates first: they do not depend on the stamp's timing at constant speed, so they pin ω and
        # α before a late stamp's angle is weighed (angle first, one 2.8 ms late stamp right after
        # the start set α to -18.6 rad/s², and the drive's phase ended 2.8 rad off the commands).
        est = self.estimator
        if cmd.motor_speed is not None:
            est.update_motor_speed(cmd.motor_speed)
        if cmd.reel_rate is not None:
            est.update_reel_rate(cmd.reel_rate)
        if cmd.motor_angle is not None:
            est.update_motor_angle(cmd.motor_angle)
        if cmd.reel_angle is not None:
            est.update_reel_angle(cmd.reel_angle)

    def _start(self, cmd: Command) -> StreamEvent:
        """Initialise the estimate from one command (or two, when one does not fix φm and ω)."""
        t = cmd.stamp_s
        angle, speed = self._initial_motion(cmd)
        if angle is None or speed is None:
            self._pending = cmd
            self._last = t
            return StreamEvent.PENDING
        sigma = max(abs(speed), 1.0)
        self.estimator.start(t, angle, speed, angle_sigma=1e-3,
                             speed_sigma=1e-6 * sigma if self._speed_given(cmd) else 0.5 * sigma)
        self._after = self.estimator.estimate()
        self._last, self._previous, self._pending = t, None, None
        self._refused_run.clear()
        return StreamEvent.STARTED

    @staticmethod
    def _speed_given(cmd: Command) -> bool:
        return cmd.motor_speed is not None

    def _initial_motion(self, cmd: Command) -> tuple[float | None, float | None]:
        """φm [rad] and ω [rad/s] of a first command, where it fixes them (else with the pending one)."""
        a = self.a
        pending = self._pending
        gap_ok = pending is not None and 0.0 < cmd.stamp_s - pending.stamp_s <= self.max_gap_s
        angle = cmd.motor_angle
        if angle is None and cmd.reel_angle is not None:
            # The branch of M1's inverse: from the reel rate, else from the advance since the pending angle.
            rising = cmd.reel_rate if cmd.reel_rate is not None else (
                cmd.reel_angle - pending.reel_angle if gap_ok and pending is not None
                and pending.reel_angle is not None else None)
            if rising is None:
                return None, None
            angle = float(motor_angle_from_reel(cmd.reel_angle, rising if rising else 1.0, a))
        speed = cmd.motor_speed
        if speed is None and cmd.reel_rate is not None:
            ratio = float(reel_from_motor_angle(angle if angle is not None else 0.0, a)[1])
            if abs(ratio) > 0.05 * a:
                speed = cmd.reel_rate / ratio
        if speed is None and angle is not None and gap_ok and pending is not None:
            before = pending.motor_angle
            if before is None and pending.reel_angle is not None:
                before = float(motor_angle_from_reel(pending.reel_angle, cmd.reel_angle - pending.reel_angle
                                                     if cmd.reel_angle is not None else 1.0, a))
            if before is not None:
                # Two angles without speeds: the forward advance between them.
                speed = ((angle - before) % TWO_PI) / (cmd.stamp_s - pending.stamp_s)
        if angle is None and speed is not None:
            angle = 0.0                          # speed only: the phase origin is arbitrary
        return angle, speed

    def interval(self) -> tuple[float, float]:
        """(t0, t1) [s] of the current interval: the previous command's stamp and the newest."""
        assert self._previous is not None and self._last is not None
        return self._previous, self._last

    def estimate(self) -> DriveEstimate:
        """The motion estimated at the newest command."""
        return self.estimator.estimate()

    def motion_at(self, t: float) -> tuple[float, float, float]:
        """(φm [rad], ω [rad/s], α [rad/s²]) at ``t`` [s]: the newest estimate's polynomial.

        Over the interval since the previous command the drive is the newest estimate
        extrapolated backwards, so φ, ω and α are mutually consistent (a smooth blend from the
        previous estimate was tried: it adds acceleration noise and was worse on jittery streams).
        """
        assert self._after is not None
        phi, w, acc = self._after.at(t)
        # The motion the tail is driven with stays within what a command may ask for.
        return phi, min(max(w, -self.max_rate), self.max_rate), min(max(acc, -MAX_ACCELERATION), MAX_ACCELERATION)

    def drive_at(self, t: float) -> Drive:
        """The prescribed drive at time ``t`` [s] from the estimated motion (M1–M3)."""
        phi, w, acc = self.motion_at(t)
        return drive_from_motor(phi, w, self.params, acc)

    def motor_angle(self) -> float:
        """Motor angle φm [rad] at the newest command, in [0, 2π)."""
        return self.estimator.estimate().angle % TWO_PI
