"""Conversions between ROS messages and model values, with the refusal reasons of bad input."""

from __future__ import annotations

import math
from typing import Any

from sensor_msgs.msg import JointState

from fish_twin.interfaces import COMMAND_JOINTS
from fish_twin.live.command import Command, CommandRejected
from fish_twin.nodes.stamps import StampOrigin

__all__ = ["COMMAND_JOINTS", "command_from_joint_state", "joint_map"]


def joint_map(msg: JointState, allowed: tuple[str, ...]
              ) -> dict[str, tuple[float | None, float | None, float | None]]:
    """name → (position, velocity, effort), each None when the array is empty; raises CommandRejected on bad arrays."""
    names = list(msg.name)
    n = len(names)
    if n == 0:
        raise CommandRejected("empty", "JointState has no joints")
    if len(set(names)) != n:
        raise CommandRejected("duplicate_joint", f"duplicate joint names {names}")
    unknown = [x for x in names if x not in allowed]
    if unknown:
        raise CommandRejected("unknown_joint", f"unknown joint(s) {unknown} (expected {', '.join(allowed)})")
    pos, vel, eff = list(msg.position), list(msg.velocity), list(msg.effort)
    if len(pos) not in (0, n) or len(vel) not in (0, n) or len(eff) not in (0, n):
        raise CommandRejected("mismatched_arrays",
                              f"{n} names but {len(pos)} positions, {len(vel)} velocities, {len(eff)} efforts")
    values = [*pos, *vel, *eff]
    if not all(math.isfinite(v) for v in values):
        raise CommandRejected("non_finite", "JointState holds NaN or inf")
    return {name: (pos[i] if pos else None, vel[i] if vel else None, eff[i] if eff else None)
            for i, name in enumerate(names)}


def command_from_joint_state(msg: Any, origin: StampOrigin, receive_ns: int | None = None,
                             joints: tuple[str, str] = COMMAND_JOINTS) -> Command:
    """A ``reel/command`` JointState → :class:`Command` (time relative to ``origin``).

    ``receive_ns`` [ns since the clock's epoch], when given, times the command instead of its
    header stamp (``command_stamps: receive``), which is then not read at all. ``joints`` are the
    names of the motor and reel joints (``command_joints``).
    Raises CommandRejected with a reason.
    """
    motor_name, reel_name = joints
    values = joint_map(msg, joints)
    if receive_ns is not None:
        stamp = origin.seconds_of_ns(receive_ns)
    elif msg.header.stamp.sec == 0 and msg.header.stamp.nanosec == 0:
        raise CommandRejected("zero_stamp", "command stamp is zero (unset header.stamp): stamp the commands, or "
                                            "time them on arrival with command_stamps: receive "
                                            "(run_twin.py --command-stamps receive)")
    else:
        stamp = origin.seconds(msg.header.stamp)
    motor = values.get(motor_name)
    reel = values.get(reel_name)
    return Command(stamp_s=stamp,
                   motor_angle=motor[0] if motor else None, motor_speed=motor[1] if motor else None,
                   reel_angle=reel[0] if reel else None, reel_rate=reel[1] if reel else None)
