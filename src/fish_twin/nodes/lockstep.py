"""Sim mode's lockstep, the consumer side: acknowledgements on ``sim/ack``.

A node that consumes the command stream in simulated time (tail_dynamics, motor_power,
bag_recorder, or a user's node) publishes std_msgs/Header on ``sim/ack``: ``frame_id`` its node
name, ``stamp`` the newest command stamp it has handled. Its first ack waits until ``ready()``
(its subscriptions matched); then it acks every ``ack_period_s`` of stamp time and, as a
heartbeat, every 0.25 s of wall time. The commander publishes commands only within
``lockstep_window_s`` of the slowest consumer's ack, and notices a consumer silent for 1 s.

A consumer with a resume point (motor_power) opens its data subscription only once it knows
whether it replaces a killed one: the commander publishes ``sim/resume`` (the silent consumer's
last ack), and the respawned node skips what was handled before; the tail states it missed
meanwhile are kept for it (transient-local in sim mode). Nothing is sent in wall-time mode.

:class:`Outbox`: in sim mode a node's outputs for one drained burst of input go out together at
its end, then one ack: the next node gets a burst it drains in one wake-up, and a consumer
that acks every input acks once per burst. In wall-time mode they go out at once (latency).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from rclpy.clock import Clock
from rclpy.clock_type import ClockType
from rclpy.node import Node
from std_msgs.msg import Header

from fish_twin.interfaces import SIM_ACK, SIM_RESUME, set_stamp, stamp_ns
from fish_twin.nodes.qos import qos_profile

__all__ = ["HEARTBEAT_S", "RESUME_WAIT_S", "LockstepAck", "Outbox"]

HEARTBEAT_S = 0.25
"""Wall seconds between heartbeat acks (the commander's silence limit is 1 s)."""
RESUME_WAIT_S = 1.5
"""Wall seconds a consumer with a resume point waits for ``sim/resume`` at start (none: a first start).

Longer than the commander's silence limit (1 s) plus a heartbeat: a replacement can be up
before the commander has noticed its predecessor's death (a 0.5 s wait lost that race once in
a clean CI run), and a ``sim/resume`` that still comes later is taken all the same."""


class LockstepAck:
    """Publishes a node's acknowledgements in sim mode (see the module docstring)."""

    def __init__(self, node: Node, *, ready: Callable[[], bool] = lambda: True, ack_period_s: float = 0.02,
                 resume: Callable[[], None] | None = None) -> None:
        self.enabled = bool(node.get_parameter("use_sim_time").value)
        self._node = node
        self._ready = ready
        self._is_ready = False
        self.resume_ns: int | None = None    # a respawned consumer skips what its predecessor handled
        self._resume = resume
        self._resume_timer: Any = None
        self._period_ns = round(ack_period_s * 1e9)
        self._handled_ns = 0
        self._sent_ns = -1
        self._pub: Any = None
        if self.enabled:
            self._pub = node.create_publisher(Header, SIM_ACK.name, qos_profile(SIM_ACK))
            node.create_timer(HEARTBEAT_S, self._heartbeat, clock=Clock(clock_type=ClockType.STEADY_TIME))
        if resume is not None and self.enabled:
            node.create_subscription(Header, SIM_RESUME.name, self._on_resume, qos_profile(SIM_RESUME))
            self._resume_timer = node.create_timer(RESUME_WAIT_S, self._resumed,
                                                   clock=Clock(clock_type=ClockType.STEADY_TIME))
        elif resume is not None:
            resume()

    def _on_resume(self, msg: Header) -> None:
        # Taken even after the wait (the data subscription already open): skip() then drops
        # what the predecessor had handled.
        if msg.frame_id == self._node.get_name():
            self.resume_ns = stamp_ns(msg.stamp)
            self._node.get_logger().info(f"resuming after {self.resume_ns * 1e-9:.6f} s (respawned in sim mode)")
            self._resumed()

    def _resumed(self) -> None:
        """The resume point is known (or there is none): the node opens its data subscriptions."""
        if self._resume_timer is not None:
            self._resume_timer.cancel()
        callback, self._resume = self._resume, None
        if callback is not None:
            callback()

    def skip(self, stamp_ns: int) -> bool:
        """Whether a message stamped ``stamp_ns`` was handled by the consumer this one replaces."""
        return self.resume_ns is not None and stamp_ns <= self.resume_ns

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


class Outbox:
    """A node's outputs in sim mode: held for the burst being drained, then published and acked.

    ``publish`` and ``handled`` during a burst; ``flush`` at its end (the draining subscription's
    ``on_drained``) publishes in order, then acks the newest stamp handled. With the lockstep
    disabled (wall-time mode) ``publish`` publishes at once and ``flush`` has nothing to do.
    """

    def __init__(self, lockstep: LockstepAck) -> None:
        self._lockstep = lockstep
        self.batched = lockstep.enabled
        self._pending: list[tuple[Any, Any]] = []
        self._handled_ns: int | None = None

    def publish(self, publisher: Any, msg: Any) -> None:
        """Publish ``msg`` (sim mode: at the end of the burst)."""
        if self.batched:
            self._pending.append((publisher, msg))
        else:
            publisher.publish(msg)

    def handled(self, stamp_ns: int) -> None:
        """The input stamped ``stamp_ns`` [ns] is handled (acked after its outputs are out)."""
        if not self.batched:
            self._lockstep.handled(stamp_ns)
        elif self._handled_ns is None or stamp_ns > self._handled_ns:
            self._handled_ns = stamp_ns

    def flush(self) -> None:
        """The burst is over: its outputs go out, oldest first, then the ack."""
        pending, self._pending = self._pending, []
        for publisher, msg in pending:
            publisher.publish(msg)
        if self._handled_ns is not None:
            handled, self._handled_ns = self._handled_ns, None
            self._lockstep.handled(handled)
