"""motor_power: motor torque, power and AES energy for the installed κ1 (M9–M12, MODEL.md §5).

From each ``tail/joint_states`` message (θ1, θ̇1, τJ1; the drive follows from θ1 by M1–M2)
it publishes ``motor/state`` (JointState ``motor``: φm, ω, T_m), ``motor/power``
(Float64, P_m [W]), ``aes/energy`` (Float64, E_aes [J]) and, per window of ``window_cycles``
whole motor cycles, ``motor/power_stats`` (Float64MultiArray, transient-local) laid out as
:data:`fish_twin.model.power_window.POWER_STATS_FIELDS`.

The installed AES is set by ``aes_stiffness`` [N m] or ``aes_thickness_mm``; the last one set
wins. A change drops the open statistics window (its P_m would mix two stiffnesses).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import Any

from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray, MultiArrayDimension

from fish_twin.model.command import CommandRejected
from fish_twin.model.kinematics import Drive, drive_from_motor, motor_angle_from_reel, reel_from_motor_angle
from fish_twin.model.latency import LatencyHistogram
from fish_twin.model.params import FishParams, ModelConvention
from fish_twin.model.power_window import POWER_STATS_FIELDS, PowerStats, PowerWindow
from fish_twin.model.stiffness import aes_stiffness, aes_thickness
from fish_twin.model.stream import StreamMonitor
from fish_twin.model.transmission import aes_energy, motor_torque, power_split
from fish_twin.nodes.common import (
    ERROR,
    OK,
    WARN,
    ParamSpec,
    StampOrigin,
    TwinNode,
    create_draining_subscription,
    latched_qos,
    reliable_qos,
    run_node,
)
from fish_twin.nodes.messages import joint_map


def specs(fish: FishParams) -> tuple[ParamSpec, ...]:
    return (
        ParamSpec("aes_stiffness", fish.aes_stiffness, "installed AES stiffness κ1 (0 = rigid spine)", "N m",
                  0.0, 100.0),
        ParamSpec("aes_thickness_mm", fish.spine.aes_thickness * 1e3, "installed AES thickness d_T1", "mm",
                  0.01, 5.0),
        ParamSpec("window_cycles", 6, "whole motor cycles per motor/power_stats window", "cycles", 1, 10000),
        ParamSpec("model_convention", fish.model.model_convention.value, "transmission convention (M10-M11)",
                  choices=tuple(c.value for c in ModelConvention)),
        ParamSpec("pes_stiffness", fish.pes_stiffness, "PES stiffness κ2 reported with the statistics",
                  "N m", 1e-3, 100.0),
    )


_MAX_GAP_S = 0.5        # a longer gap between tail states: the speed is not re-estimated across it


def _key(msg: JointState) -> int:
    return int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)


def stats_message(stats: PowerStats) -> Float64MultiArray:
    """A Float64MultiArray whose single dim's label lists the fields (self-describing)."""
    msg = Float64MultiArray()
    msg.layout.dim = [MultiArrayDimension(label=",".join(POWER_STATS_FIELDS), size=len(POWER_STATS_FIELDS),
                                          stride=len(POWER_STATS_FIELDS))]
    msg.data = stats.to_list()
    return msg


