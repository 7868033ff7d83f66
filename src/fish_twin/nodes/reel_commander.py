"""reel_commander: publishes ``reel/command`` (sensor_msgs/JointState) for a constant-speed motor.

Joints ``motor`` (φm in [0, 2π) [rad], ω [rad/s]) and ``reel`` (φD [rad], φ̇D [rad/s]) from M1.
``clock_mode: sim`` also publishes ``/clock`` at ``real_time_factor`` so that a graph running
with ``use_sim_time`` goes faster than real time. A frequency change keeps φm continuous.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

from rclpy.clock import Clock, ClockType
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState

from fish_twin.model.kinematics import reel_from_motor
from fish_twin.nodes.common import OK, ParamSpec, TwinNode, reliable_qos, run_node, s_to_stamp

SPECS = (
    ParamSpec("frequency_hz", 6.0, "tail-beat (motor) frequency f; 0 stops the motor", "Hz", 0.0, 20.0),
    ParamSpec("rate_hz", 1000.0, "command rate", "Hz", 1.0, 5000.0),
    ParamSpec("clock_mode", "wall", "time source: wall clock, or simulated time published on /clock",
              choices=("wall", "sim"), read_only=True),
    ParamSpec("real_time_factor", 1.0, "simulated seconds per wall second (clock_mode sim)", "-", 0.1, 100.0),
    ParamSpec("joints", "both", "joints sent: both, motor only, or reel only (like a reel encoder)",
              choices=("both", "motor", "reel")),
    ParamSpec("start_phase", 0.0, "motor angle at the first command", "rad", 0.0, 2.0 * math.pi,
              read_only=True),
)

# Wall-clock callbacks per second at most in sim mode; faster command rates batch several ticks.
_MAX_CALLBACK_HZ = 1000.0
# Wall mode: ticks published late at most (a longer stall restarts the tick grid).
_MAX_CATCH_UP = 200


class ReelCommander(TwinNode):
    def __init__(self, **kwargs: Any) -> None:
        super().__init__("reel_commander", SPECS, **kwargs)
        self._pub = self.create_publisher(JointState, "reel/command", reliable_qos())
        self._sim = self.p("clock_mode") == "sim"
        self._clock_pub = (self.create_publisher(ClockMsg, "/clock",
                                                 QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT))
                           if self._sim else None)
        self._wall = Clock(clock_type=ClockType.SYSTEM_TIME)
        self._omega = 2.0 * math.pi * self.p("frequency_hz")
        self._phase0 = self.p("start_phase")
        self._t_ref: float | None = None          # time at which φm = _phase0
        self._sim_t = 0.0
        self._next_tick: float | None = None
        self.sent = 0
        self._timer = None
        self._make_timer()
        self.add_post_set_parameters_callback(self._on_parameters_set)

    def _make_timer(self) -> None:
        if self._timer is not None:
            self.destroy_timer(self._timer)
        rate = self.p("rate_hz") * (self.p("real_time_factor") if self._sim else 1.0)
        self._ticks_per_callback = max(1, math.ceil(rate / _MAX_CALLBACK_HZ)) if self._sim else 1
        self._timer = self.create_timer(self._ticks_per_callback / rate, self._on_timer, clock=self._wall)

    def _now(self) -> float:
        return self._sim_t if self._sim else self._wall.now().nanoseconds * 1e-9

    def motor_angle(self, t: float) -> float:
        """φm(t) [rad], continuous across frequency changes."""
        if self._t_ref is None:
            self._t_ref = t
        return self._phase0 + self._omega * (t - self._t_ref)

    def _on_parameters_set(self, params: list[Parameter]) -> None:
        names = {p.name for p in params}
        if "frequency_hz" in names:
            t = self._now()
            self._phase0 = self.motor_angle(t) % (2.0 * math.pi)
            self._t_ref = t
            self._omega = 2.0 * math.pi * self.p("frequency_hz")
        if names & {"rate_hz", "real_time_factor"}:
            self._next_tick = None
            self._make_timer()

    def _on_timer(self) -> None:
        if not self._sim:
            self._catch_up()
            return
        for _ in range(self._ticks_per_callback):
            self._sim_t += 1.0 / self.p("rate_hz")
            self._publish(self._sim_t)
        if self._clock_pub is not None:
            clock = ClockMsg()
            s_to_stamp(self._sim_t, clock.clock)
            self._clock_pub.publish(clock)

    def _catch_up(self) -> None:
        """Wall mode: publish every tick of the nominal grid t_k = t_0 + k/rate that is due.

        Stamps stay on a uniform grid even when the timer fires late (a busy machine), so the
        stream has no gaps; after a stall longer than _MAX_CATCH_UP ticks the grid restarts.
        """
        now = self._now()
        period = 1.0 / self.p("rate_hz")
        if self._next_tick is None or now - self._next_tick > _MAX_CATCH_UP * period:
            self._next_tick = now
        while self._next_tick <= now:
            self._publish(self._next_tick)
            self._next_tick += period

    def _publish(self, t: float) -> None:
        phi = self.motor_angle(t) % (2.0 * math.pi)
        reel = reel_from_motor(phi, self._omega, self.fish.transmission.eccentric_ratio)
        msg = JointState()
        s_to_stamp(t, msg.header.stamp)
        joints = self.p("joints")
        if joints in ("both", "motor"):
            msg.name.append("motor")
            msg.position.append(phi)
            msg.velocity.append(self._omega)
        if joints in ("both", "reel"):
            msg.name.append("reel")
            msg.position.append(float(reel.angle))
            msg.velocity.append(float(reel.rate))
        self._pub.publish(msg)
        self.sent += 1

    def diagnostic_report(self) -> tuple[int, str, dict[str, Any]]:
        return OK, f"commanding {self.p('frequency_hz'):g} Hz", {
            "frequency_hz": self.p("frequency_hz"), "rate_hz": self.p("rate_hz"),
            "clock_mode": self.p("clock_mode"), "commands_sent": self.sent}


def main(args: Sequence[str] | None = None) -> int:
    return run_node(ReelCommander, args)


if __name__ == "__main__":
    raise SystemExit(main())
