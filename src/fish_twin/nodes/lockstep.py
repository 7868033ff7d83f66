"""Sim mode's lockstep, the consumer side: acknowledgements on ``sim/ack``.

A node that consumes the command stream in simulated time (tail_dynamics, motor_power,
bag_recorder, or a user's node) publishes std_msgs/Header on ``sim/ack``: ``frame_id`` its node
name, ``stamp`` the newest command stamp it has handled. Its first ack waits until ``ready()``
(its subscriptions matched); then it acks every ``ack_period_s`` of stamp time and, as a
heartbeat, every 0.25 s of wall time; the commander publishes commands only
within ``lockstep_window_s`` of the slowest consumer's ack, and notices a consumer silent for
1 s. Nothing is sent in wall-time mode.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from rclpy.clock import Clock
from rclpy.clock_type import ClockType
from rclpy.node import Node
from std_msgs.msg import Header

from fish_twin.interfaces import SIM_ACK, set_stamp
from fish_twin.nodes.qos import qos_profile

__all__ = ["HEARTBEAT_S", "LockstepAck"]

HEARTBEAT_S = 0.25
"""Wall seconds between heartbeat acks (the commander's silence limit is 1 s)."""


class LockstepAck:
    """Publishes a node's acknowledgements in sim mode (see the module docstring)."""

    def __init__(self, node: Node, *, ready: Callable[[], bool] = lambda: True, ack_period_s: float = 0.02) -> None:
        self.enabled = bool(node.get_parameter("use_sim_time").value)
        self._node = node
        self._ready = ready
        self._is_ready = False
        self._period_ns = round(ack_period_s * 1e9)
        self._handled_ns = 0
        self._sent_ns = -1
        self._pub: Any = None
        if self.enabled:
            self._pub = node.create_publisher(Header, SIM_ACK.name, qos_profile(SIM_ACK))
            node.create_timer(HEARTBEAT_S, self._heartbeat, clock=Clock(clock_type=ClockType.STEADY_TIME))

    def handled(self, stamp_ns: int) -> None:
        """The node has handled the command (or its result) stamped ``stamp_ns``."""
        if not self.enabled:
            return
        if stamp_ns > self._handled_ns:
            self._handled_ns = stamp_ns
        if self._handled_ns - self._sent_ns >= self._period_ns:
            self._send()

    def _heartbeat(self) -> None:
        # The first ack declares the node: only once its subscriptions have matched their
        # publishers, or the first commands would go out before it can receive them.
        if not self._is_ready:
            self._is_ready = self._ready()
            if not self._is_ready:
                return
        self._send()

    def _send(self) -> None:
        msg = Header(frame_id=self._node.get_name())
        set_stamp(msg.stamp, self._handled_ns)
        self._sent_ns = self._handled_ns
        self._pub.publish(msg)
