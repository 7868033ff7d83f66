"""stiffness_scheduler: κ1 setpoints for a variable-stiffness AES as the frequency changes.

From each ``reel/command`` (stamp, ω or the reel's φD, φ̇D; the same best-effort subscription as
tail_dynamics, beside the tail rather than after it) it takes the schedule's κ1*(f = ω/2π), chases it with an
actuator of time constant ``time_constant_s`` (the setpoint crosses the actuator's range in
that time) behind a ``hysteresis`` band, and publishes the setpoint on
``tuner/aes_stiffness_command`` (std_msgs/Float64 [N m], transient-local), and stamped with the
command's stamp on ``tuner/aes_stiffness_setpoint`` (sensor_msgs/JointState, joint ``aes``), at
most every ``publish_period_s`` of stamp time (:class:`fish_twin.live.stiffness_schedule.StiffnessScheduler`,
the same one ``fish-twin profile`` runs offline). motor_power installs each setpoint when its
``follow_aes_stiffness_command`` is true (``run_twin.py --schedule`` sets both up).

The schedule is the model's κ1*(f) at ``pes_stiffness`` within the bounds (M14, M17–M18) on a
grid from ``frequency_min_hz`` to ``frequency_max_hz``; with ``source: live`` each
``motor/power_stats`` window's own κ1* (M14 on live statistics) replaces the table in its
frequency bin. A parameter change rebuilds the schedule; a failing one is refused and the old
schedule stays.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray

from fish_twin.interfaces import MOTOR_POWER_STATS, REEL_COMMAND_INPUT, TUNER_AES_COMMAND, TUNER_AES_SETPOINT, set_stamp
from fish_twin.live.command import CommandRejected
from fish_twin.live.power_window import PowerStats
from fish_twin.live.stiffness_schedule import ScheduleSettings, StiffnessScheduler, model_table
from fish_twin.model.params import FishParams, ModelConvention
from fish_twin.nodes.command_input import CommandInput, command_input_specs
from fish_twin.nodes.diagnostics import OK, WARN
from fish_twin.nodes.parameters import ParamSpec
from fish_twin.nodes.run import run_node
from fish_twin.nodes.twin_node import TwinNode

_SCHEDULE_PARAMS = {"source", "pes_stiffness", "frequency_min_hz", "frequency_max_hz", "frequency_step_hz",
                    "time_constant_s", "hysteresis", "publish_period_s", "aes_stiffness_min",
                    "aes_stiffness_max", "model_convention"}


def specs(fish: FishParams) -> tuple[ParamSpec, ...]:
    """The node's parameters; defaults come from the fish parameter file."""
    return (
        ParamSpec("source", "model", "κ1*(f) from the model, or learnt from motor/power_stats windows (live)",
                  choices=("model", "live")),
        ParamSpec("pes_stiffness", fish.pes_stiffness, "PES stiffness κ2 of the schedule", "N m", 1e-3, 100.0),
        ParamSpec("frequency_min_hz", 1.0, "lowest frequency of the schedule (held below)", "Hz", 0.05, 30.0),
        ParamSpec("frequency_max_hz", 10.0, "highest frequency of the schedule (held above)", "Hz", 0.05, 30.0),
        ParamSpec("frequency_step_hz", 0.25, "schedule grid step", "Hz", 0.01, 10.0),
        ParamSpec("time_constant_s", 0.26, "actuator time constant: the setpoint crosses the actuator's range "
                  "in this time", "s", 1e-3, 100.0),
        ParamSpec("hysteresis", 0.02, "relative band about the target inside which a new κ1* is ignored",
                  "-", 0.0, 0.5),
        ParamSpec("publish_period_s", 0.01, "least stamp time between published setpoints", "s", 1e-4, 10.0),
        ParamSpec("aes_stiffness_min", 0.0, "actuator's lowest κ1 (0 = the schedule's lowest bound)", "N m",
                  0.0, 100.0),
        ParamSpec("aes_stiffness_max", 0.0, "actuator's highest κ1 (0 = the schedule's highest κ1*)", "N m",
                  0.0, 100.0),
        ParamSpec("model_convention", fish.model.model_convention.value, "transmission convention (M10-M11)",
                  choices=tuple(c.value for c in ModelConvention)),
        *command_input_specs(),
    )


