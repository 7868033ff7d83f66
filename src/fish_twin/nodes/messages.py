"""Conversions between ROS messages and model values, with the refusal reasons of bad input."""

from __future__ import annotations

import importlib
from typing import Any

from fish_twin.interfaces import COMMAND_JOINTS
from fish_twin.live.command import Command, CommandRejected, joint_map
from fish_twin.nodes.stamps import StampOrigin

__all__ = ["COMMAND_JOINTS", "command_from_joint_state", "joint_map", "message_class"]


def command_from_joint_state(msg: Any, origin: StampOrigin, receive_ns: int | None = None,
                             joints: tuple[str, str] = COMMAND_JOINTS) -> Command:
    """A ``reel/command`` JointState → :class:`Command` (time relative to ``origin``).

    ``receive_ns`` [ns since the clock's epoch], when given, times the command instead of its
    header stamp (``command_stamps: receive``), which is then not read at all. ``joints`` are the
    names of the motor and reel joints (``command_joints``).
    Raises CommandRejected with a reason.
    """
    values = joint_map(msg, joints)
    if receive_ns is not None:
        stamp = origin.seconds_of_ns(receive_ns)
    elif msg.header.stamp.sec == 0 and msg.header.stamp.nanosec == 0:
        raise CommandRejected("zero_stamp", "command stamp is zero (unset header.stamp): stamp the commands, or "
                                            "time them on arrival with command_stamps: receive "
                                            "(run_twin.py --command-stamps receive)")
    else:
        stamp = origin.seconds(msg.header.stamp)
    return Command.of_joints(stamp, values, joints)


def message_class(type_name: str) -> Any:
    """``pkg/msg/Type`` → the Python message class (ImportError/AttributeError if it is not installed)."""
    pkg, _, name = type_name.split("/")
    return getattr(importlib.import_module(f"{pkg}.msg"), name)
