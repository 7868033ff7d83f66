"""motor_power: motor torque, power and AES energy for the installed κ1 (M9–M12, MODEL.md §5).

From each ``tail/joint_states`` message (θ1, θ̇1, τJ1; the drive follows from θ1 by M1–M2)
it publishes ``motor/state`` (JointState ``motor``: φm, ω, T_m), ``motor/power``
(Float64, P_m [W]), ``aes/energy`` (Float64, E_aes [J]), ``aes/stiffness`` (JointState ``aes``:
the κ1 [N m] in force from the state it is stamped with; at the first state and at each change)
and, per window of ``window_cycles``
whole motor cycles, ``motor/power_stats`` (Float64MultiArray, transient-local) laid out as
:data:`fish_twin.live.power_window.POWER_STATS_FIELDS`.

The installed AES is set by ``aes_stiffness`` [N m] or ``aes_thickness_mm``; the last one set
wins. A change drops the open statistics window (its P_m would mix two stiffnesses). With
``follow_aes_stiffness_command`` true the AES is a variable-stiffness one: each setpoint on
``tuner/aes_stiffness_setpoint`` (JointState ``aes``, stamped with the command it was decided at,
from stiffness_scheduler) is installed from the first tail state after its stamp; one on
``tuner/aes_stiffness_command`` (Float64 [N m], unstamped, from any source) from the tail state
that was current when it arrived, until a stamped one comes
(:class:`~fish_twin.live.setpoint_timing.SetpointTiming`: not on a backlog of older states). The
windows go on (their P_m is that of the varying AES).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import Any

from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray, MultiArrayDimension

from fish_twin.interfaces import (
    AES_ENERGY,
    AES_STIFFNESS,
    MOTOR_POWER,
    MOTOR_POWER_MEASURED,
    MOTOR_POWER_STATS,
    MOTOR_STATE,
    MOTOR_STATE_MEASURED,
    TAIL_JOINT_STATES,
    TUNER_AES_COMMAND,
    TUNER_AES_SETPOINT,
    stamp_ns,
)
from fish_twin.live.command import CommandRejected
from fish_twin.live.measured import MeasuredPower, checked_power, measured_power_of
from fish_twin.live.motor_from_tail import MAX_GAP_S, MotorFromTail
from fish_twin.live.power_window import POWER_STATS_FIELDS, PowerSource, PowerStats, PowerWindow
from fish_twin.live.setpoint_timing import SetpointTiming
from fish_twin.model.params import FishParams, ModelConvention
from fish_twin.model.spine import aes_stiffness, aes_thickness
from fish_twin.nodes.diagnostics import ERROR, OK, WARN
from fish_twin.nodes.lockstep import LockstepAck, Outbox
from fish_twin.nodes.messages import joint_map
from fish_twin.nodes.parameters import ParamSpec
from fish_twin.nodes.raw_layout import (
    JointStateDecoder,
    JointStateView,
    RawLayout,
    joint_state_layout,
    layout_or_none,
)
from fish_twin.nodes.run import run_node
from fish_twin.nodes.stamps import StampOrigin
from fish_twin.nodes.telemetry.latency import LatencyHistogram
from fish_twin.nodes.telemetry.stream import StreamMonitor
from fish_twin.nodes.twin_node import TwinNode, take_queued


def specs(fish: FishParams) -> tuple[ParamSpec, ...]:
    """The node's parameters; defaults come from the fish parameter file."""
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
        ParamSpec("power_source", PowerSource.MODEL.label, "motor/power_stats from the twin's P_m, or from the "
                  "measured motor power (motor/power_measured, or effort x velocity of motor/state_measured)",
                  choices=tuple(s.label for s in PowerSource)),
        ParamSpec("follow_aes_stiffness_command", False, "install every κ1 setpoint of "
                  "tuner/aes_stiffness_command (a variable-stiffness AES)", read_only=True),
        ParamSpec("measured_joint", "motor", "name of the motor's joint in motor/state_measured", read_only=True,
                  validate=lambda v: None if str(v).strip() else "measured_joint must be a joint name"),
        ParamSpec("measured_delay_s", 0.0, "how much later than the motor's instant a measured power is timed "
                  "(transport, a driver's filter): taken off its time (1 ms uncorrected moved κ1* by ~5 % at 6 Hz)",
                  "s", -1.0, 1.0),
    )


