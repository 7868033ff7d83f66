"""The commander's simulated time: lockstep with the graph's consumers, ``/clock``, the achieved factor.

Commands are stamped on the ``rate_hz`` grid of simulated time from its first step; each goes out only
when :class:`fish_twin.live.lockstep.LockstepGate` allows it (within ``lockstep_window_s`` of
the slowest consumer's ack on ``sim/ack``, and no faster than ``real_time_factor``; 0 = as fast
as they allow). ``/clock`` follows at fixed steps of simulated time (1/``clock_rate_hz``), so
every run with the same parameters publishes the same messages. A wall timer (every
``TICK_S``) takes the acks that have arrived and publishes every command they allow, in one
burst: acks never wake the executor, and consumers get the commands in bursts they drain in one
wake-up each. After ``sim_duration_s`` the commander stops, and once every consumer has acked
the last command it prints ``SIM_DONE`` (the launcher then stops the graph).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

from rclpy.callback_groups import CallbackGroup
from rclpy.clock import Clock
from rclpy.clock_type import ClockType
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock as ClockMsg
from std_msgs.msg import Header

from fish_twin.interfaces import SIM_ACK, SIM_DONE, SIM_RESUME, set_stamp, stamp_ns
from fish_twin.live.lockstep import LockstepGate
from fish_twin.nodes.qos import qos_profile
from fish_twin.nodes.twin_node import take_queued

__all__ = ["SIM_DONE", "TICK_S", "SimDriver"]

TICK_S = 0.005
"""Wall seconds between the driver's wake-ups (acks taken, commands published)."""
_MAX_PER_WAKE = 2000          # commands per wake-up at most (the executor stays responsive)
_MAX_ACKS_PER_WAKE = 5000     # acks taken per wake-up at most


class _Polled(CallbackGroup):
    """A callback group the executor never waits on or runs: its subscription is taken by hand."""

    def can_execute(self, entity: Any) -> bool:
        """Never: the entity stays out of the executor's wait set (no wake-up per message)."""
        return False

    def beginning_execution(self, entity: Any) -> bool:
        """Never."""
        return False

    def ending_execution(self, entity: Any) -> None:
        """Nothing to release."""


