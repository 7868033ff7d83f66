"""``reel/command`` read one way by every node that takes it (tail_dynamics, stiffness_scheduler).

Two parameters say how a controller's commands look, declared by each of those nodes from
:func:`command_input_specs`:

- ``command_joints`` (``"motor,reel"``): the names of the motor and reel joints in the
  JointState, comma separated. A controller that calls them ``tail_motor`` and ``reel_joint`` is
  read with ``tail_motor,reel_joint``; any other joint in a command is refused (``unknown_joint``).
- ``command_stamps`` (``header``): time each command by its ``header.stamp`` (an unset one is
  refused, ``zero_stamp``), or ``receive``: by its receive time on the node's clock, read per
  command and kept strictly increasing, for controllers that do not stamp. The node's outputs
  then carry that time.
"""

from __future__ import annotations

from typing import Any

from fish_twin.interfaces import COMMAND_JOINTS, joint_pair, stamp_ns
from fish_twin.live.command import Command
from fish_twin.nodes.messages import command_from_joint_state
from fish_twin.nodes.parameters import ParamSpec
from fish_twin.nodes.stamps import StampOrigin

__all__ = ["CommandInput", "command_input_specs"]

STAMP_SOURCES = ("header", "receive")


def _check_joints(value: Any) -> str | None:
    try:
        joint_pair(str(value))
    except ValueError as exc:
        return str(exc)
    return None


def command_input_specs() -> tuple[ParamSpec, ...]:
    """The two parameters of a node that reads ``reel/command`` (see the module docstring)."""
    return (
        ParamSpec("command_joints", ",".join(COMMAND_JOINTS), "names of the command's motor and reel joints, "
                  "comma separated", read_only=True, validate=_check_joints),
        ParamSpec("command_stamps", "header", "time each command by its header.stamp, or by its receive time on "
                  "this node's clock (for controllers that leave the stamp unset; the times then carry the "
                  "transport's delay and jitter); wall-time mode only", choices=STAMP_SOURCES),
    )


class CommandInput:
    """Commands → :class:`Command` with one node's joint names, stamp source and time origin.

    ``node`` is the rclpy node (its clock and its two parameters); ``allow_receive`` False keeps
    header stamps whatever ``command_stamps`` says (sim mode: lockstep acknowledges by them).
    """

    def __init__(self, node: Any, *, allow_receive: bool = True) -> None:
        self._node = node
        self._allow_receive = allow_receive
        self.origin = StampOrigin()
        self.joints = joint_pair(str(node.get_parameter("command_joints").value))
        self.receive = False
        self._last_ns = 0
        self.configure()

    def configure(self) -> None:
        """Read ``command_stamps`` again (after a parameter set)."""
        receive = self._node.get_parameter("command_stamps").value == "receive"
        logger = self._node.get_logger()
        if receive and not self._allow_receive:
            logger.error("command_stamps: receive is for wall-time mode; in sim mode the commander's stamps are used")
            receive = False
        if receive != self.receive:
            logger.info("commands timed by their " + ("receive time" if receive else "header stamps"))
        self.receive = receive

    def read(self, msg: Any) -> tuple[Command, int]:
        """The command in ``msg`` and the time it is taken at [ns since the clock's epoch].

        Raises CommandRejected with a reason (``zero_stamp`` only in header mode).
        """
        if not self.receive:
            return command_from_joint_state(msg, self.origin, joints=self.joints), stamp_ns(msg.header.stamp)
        # Read for each command, not once per burst: commands taken in one wake-up would otherwise
        # share a time, and all but the first be refused as out of order.
        ns = max(self._node.get_clock().now().nanoseconds, self._last_ns + 1)
        command = command_from_joint_state(msg, self.origin, ns, joints=self.joints)
        self._last_ns = ns
        return command, ns