def stats_message(stats: PowerStats) -> Float64MultiArray:
    """A Float64MultiArray whose single dim's label lists the fields (self-describing)."""
    msg = Float64MultiArray()
    msg.layout.dim = [MultiArrayDimension(label=",".join(POWER_STATS_FIELDS), size=len(POWER_STATS_FIELDS),
                                          stride=len(POWER_STATS_FIELDS))]
    msg.data = stats.to_list()
    return msg


class MotorPower(TwinNode):
    """The ``motor_power`` node (see the module docstring)."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("motor_power", specs, **kwargs)
        self.installed = float(self.param("aes_stiffness"))
        self._convention = ModelConvention(self.param("model_convention"))
        self._power_source = PowerSource[self.param("power_source").upper()]
        self._motor = MotorFromTail(self.fish)
        self.stream = StreamMonitor()
        self._origin = StampOrigin()
        self._window = PowerWindow(self.param("window_cycles"), aes_stiffness=self.installed,
                                   pes_stiffness=self.param("pes_stiffness"))
        self._earlier_window_gaps = 0          # statistics restarts at holes, before the last rebuild
        self._state_pub = self.publisher(JointState, MOTOR_STATE)
        self._state_raw = layout_or_none(lambda: joint_state_layout(("motor",)), self.get_logger())
        self._float_raw = layout_or_none(lambda: RawLayout(Float64, Float64(), [("data", "d")]), self.get_logger())
        self._power_pub = self.publisher(Float64, MOTOR_POWER)
        self._energy_pub = self.publisher(Float64, AES_ENERGY)
        self._stiffness_pub = self.publisher(JointState, AES_STIFFNESS)
        self._announced: float | None = None       # the κ1 last published on aes/stiffness
        self._stats_pub = self.publisher(Float64MultiArray, MOTOR_POWER_STATS)
        self._tail_sub: Any = None
        # In sim mode the tail subscription opens once the resume point is known (lockstep.py);
        # motor_power acks every burst of samples there (after publishing them), so a replacement
        # resumes after the last burst it acked.
        self.lockstep = LockstepAck(
            self, ready=lambda: self._tail_sub is not None and self._tail_sub.get_publisher_count() > 0,
            ack_period_s=0.0, resume=self._open_tail)
        self._out = Outbox(self.lockstep)
        self._measured = self._make_measured()
        self._measured_joint = str(self.param("measured_joint")).strip()
        self._measured_delay_s = float(self.param("measured_delay_s"))
        self.subscribe(JointState, MOTOR_STATE_MEASURED, self.on_measured_state, on_drained=self._out.flush)
        self.subscribe(Float64, MOTOR_POWER_MEASURED, self.on_measured_power, on_drained=self._out.flush)
        self.setpoints = 0
        self._timing: SetpointTiming | None = None     # wall time: setpoints wait for their tail state
        if self.param("follow_aes_stiffness_command"):
            if not self.lockstep.enabled:
                self._timing = SetpointTiming()
            self.subscribe(Float64, TUNER_AES_COMMAND, self.on_aes_command)
            self.subscribe(JointState, TUNER_AES_SETPOINT, self.on_aes_setpoint)
        self.stamped_setpoints = 0                 # once one came, unstamped setpoints are not followed
        self.unstamped_ignored = 0
        self.add_post_set_parameters_callback(self._on_parameters_set)
        self.samples = 0
        self.windows = 0
        self.last_stats: PowerStats | None = None
        self.peak_torque = 0.0
        self.peak_power = -math.inf
        self.latency = LatencyHistogram()          # command stamp → motor/power, whole run
        self.latency_recent = LatencyHistogram()   # the same, since the last diagnostics report

    def _on_parameters_set(self, params: list[Any]) -> None:
        names = [p.name for p in params]
        if self._timing is not None and {"aes_thickness_mm", "aes_stiffness"} & set(names):
            self._timing.clear()                  # the last one set wins over setpoints held before
        if "aes_thickness_mm" in names:
            self.installed = float(aes_stiffness(self.fish, self.param("aes_thickness_mm") * 1e-3))
        if "aes_stiffness" in names:
            self.installed = float(self.param("aes_stiffness"))
        if "model_convention" in names:
            self._convention = ModelConvention(self.param("model_convention"))
        if "power_source" in names:
            self._power_source = PowerSource[self.param("power_source").upper()]
        if "measured_delay_s" in names:
            self._measured_delay_s = float(self.param("measured_delay_s"))
        if set(names) & {"aes_thickness_mm", "aes_stiffness", "model_convention", "pes_stiffness",
                         "window_cycles", "power_source"}:
            self._earlier_window_gaps += self._window.gaps
            self._window = PowerWindow(self.param("window_cycles"), aes_stiffness=self.installed,
                                       pes_stiffness=self.param("pes_stiffness"))
            self._measured = self._make_measured()
            self.get_logger().info(f"installed AES κ1 = {self.installed:.6g} N m "
                                   f"(d_T1 = {aes_thickness(self.fish, self.installed) * 1e3:.4g} mm); "
                                   "statistics restart at the next cycle")

    def _open_tail(self) -> None:
        # A lambda: in wall-time mode this runs inside LockstepAck's constructor, before _out exists.
        # Taken serialized: tail_dynamics' shape is unpacked by struct, any other deserialized.
        decode = JointStateDecoder([(("aes", "pes"), ("position", "velocity", "effort"))])
        self._tail_sub = self.subscribe(JointState, TAIL_JOINT_STATES, lambda data: self.on_tail_state(decode(data)),
                                        on_drained=lambda: self._out.flush(), raw=True)

    def _float64(self, value: float) -> Float64 | bytes:
        """std_msgs/Float64 ``value``, packed (raw_layout.py) when it can be."""
        return self._float_raw.pack(float(value)) if self._float_raw is not None else Float64(data=float(value))

    def on_tail_state(self, msg: JointState | JointStateView) -> None:
        """One tail state → T_m, P_m, E_aes, statistics (:class:`MotorFromTail`, M1–M12)."""
        if self.lockstep.skip(stamp_ns(msg.header.stamp)):
            return
        try:
            self._on_tail_state(msg)
        finally:
            self._out.handled(stamp_ns(msg.header.stamp))

    def _on_tail_state(self, msg: JointState | JointStateView) -> None:
        try:
            theta1, rate1, tau = joint_map(msg, ("aes", "pes"))["aes"]
        except KeyError:
            self.diagnostics.refuse("bad_tail_state", "tail/joint_states without the aes joint")
            return
        except CommandRejected as exc:
            self.diagnostics.refuse(exc.reason, str(exc))
            return
        if theta1 is None or rate1 is None or tau is None:
            self.diagnostics.refuse("bad_tail_state", "tail/joint_states without aes position, velocity and effort")
            return
        t = self._origin.seconds(msg.header.stamp)
        if self.stream.last_stamp is not None and t <= self.stream.last_stamp:
            self.diagnostics.refuse("stamp_not_increasing", f"tail state at {t:.9f} s is not after the last")
            return
        if self.stream.last_stamp is not None and t - self.stream.last_stamp > MAX_GAP_S:
            self.stream.reset()
            if self._timing is not None:
                self._timing.restart()
        self.stream.add(t)
        if self._timing is not None:
            due = self._timing.state(stamp_ns(msg.header.stamp), self.get_clock().now().nanoseconds)
            if due is not None:
                self.installed = self._window.aes_stiffness = due
        if self.installed != self._announced:
            self._announced = self.installed
            change = JointState(name=["aes"], position=[self.installed])
            change.header.stamp.sec, change.header.stamp.nanosec = msg.header.stamp.sec, msg.header.stamp.nanosec
            self._out.publish(self._stiffness_pub, change)
        s = self._motor.sample(t, theta1, rate1, tau, self.installed, self._convention)
        self.peak_torque = max(self.peak_torque, abs(s.torque))
        self.peak_power = max(self.peak_power, s.power)
        if self._state_raw is not None:         # packed CDR bytes (raw_layout.py)
            self._out.publish(self._state_pub, self._state_raw.pack(
                msg.header.stamp.sec, msg.header.stamp.nanosec, float(s.phase), float(s.omega), float(s.torque)))
        else:
            state = JointState(name=["motor"], position=[s.phase], velocity=[s.omega], effort=[s.torque])
            state.header.stamp.sec, state.header.stamp.nanosec = msg.header.stamp.sec, msg.header.stamp.nanosec
            self._out.publish(self._state_pub, state)
        self._out.publish(self._power_pub, self._float64(s.power))
        latency = (self.get_clock().now().nanoseconds - stamp_ns(msg.header.stamp)) * 1e-9
        self.latency.add(latency)
        self.latency_recent.add(latency)
        self._out.publish(self._energy_pub, self._float64(s.energy))
        self.samples += 1
        stats = self._window.add(t, s.phase, s.a, s.b, s.power, s.omega)
        measured = self._measured.add_tail(t, s.phase, s.omega, s.b)
        if self._power_source is PowerSource.MEASURED:
            for m in measured:
                self._emit(m)
        elif stats is not None:
            self._emit(stats)

    def on_aes_command(self, msg: Float64) -> None:
        """A κ1 setpoint [N m] of the variable-stiffness AES: installed without a window reset."""
        kappa = float(msg.data)
        if not self._valid_setpoint(kappa, "bad_aes_command"):
            return
        if self.stamped_setpoints:
            self.unstamped_ignored += 1           # the stamped copy on tuner/aes_stiffness_setpoint is followed
            return
        self.setpoints += 1
        if self._timing is not None:
            due = self._timing.setpoint(kappa, self.get_clock().now().nanoseconds)
            if due is None:
                return                            # installed with the tail state it belongs to
        self.installed = self._window.aes_stiffness = kappa

    def _valid_setpoint(self, kappa: float, reason: str) -> bool:
        """Whether a κ1 setpoint [N m] is finite and in [0, 100]; refused under ``reason`` if not."""
        if math.isfinite(kappa) and 0.0 <= kappa <= 100.0:
            return True
        self.diagnostics.refuse(reason, f"AES stiffness setpoint {kappa!r} N m outside [0, 100]")
        return False

    def on_aes_setpoint(self, msg: JointState) -> None:
        """A stamped κ1 setpoint (joint ``aes``, position [N m]): installed from the state after its stamp."""
        try:
            kappa = float(msg.position[list(msg.name).index("aes")])
        except (ValueError, IndexError):
            self.diagnostics.refuse("bad_aes_setpoint", "tuner/aes_stiffness_setpoint without an aes position")
            return
        if not self._valid_setpoint(kappa, "bad_aes_setpoint"):
            return
        self.setpoints += 1
        self.stamped_setpoints += 1
        if self._timing is not None:
            due = self._timing.stamped(kappa, stamp_ns(msg.header.stamp), self.get_clock().now().nanoseconds)
            if due is None:
                return
        self.installed = self._window.aes_stiffness = kappa

    def _make_measured(self) -> MeasuredPower:
        return MeasuredPower(self.param("window_cycles"), aes_stiffness=self.installed,
                             pes_stiffness=self.param("pes_stiffness"))

    def _emit(self, stats: PowerStats) -> None:
        stats = dataclasses.replace(stats, window_start_s=self._origin.absolute(stats.window_start_s))
        self.windows += 1
        self.last_stats = stats
        self._out.publish(self._stats_pub, stats_message(stats))

    def on_measured_state(self, msg: JointState) -> None:
        """Measured motor state (joint ``measured_joint``: effort T_m [N m] × velocity ω [rad/s] = P [W]).

        Timed by its stamp; one left unset (zero) by this node's clock at reception, as
        ``motor/power_measured`` is.
        """
        try:
            power = measured_power_of(msg, self._measured_joint)
        except CommandRejected as exc:
            self.diagnostics.refuse(exc.reason, str(exc))
            return
        if msg.header.stamp.sec == 0 and msg.header.stamp.nanosec == 0:
            t = self._received_s()
            if t is not None:
                self._measured_sample(t, power)
            return
        self._measured_sample(self._origin.seconds(msg.header.stamp), power)

    def on_measured_power(self, msg: Float64) -> None:
        """Measured motor power [W], unstamped: timed by this node's clock at reception."""
        t = self._received_s()
        if t is not None:
            self._measured_sample(t, float(msg.data))

    def _received_s(self) -> float | None:
        """Now on this node's clock, as seconds on the tail states' time axis; None before the first."""
        origin = self._origin.origin_ns
        return None if origin is None else (self.get_clock().now().nanoseconds - origin) * 1e-9

    def _measured_sample(self, t: float, power: float) -> None:
        try:
            checked_power(power)
        except CommandRejected as exc:
            self.diagnostics.refuse(exc.reason, str(exc))
            return
        for stats in self._measured.add_measured(t - self._measured_delay_s, power):
            if self._power_source is PowerSource.MEASURED:
                self._emit(stats)

    def diagnostic_report(self) -> tuple[int, str, dict[str, Any]]:
        """The node's status for ``/diagnostics``: (level, message, values)."""
        limits = self.fish.motor
        values: dict[str, Any] = {
            "aes_stiffness": self.installed, "aes_setpoints": self.setpoints,
            "aes_setpoints_stamped": self.stamped_setpoints, "aes_commands_unstamped_ignored": self.unstamped_ignored,
            "aes_setpoints_waiting": self._timing.pending if self._timing is not None else 0, "samples": self.samples,
            "windows": self.windows, "window_restarts_at_gaps": self._earlier_window_gaps + self._window.gaps,
            "tail_states_missing": self.stream.missing, "tail_state_rate_hz": self.stream.rate_hz,
            "peak_torque": self.peak_torque, "torque_max": limits.torque_max,
            "peak_power": self.peak_power if self.samples else 0.0, "power_allowable": limits.power_allowable,
            "convention": self._convention.value}
        if self.last_stats is not None:
            values.update(power_mean=self.last_stats.power_mean, power_var=self.last_stats.power_var)
        if self._measured.used or self._measured.too_old:
            # Measured samples paired with a tail state, and those older than every tail state kept
            # (stamped on another clock than the commands, or far behind them).
            values.update(measured_samples_used=self._measured.used, measured_samples_too_old=self._measured.too_old)
        recent = self.latency_recent
        if recent.count and recent.on_this_clock():
            values.update(latency_p50_ms=1e3 * recent.quantile(0.5), latency_p99_ms=1e3 * recent.quantile(0.99),
                          latency_max_ms=1e3 * recent.max_s)
        elif recent.count:
            # stamps on another clock (a replayed bag, an unsynchronised controller): no latency to tell
            values.update(command_stamp_offset_s=recent.last_s)       # receive time − stamp
        recent.reset()
        level, message = OK, "ok"
        if self.samples and self.peak_power > limits.power_allowable:
            level, message = ERROR, f"peak power {self.peak_power:.1f} W above P_allow {limits.power_allowable:g} W"
        elif self.peak_torque > limits.torque_max:
            level, message = WARN, f"peak torque {self.peak_torque:.2f} N m above T_m,max {limits.torque_max:g}"
        self.peak_torque, self.peak_power = 0.0, -math.inf      # peaks per report period
        return level, message, values


    def on_shutdown(self) -> None:
        """Print the node's final counters (the launcher and the tests read this line).

        With them, how many tail states were still queued unread at the stop (taken and dropped):
        a few at most, unless the executor stopped waking for them (a deaf motor_power).
        """
        queued = take_queued(self._tail_sub, lambda _: None, 100_000) if self._tail_sub is not None else 0
        lat = self.latency
        latency = (f"latency from command stamp p50 {1e3 * lat.quantile(0.5):.3f} ms p99 "
                   f"{1e3 * lat.quantile(0.99):.3f} ms max {1e3 * lat.max_s:.3f} ms" if lat.on_this_clock() else
                   f"no latency: receive time − command stamp is {lat.last_s:+.3f} s (the stamps are on another "
                   "clock, or a replayed bag's)")
        print(f"[fish_twin] motor_power published {self.samples} samples, {self.stream.missing} tail states "
              f"missing in the stream, {queued} queued unread at the stop; {latency}; last stamp "
              f"{self._origin.text(self.stream.last_stamp)}", flush=True)


def main(args: Sequence[str] | None = None) -> int:
    """Run the node until a stop signal; the exit code (see :func:`~fish_twin.nodes.run.run_node`)."""
    return run_node(MotorPower, args)


if __name__ == "__main__":
    raise SystemExit(main())
