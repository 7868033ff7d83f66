"""motor_power: motor torque, power and AES energy for the installed κ1 (M9–M12, MODEL.md §5).

Pairs each ``tail/joint_states`` message (τJ1) with the ``reel/command`` of the same stamp
(the drive), and publishes ``motor/state`` (JointState ``motor``: φm, ω, T_m), ``motor/power``
(Float64, P_m [W]), ``aes/energy`` (Float64, E_aes [J]) and, per window of ``window_cycles``
whole motor cycles, ``motor/power_stats`` (Float64MultiArray, transient-local) laid out as
:data:`fish_twin.model.power_window.POWER_STATS_FIELDS`.

The installed AES is set by ``aes_stiffness`` [N m] or ``aes_thickness_mm``; the last one set
wins. A change drops the open statistics window (its P_m would mix two stiffnesses).
"""

from __future__ import annotations

import dataclasses
import math
from collections import OrderedDict
from collections.abc import Sequence
from typing import Any

from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray, MultiArrayDimension

from fish_twin.model.command import CommandRejected, DriveTrack
from fish_twin.model.kinematics import Drive
from fish_twin.model.params import FishParams, ModelConvention
from fish_twin.model.power_window import POWER_STATS_FIELDS, PowerStats, PowerWindow
from fish_twin.model.stiffness import aes_stiffness, aes_thickness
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
from fish_twin.nodes.messages import command_from_joint_state, joint_map

_PENDING = 2000          # commands kept while their joint state is on its way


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
        self._track = DriveTrack(self.fish)
        self._origin = StampOrigin()
        self._pending: OrderedDict[int, tuple[Drive, float, float]] = OrderedDict()
        self._early: OrderedDict[int, JointState] = OrderedDict()
        self._last_phase: tuple[float, float] | None = None
        self._window = PowerWindow(self.p("window_cycles"), aes_stiffness=self.installed,
                                   pes_stiffness=self.p("pes_stiffness"))
        self._state_pub = self.create_publisher(JointState, "motor/state", reliable_qos())
        self._power_pub = self.create_publisher(Float64, "motor/power", reliable_qos())
        self._energy_pub = self.create_publisher(Float64, "aes/energy", reliable_qos())
        self._stats_pub = self.create_publisher(Float64MultiArray, "motor/power_stats", latched_qos())
        create_draining_subscription(self, JointState, "reel/command", self.on_command, reliable_qos())
        create_draining_subscription(self, JointState, "tail/joint_states", self.on_tail_state, reliable_qos())
        self.add_post_set_parameters_callback(self._on_parameters_set)
        self.samples = 0
        self.windows = 0
        self.last_stats: PowerStats | None = None
        self.peak_torque = 0.0
        self.peak_power = -math.inf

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

    def on_command(self, msg: JointState) -> None:
        try:
            cmd = command_from_joint_state(msg, self._origin)
            self._track.push(cmd)
        except CommandRejected as exc:
            self.diagnostics.refuse(exc.reason, str(exc))
            return
        drive = self._track.drive_at(cmd.stamp_s)
        phase = self._track.motor_angle()
        omega = cmd.motor_speed if cmd.motor_speed is not None else self._phase_rate(cmd.stamp_s, phase)
        self._last_phase = (cmd.stamp_s, phase)
        key = _key(msg)
        early = self._early.pop(key, None)
        if early is not None:                      # its tail state overtook it
            self._pair(early, (drive, phase, omega))
            return
        self._pending[key] = (drive, phase, omega)
        while len(self._pending) > _PENDING:
            self._pending.popitem(last=False)

    def _phase_rate(self, t: float, phase: float) -> float:
        if self._last_phase is None:
            return 0.0
        t0, p0 = self._last_phase
        return ((phase - p0) % (2.0 * math.pi)) / (t - t0)

    def on_tail_state(self, msg: JointState) -> None:
        key = _key(msg)
        entry = self._pending.pop(key, None)
        if entry is None:
            # The two topics are delivered independently: keep the state until its command comes.
            self._early[key] = msg
            while len(self._early) > _PENDING:
                self._early.popitem(last=False)
                self.diagnostics.refuse("unpaired_state", "tail/joint_states with no reel/command of that stamp")
            return
        while self._pending and next(iter(self._pending)) < key:   # older commands will never pair
            self._pending.popitem(last=False)
        self._pair(msg, entry)

    def _pair(self, msg: JointState, entry: tuple[Drive, float, float]) -> None:
        try:
            effort = joint_map(msg, ("aes", "pes"))["aes"][2]
        except (CommandRejected, KeyError):
            self.diagnostics.refuse("bad_tail_state", "tail/joint_states without a valid aes joint")
            return
        if effort is None:
            self.diagnostics.refuse("bad_tail_state", "tail/joint_states without efforts")
            return
        drive, phase, omega = entry
        self._publish(msg, drive, phase, omega, effort)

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
            "peak_torque": self.peak_torque, "torque_max": limits.torque_max,
            "peak_power": self.peak_power if self.samples else 0.0, "power_allowable": limits.power_allowable,
            "convention": self._convention.value}
        if self.last_stats is not None:
            values.update(power_mean=self.last_stats.power_mean, power_var=self.last_stats.power_var)
        level, message = OK, "ok"
        if self.samples and self.peak_power > limits.power_allowable:
            level, message = ERROR, f"peak power {self.peak_power:.1f} W above P_allow {limits.power_allowable:g} W"
        elif self.peak_torque > limits.torque_max:
            level, message = WARN, f"peak torque {self.peak_torque:.2f} N m above T_m,max {limits.torque_max:g}"
        self.peak_torque, self.peak_power = 0.0, -math.inf      # peaks per report period
        return level, message, values


def main(args: Sequence[str] | None = None) -> int:
    return run_node(MotorPower, args)


if __name__ == "__main__":
    raise SystemExit(main())