class MotorPower(TwinNode):
    def __init__(self, **kwargs: Any) -> None:
        super().__init__("motor_power", specs, **kwargs)
        self.installed = float(self.p("aes_stiffness"))
        self._convention = ModelConvention(self.p("model_convention"))
        self._omega = 0.0
        self.stream = StreamMonitor()
        self._origin = StampOrigin()
        self._last_phase: tuple[float, float] | None = None
        self._window = PowerWindow(self.p("window_cycles"), aes_stiffness=self.installed,
                                   pes_stiffness=self.p("pes_stiffness"))
        self._state_pub = self.create_publisher(JointState, "motor/state", reliable_qos())
        self._power_pub = self.create_publisher(Float64, "motor/power", reliable_qos())
        self._energy_pub = self.create_publisher(Float64, "aes/energy", reliable_qos())
        self._stats_pub = self.create_publisher(Float64MultiArray, "motor/power_stats", latched_qos())
        create_draining_subscription(self, JointState, "tail/joint_states", self.on_tail_state, reliable_qos())
        self.add_post_set_parameters_callback(self._on_parameters_set)
        self.samples = 0
        self.windows = 0
        self.last_stats: PowerStats | None = None
        self.peak_torque = 0.0
        self.peak_power = -math.inf
        self.latency = LatencyHistogram()          # command stamp → motor/power, whole run
        self.latency_recent = LatencyHistogram()   # the same, since the last diagnostics report

    def _on_parameters_set(self, params: list[Parameter]) -> None:
        names = [p.name for p in params]
        if "aes_thickness_mm" in names:
            self.installed = float(aes_stiffness(self.fish, self.p("aes_thickness_mm") * 1e-3))
        if "aes_stiffness" in names:
            self.installed = float(self.p("aes_stiffness"))
        if "model_convention" in names:
            self._convention = ModelConvention(self.p("model_convention"))
        if set(names) & {"aes_thickness_mm", "aes_stiffness", "model_convention", "pes_stiffness",
                         "window_cycles"}:
            self._window = PowerWindow(self.p("window_cycles"), aes_stiffness=self.installed,
                                       pes_stiffness=self.p("pes_stiffness"))
            self.get_logger().info(f"installed AES κ1 = {self.installed:.6g} N m "
                                   f"(d_T1 = {aes_thickness(self.fish, self.installed) * 1e3:.4g} mm); "
                                   "statistics restart at the next cycle")

    def on_tail_state(self, msg: JointState) -> None:
        """One tail state → the drive it implies → T_m, P_m, E_aes, statistics.

        The reel follows from the AES joint: φD = β/g = 2θ1/g, φ̇D = 2θ̇1/g (M2); the motor angle
        from inverting M1 (branch by the sign of φ̇D), ω from its advance since the last state,
        and the drive (φ̈D, dφD/dφm) from M1 at that motor angle and speed. One subscription
        instead of two keeps this node within its CPU budget at 1 kHz.
        """
        try:
            theta1, rate1, tau = joint_map(msg, ("aes", "pes"))["aes"]
        except KeyError:
            self.diagnostics.refuse("bad_tail_state", "tail/joint_states without the aes joint")
            return
        except CommandRejected as exc:
            self.diagnostics.refuse(exc.reason, str(exc))
            return
        if rate1 is None or tau is None:
            self.diagnostics.refuse("bad_tail_state", "tail/joint_states without aes velocity and effort")
            return
        t = self._origin.seconds(msg.header.stamp)
        if self._last_phase is not None and t <= self._last_phase[0]:
            self.diagnostics.refuse("stamp_not_increasing", f"tail state at {t:.9f} s is not after the last")
            return
        g, a = self.fish.transmission.reel_ratio, self.fish.transmission.eccentric_ratio
        phase = float(motor_angle_from_reel(2.0 * theta1 / g, 2.0 * rate1 / g, a)) % (2.0 * math.pi)
        if self._last_phase is None or t - self._last_phase[0] > _MAX_GAP_S:
            self.stream.reset()
        self.stream.add(t)
        omega = self._phase_rate(t, phase, 2.0 * rate1 / g)
        self._last_phase = (t, phase)
        self._publish(msg, drive_from_motor(phase, omega, self.fish), phase, omega, tau)

    def _phase_rate(self, t: float, phase: float, reel_rate: float) -> float:
        """ω [rad/s]: the motor angle's advance since the last state, or, for the first state
        (or after a gap), φ̇D / (dφD/dφm) from M1."""
        if self._last_phase is None or t - self._last_phase[0] > _MAX_GAP_S:
            ratio = float(reel_from_motor_angle(phase, self.fish.transmission.eccentric_ratio)[1])
            self._omega = reel_rate / ratio if abs(ratio) > 1e-3 else self._omega
            return self._omega
        t0, p0 = self._last_phase
        self._omega = ((phase - p0) % (2.0 * math.pi)) / (t - t0)
        return self._omega

    def _publish(self, msg: JointState, drive: Drive, phase: float, omega: float, tau: float) -> None:
        a, b = power_split(tau, drive, self.fish, self._convention)
        power = float(a) + self.installed * float(b)
        torque = float(motor_torque(tau, drive, self.installed, self.fish, self._convention))
        self.peak_torque = max(self.peak_torque, abs(torque))
        self.peak_power = max(self.peak_power, power)
        state = JointState()
        state.header.stamp = msg.header.stamp
        state.name = ["motor"]
        state.position = [phase]
        state.velocity = [omega]
        state.effort = [torque]
        self._state_pub.publish(state)
        self._power_pub.publish(Float64(data=power))
        latency = (self.get_clock().now().nanoseconds - _key(msg)) * 1e-9
        self.latency.add(latency)
        self.latency_recent.add(latency)
        self._energy_pub.publish(Float64(data=float(aes_energy(self.installed, drive.beta))))
        self.samples += 1
        stats = self._window.add(self._origin.seconds(msg.header.stamp), phase, float(a), float(b), power, omega)
        if stats is not None:
            stats = dataclasses.replace(stats, window_start_s=self._origin.absolute(stats.window_start_s))
            self.windows += 1
            self.last_stats = stats
            self._stats_pub.publish(stats_message(stats))

    def diagnostic_report(self) -> tuple[int, str, dict[str, Any]]:
        limits = self.fish.motor
        values: dict[str, Any] = {
            "aes_stiffness": self.installed, "samples": self.samples, "windows": self.windows,
            "tail_states_missing": self.stream.missing, "tail_state_rate_hz": self.stream.rate_hz,
            "peak_torque": self.peak_torque, "torque_max": limits.torque_max,
            "peak_power": self.peak_power if self.samples else 0.0, "power_allowable": limits.power_allowable,
            "convention": self._convention.value}
        if self.last_stats is not None:
            values.update(power_mean=self.last_stats.power_mean, power_var=self.last_stats.power_var)
        recent = self.latency_recent
        if recent.count:
            values.update(latency_p50_ms=1e3 * recent.quantile(0.5), latency_p99_ms=1e3 * recent.quantile(0.99),
                          latency_max_ms=1e3 * recent.max_s)
            recent.reset()
        level, message = OK, "ok"
        if self.samples and self.peak_power > limits.power_allowable:
            level, message = ERROR, f"peak power {self.peak_power:.1f} W above P_allow {limits.power_allowable:g} W"
        elif self.peak_torque > limits.torque_max:
            level, message = WARN, f"peak torque {self.peak_torque:.2f} N m above T_m,max {limits.torque_max:g}"
        self.peak_torque, self.peak_power = 0.0, -math.inf      # peaks per report period
        return level, message, values


    def on_shutdown(self) -> None:
        print(f"[fish_twin] motor_power published {self.samples} samples, {self.stream.missing} tail states "
              f"missing in the stream; latency from command stamp "
              f"p50 {1e3 * self.latency.quantile(0.5):.3f} ms p99 {1e3 * self.latency.quantile(0.99):.3f} ms "
              f"max {1e3 * self.latency.max_s:.3f} ms", flush=True)


def main(args: Sequence[str] | None = None) -> int:
    return run_node(MotorPower, args)


if __name__ == "__main__":
    raise SystemExit(main())