class SimDriver:
    """Drives ``publish(t_ns)`` in simulated time for the commander node (see the module docstring)."""

    def __init__(self, node: Node, publish: Callable[[int], None], *, rate_hz: float, real_time_factor: float,
                 consumers: list[str], window_s: float, pause_on_loss: bool, clock_rate_hz: float,
                 duration_s: float) -> None:
        self._node = node
        self._publish = publish
        self.period_ns = 1e9 / rate_hz
        self.gate = LockstepGate(frozenset(consumers), round(window_s * 1e9), real_time_factor,
                                 pause_on_loss=pause_on_loss)
        self.end_ns = round(duration_s * 1e9) if duration_s > 0 else None
        self._clock_step_ns = round(1e9 / clock_rate_hz)
        self._next_clock_ns = 0
        self.tick = 1                      # index of the next command (stamp 0 means "unset")
        self.sent = 0
        self.done = False
        self.wall_start: float | None = None
        self.lost_events = 0
        self._clock_pub = node.create_publisher(ClockMsg, "/clock",
                                                QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
        self._ack_sub = node.create_subscription(Header, SIM_ACK.name, self._on_ack, qos_profile(SIM_ACK),
                                                 callback_group=_Polled())
        self._resume_pub = node.create_publisher(Header, SIM_RESUME.name, qos_profile(SIM_RESUME))
        node.create_timer(TICK_S, self._advance, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self._was_behind = False
        node.create_timer(1.0, self._check_pace, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self._clock(0)

    def _on_ack(self, msg: Header) -> None:
        self.gate.ack(msg.frame_id, stamp_ns(msg.stamp), time.monotonic())

    def _take_acks(self) -> None:
        """Every ack that has arrived since the last wake-up, oldest first."""
        take_queued(self._ack_sub, self._on_ack, _MAX_ACKS_PER_WAKE)

    def _clock(self, t_ns: int) -> None:
        msg = ClockMsg()
        set_stamp(msg.clock, t_ns)
        self._clock_pub.publish(msg)

    def _stamp(self, k: int) -> int:
        return round(k * self.period_ns)

    def _advance(self) -> None:
        self._take_acks()
        now = time.monotonic()
        for name in self.gate.check(now):
            self.lost_events += 1
            resume = Header(frame_id=name)
            set_stamp(resume.stamp, self.gate.resume_ns(name))
            self._resume_pub.publish(resume)
            self._node.get_logger().warning(
                f"lockstep consumer {name} silent for {self.gate.silence_s:g} s: "
                + ("paused until it is back" if self.gate.pause_on_loss else "going on without it"))
        limit = self.gate.limit_ns(now)
        if self.wall_start is None and limit > -1:
            self.wall_start = now
        n = 0
        while n < _MAX_PER_WAKE:
            t_ns = self._stamp(self.tick)
            if t_ns > limit or (self.end_ns is not None and t_ns > self.end_ns):
                break
            while t_ns >= self._next_clock_ns:        # /clock at fixed simulated steps
                self._clock(self._next_clock_ns)
                self._next_clock_ns += self._clock_step_ns
            self._publish(t_ns)
            self.gate.newest_ns = t_ns
            self.tick += 1
            self.sent += 1
            n += 1
        if (not self.done and self.end_ns is not None and self.sent
                and self._stamp(self.tick) > self.end_ns and self.gate.slowest_ns() >= self.gate.newest_ns):
            self.done = True
            print(f"{SIM_DONE} {self.sent} commands, every consumer acked the last "
                  f"({self.gate.newest_ns * 1e-9:.6f} s); {self.summary()}", flush=True)

    @property
    def achieved_factor(self) -> float:
        """Simulated seconds published per wall second since the first command."""
        if self.wall_start is None or not self.sent:
            return 0.0
        return self.gate.newest_ns * 1e-9 / max(time.monotonic() - self.wall_start, 1e-9)

    @property
    def behind(self) -> bool:
        """Whether a requested factor is out of reach: after 1000 commands, under 90 % of it achieved."""
        factor = self.gate.real_time_factor
        return factor > 0 and self.sent > 1000 and self.achieved_factor < 0.9 * factor

    def _check_pace(self) -> None:
        # Once per change: the graph is slower than asked (a WARN, not a loss: lockstep holds it).
        behind = self.behind
        if behind and not self._was_behind:
            self._node.get_logger().warning(
                f"sim time runs at ×{self.achieved_factor:.2f}, below the requested "
                f"×{self.gate.real_time_factor:g}: the slowest consumer sets the pace, nothing is lost")
        elif self._was_behind and not behind:
            self._node.get_logger().info(f"sim time back at the requested ×{self.gate.real_time_factor:g}")
        self._was_behind = behind

    def summary(self) -> str:
        """``sim S s in W s wall: ×F (requested R)`` for logs, and the commands still in flight."""
        wall = time.monotonic() - self.wall_start if self.wall_start is not None else 0.0
        requested = self.gate.real_time_factor
        in_flight = round((self.gate.newest_ns - self.gate.slowest_ns()) / self.period_ns)
        return (f"sim {self.gate.newest_ns * 1e-9:.3f} s in {wall:.3f} s wall: ×{self.achieved_factor:.2f} "
                f"(requested {'max' if requested == 0 else f'{requested:g}'})"
                + (f"; {in_flight} commands in flight at stop (published, not yet acked by every consumer)"
                   if in_flight > 0 else ""))

    def diagnostic_values(self) -> dict[str, Any]:
        """Values for the commander's ``/diagnostics``."""
        values: dict[str, Any] = {
            "achieved_factor": self.achieved_factor, "requested_factor": self.gate.real_time_factor,
            "waiting_for": ",".join(self.gate.waiting_for), "consumers": ",".join(sorted(self.gate.consumers)),
            "consumers_lost": self.lost_events,
            "lag_s": (self.gate.newest_ns - self.gate.slowest_ns()) * 1e-9}
        return values