class StiffnessSchedulerNode(TwinNode):
    """The ``stiffness_scheduler`` node (see the module docstring)."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("stiffness_scheduler", specs, **kwargs)
        self._input = CommandInput(self, allow_receive=not self.get_parameter("use_sim_time").value)
        self.scheduler = self._build()
        self._pub = self.publisher(Float64, TUNER_AES_COMMAND)
        self._stamped_pub = self.publisher(JointState, TUNER_AES_SETPOINT)
        self.subscribe(JointState, REEL_COMMAND_INPUT, self.on_command)
        self.subscribe(Float64MultiArray, MOTOR_POWER_STATS, self.on_stats)
        self.add_post_set_parameters_callback(self._on_parameters_set)
        self.last_setpoint: float | None = None
        self.learnt_windows = 0

    def _build(self) -> StiffnessScheduler:
        f_lo, f_hi, step = (float(self.param(n)) for n in ("frequency_min_hz", "frequency_max_hz",
                                                             "frequency_step_hz"))
        if f_hi <= f_lo:
            raise ValueError(f"frequency_max_hz {f_hi:g} must exceed frequency_min_hz {f_lo:g}")
        grid = np.arange(f_lo, f_hi + 0.5 * step, step)
        table, minimum = model_table(self.fish, float(self.param("pes_stiffness")), [float(x) for x in grid],
                                     ModelConvention(self.param("model_convention")))
        settings = ScheduleSettings(time_constant_s=float(self.param("time_constant_s")),
                                    hysteresis=float(self.param("hysteresis")),
                                    publish_period_s=float(self.param("publish_period_s")),
                                    lower=float(self.param("aes_stiffness_min")),
                                    upper=float(self.param("aes_stiffness_max")))
        scheduler = StiffnessScheduler(table, settings, minimum=minimum,
                                       eccentric_ratio=self.fish.transmission.eccentric_ratio)
        old = getattr(self, "scheduler", None)
        if old is not None:       # continue from the actuator's present setpoint
            scheduler.follower.value = scheduler.follower.clamp(old.follower.value)
            scheduler.follower.target, scheduler.follower.t = scheduler.follower.value, old.follower.t
        self.get_logger().info(
            f"schedule κ1*(f) over {grid[0]:g}-{grid[-1]:g} Hz: {min(table.aes_stiffness):.4g}-"
            f"{max(table.aes_stiffness):.4g} N m; actuator {scheduler.follower.lower:.4g}-"
            f"{scheduler.follower.upper:.4g} N m at up to {scheduler.follower.max_rate:.4g} N m/s")
        return scheduler

    def _on_parameters_set(self, params: list[Any]) -> None:
        if any(p.name == "command_stamps" for p in params):
            self._input.configure()
        if {p.name for p in params} & _SCHEDULE_PARAMS:
            try:
                self.scheduler = self._build()
            except Exception as exc:          # the old schedule stays
                self.diagnostics.refuse("bad_schedule", f"schedule not rebuilt: {exc}")

    def on_command(self, msg: JointState) -> None:
        """A command (stamp, ω or φD, φ̇D) → maybe a new setpoint on ``tuner/aes_stiffness_command``."""
        try:
            cmd, stamp = self._input.read(msg)
        except CommandRejected as exc:
            self.diagnostics.refuse(exc.reason, f"reel/command refused: {exc}")
            return
        setpoint = self.scheduler.on_command(cmd.stamp_s, motor_speed=cmd.motor_speed, reel_angle=cmd.reel_angle,
                                             reel_rate=cmd.reel_rate)
        if setpoint is not None:
            self.last_setpoint = setpoint
            self._pub.publish(Float64(data=setpoint))
            stamped = JointState(name=["aes"], position=[setpoint])
            set_stamp(stamped.header.stamp, stamp)        # the command's time, as tail_dynamics stamps its state
            self._stamped_pub.publish(stamped)

    def on_stats(self, msg: Float64MultiArray) -> None:
        """``source: live``: a window's κ1* = −cov(A, B)/var(B) (M14) replaces its frequency bin."""
        if self.param("source") != "live":
            return
        try:
            stats = PowerStats.from_list(list(msg.data))
        except ValueError as exc:
            self.diagnostics.refuse("bad_stats", str(exc))
            return
        if stats.b_var > 0.0 and math.isfinite(stats.ab_cov):
            self.scheduler.table.learn(stats.frequency_hz, -stats.ab_cov / stats.b_var)
            self.learnt_windows += 1

    def diagnostic_report(self) -> tuple[int, str, dict[str, Any]]:
        """The node's status for ``/diagnostics``: (level, message, values)."""
        f = self.scheduler.follower
        values: dict[str, Any] = {
            "source": self.param("source"), "setpoint": f.value, "target": f.target,
            "aes_stiffness_min": f.lower, "aes_stiffness_max": f.upper, "max_rate": f.max_rate,
            "setpoints_published": self.scheduler.published, "retargets": f.retargets,
            "learnt_windows": self.learnt_windows}
        if self.last_setpoint is None:
            return WARN, "waiting for reel/command", values
        return OK, f"κ1 setpoint {f.value:.4g} N m (target {f.target:.4g})", values


def main(args: Sequence[str] | None = None) -> int:
    """Run the node until a stop signal; the exit code (see :func:`~fish_twin.nodes.run.run_node`)."""
    return run_node(StiffnessSchedulerNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
