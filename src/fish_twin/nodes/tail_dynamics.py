"""tail_dynamics: integrates the tail between consecutive ``reel/command`` stamps (M4–M8).

Publishes, per accepted command and stamped with its time, ``tail/joint_states``
(sensor_msgs/JointState: ``aes`` = θ1, θ̇1, τJ1; ``pes`` = θs, θ̇s, κ2·θs) and ``tail/wrench``
(geometry_msgs/WrenchStamped in ``tail_base``: force.x = thrust, negative = forward; torque.z
about the tail base). Inside a hole in the stamps (an interval longer than
:data:`~fish_twin.live.tail_integrator.FILL_AFTER` stream periods: a sender that stalled, then
sent its backlog) it also publishes the states the tail passed through, one per period, stamped
with their times (``states_filled`` in /diagnostics). The tail starts from rest. Hold: if no
command arrives for ``command_timeout_s``, nothing is published and the hold is reported in
/diagnostics. The next command restarts the tail from rest if its stamp is more than
``command_timeout_s`` after the last one's; a stream that was only late (its stamps go on) goes on.
A command's time is its header stamp; an unset (zero) stamp is refused, unless ``command_stamps``
is ``receive``: every command is then timed by its receive time on the node's clock, and its
states are stamped with that time.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from geometry_msgs.msg import WrenchStamped
from sensor_msgs.msg import JointState

from fish_twin.interfaces import REEL_COMMAND_INPUT, TAIL_JOINT_STATES, TAIL_WRENCH, stamp_ns
from fish_twin.live.command import CommandRejected
from fish_twin.live.tail_integrator import TailIntegrator, TailSample
from fish_twin.model.params import FishParams
from fish_twin.nodes.command_input import CommandInput, command_input_specs
from fish_twin.nodes.diagnostics import ERROR, OK, WARN
from fish_twin.nodes.lockstep import LockstepAck, Outbox
from fish_twin.nodes.parameters import ParamSpec
from fish_twin.nodes.raw_layout import (
    JointStateDecoder,
    JointStateView,
    joint_state_layout,
    layout_or_none,
    wrench_layout,
)
from fish_twin.nodes.run import run_node
from fish_twin.nodes.stamps import BurstClock
from fish_twin.nodes.telemetry.stream import StreamMonitor
from fish_twin.nodes.twin_node import TwinNode

ABSORBABLE_JITTER = 0.3
"""Stamp jitter (rms) as a fraction of the command period beyond which stamps reorder and the
drive estimate degrades: reported WARN."""


def specs(fish: FishParams) -> tuple[ParamSpec, ...]:
    """The node's parameters; defaults come from the fish parameter file."""
    return (
        ParamSpec("pes_stiffness", fish.pes_stiffness, "PES stiffness κ2 (default: the parameter file's)",
                  "N m", 1e-3, 100.0),
        ParamSpec("max_step_s", 0.0, "largest internal RK4 substep; 0 = automatic (ω_n h ≤ 0.25)", "s",
                  0.0, 0.01),
        ParamSpec("command_timeout_s", 0.5, "no command for this long = hold", "s", 0.01, 60.0),
        *command_input_specs(),
    )


_FILL_REFRESH = 64
"""Accepted commands between two reads of the stream's period for filling holes."""

TAIL_JOINTS = ("aes", "pes")
TAIL_FRAME = "tail_base"


class TailDynamics(TwinNode):
    """The ``tail_dynamics`` node (see the module docstring)."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("tail_dynamics", specs, **kwargs)
        self._state_pub = self.publisher(JointState, TAIL_JOINT_STATES)
        self._wrench_pub = self.publisher(WrenchStamped, TAIL_WRENCH)
        # Both published as packed CDR bytes (raw_layout.py: half the CPU of a message publish).
        self._state_raw = layout_or_none(lambda: joint_state_layout(TAIL_JOINTS), self.get_logger())
        self._wrench_raw = layout_or_none(lambda: wrench_layout(TAIL_FRAME), self.get_logger())
        self._integrator = self._make_integrator()
        self.stream = StreamMonitor()
        self._commands: Any = None
        self.lockstep = LockstepAck(self, ready=lambda: self._commands.get_publisher_count() > 0)
        self._out = Outbox(self.lockstep)       # sim mode: the states of a burst go out together
        # Taken serialized: the three shapes of the configured joint names (``command_joints``; our
        # commander's ``joints`` settings by default) are unpacked by struct, any other is deserialized.
        self._input = CommandInput(self, allow_receive=not self.lockstep.enabled)
        self._origin = self._input.origin
        joints = self._input.joints
        self._decode = JointStateDecoder([(names, ("position", "velocity")) for names in
                                          (joints, joints[:1], joints[1:])])
        self._commands = self.subscribe(JointState, REEL_COMMAND_INPUT,
                                        lambda data: self.on_command(self._decode(data)),
                                        on_drained=self._end_burst, raw=True)
        self.accepted = 0
        self.filled = 0                        # states published inside holes of the stream
        self._fill_spacing_s = 0.0             # the stream's period, refreshed every _FILL_REFRESH commands
        self.diverged = 0
        self.holding = False
        self._last_receive_ns: int | None = None
        self._received = BurstClock(self)          # the receive time of the burst being drained
        self._offset_s = 0.0                   # receive time − stamp, averaged [s]
        self.create_timer(0.05, self._check_timeout)
        self.add_post_set_parameters_callback(lambda _: self._rebuild())

    def _make_integrator(self) -> TailIntegrator:
        return TailIntegrator(self.fish, self.param("pes_stiffness"), max_step_s=self.param("max_step_s"),
                              max_gap_s=self.param("command_timeout_s"))

    def _rebuild(self) -> None:
        # κ2 or the step changed: keep the tail's state, continue the stream with the new values.
        old = self._integrator
        self._integrator = self._make_integrator()
        self._integrator.track, self._integrator.state = old.track, old.state
        self._integrator.track.max_gap_s = self._integrator.track.estimator.max_late_s = \
            self.param("command_timeout_s")
        self._input.configure()

    def _end_burst(self) -> None:
        self._received.end_burst()
        self._out.flush()

    def _check_timeout(self) -> None:
        if self._last_receive_ns is None or self.holding:
            return
        idle = (self.get_clock().now().nanoseconds - self._last_receive_ns) * 1e-9
        if idle > self.param("command_timeout_s"):
            # The tail's state stays: whether the stream stopped or was only late, the next stamp says
            # (the integrator restarts from rest after a stamp gap over command_timeout_s). A graph
            # starved of CPU for 0.53 s here restarted a continuous stream from rest.
            self.holding = True
            self.get_logger().warning(f"no command for {idle:.2f} s: hold")

    def on_command(self, msg: JointState | JointStateView) -> None:
        """One ``reel/command``: integrate the tail to its stamp and publish, or refuse it."""
        try:
            self._on_command(msg)
        finally:
            self._out.handled(stamp_ns(msg.header.stamp))

    def _on_command(self, msg: JointState | JointStateView) -> None:
        try:
            command, used_ns = self._input.read(msg)
            samples = self._integrator.push_filled(command, self._fill_spacing_s)
        except CommandRejected as exc:
            self.diagnostics.refuse(exc.reason, str(exc))
            return
        except FloatingPointError as exc:
            self.diverged += 1
            self.diagnostics.refuse("diverged", str(exc))
            return
        self._last_receive_ns = self._received.now_ns()
        self._offset_s += 0.01 * ((self._last_receive_ns - used_ns) * 1e-9 - self._offset_s)
        if not samples:                        # a first motor angle without speed: nothing to show yet
            return
        sample = samples[-1]
        if sample.restarted:
            self.stream.reset()
        self.stream.add(command.stamp_s)
        if self.accepted % _FILL_REFRESH == 0:
            self._fill_spacing_s = self.stream.period_s
        if self.holding:
            self.holding = False
            self.get_logger().info("commands resumed: " + ("tail restarted from rest" if sample.restarted
                                                            else "the stream goes on from its last stamp"))
        self.accepted += 1
        if len(samples) > 1:
            origin = self._origin.origin_ns or 0
            for inside in samples[:-1]:
                ns = origin + round(inside.stamp_s * 1e9)
                self._publish(ns // 1_000_000_000, ns % 1_000_000_000, inside)
            self.filled += len(samples) - 1
        self._publish(used_ns // 1_000_000_000, used_ns % 1_000_000_000, sample)

    def _publish(self, sec: int, nanosec: int, s: TailSample) -> None:
        ld = s.loads
        k2 = self._integrator.pes_stiffness
        state = (float(ld.theta1), float(ld.theta_s), float(ld.theta1_rate), float(ld.theta_s_rate),
                 float(ld.joint_torque), float(k2 * ld.theta_s))
        wrench = (float(ld.force_x), float(ld.force_y), 0.0, 0.0, 0.0, float(ld.moment_z))
        if self._state_raw is not None and self._wrench_raw is not None:
            self._out.publish(self._state_pub, self._state_raw.pack(sec, nanosec, *state))
            self._out.publish(self._wrench_pub, self._wrench_raw.pack(sec, nanosec, *wrench))
            return
        out = JointState(name=list(TAIL_JOINTS), position=list(state[0:2]), velocity=list(state[2:4]),
                         effort=list(state[4:6]))
        out.header.stamp.sec, out.header.stamp.nanosec = sec, nanosec
        self._out.publish(self._state_pub, out)
        msg = WrenchStamped()
        msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nanosec
        msg.header.frame_id = TAIL_FRAME
        msg.wrench.force.x, msg.wrench.force.y, msg.wrench.torque.z = wrench[0], wrench[1], wrench[5]
        self._out.publish(self._wrench_pub, msg)

    def diagnostic_report(self) -> tuple[int, str, dict[str, Any]]:
        """The node's status for ``/diagnostics``: (level, message, values)."""
        track = self._integrator.track
        jitter = self.stream.jitter_s
        values = {"commands_accepted": self.accepted, "states_filled": self.filled,
                  "commands_missing": self.stream.missing,
                  "command_rate_hz": self.stream.rate_hz, "stamp_jitter_s": jitter,
                  "stamp_noise_model_s": track.estimator.jitter_s,
                  "drive_angle_sigma_rad": track.estimator.angle_sigma if track.estimator.ready else 0.0,
                  "stamp_offset_s": self._offset_s, "stream_restarts": track.restarts,
                  "late_stamps_skipped": track.estimator.late_stamps,
                  "drive_phase_reacquisitions": track.estimator.phase_reacquisitions,
                  "commands_without_rates": track.without_rates,
                  "duplicates": track.duplicates, "holding": self.holding,
                  "command_stamps": "receive" if self._input.receive else "header",
                  "command_joints": ",".join(self._input.joints),
                  "pes_stiffness": self._integrator.pes_stiffness, "substeps": self._integrator.substeps,
                  "integrator_restarts_nan": self.diverged}
        if self.diverged:
            return ERROR, "integrator diverged (NaN guard restarted the tail)", values
        period = self.stream.period_s
        if period > 0 and jitter > ABSORBABLE_JITTER * period:
            text = (f"command stamps jitter by {1e3 * jitter:.3g} ms rms, over {ABSORBABLE_JITTER:g} of the "
                    f"{1e3 * period:.3g} ms period: ")
            if not track.last_had_rates:
                # Without a rate a late stamp reads as a change of speed: a stalled publisher's angles
                # alone put the drive up to 1.5 rad off and power windows far off (docs/robustness.md).
                return WARN, text + ("the commands carry no speed, so late stamps cannot be told from "
                                     "changes of speed: send the motor speed (JointState velocity)"), values
            return WARN, text + "the drive estimate may lag or reorder commands", values
        if self.holding:
            return WARN, "hold: command stream stopped", values
        if self._last_receive_ns is None:
            return OK, "waiting for reel/command", values
        return OK, "integrating", values


    def on_shutdown(self) -> None:
        """Print the node's final counters (the launcher and the tests read this line)."""
        print(f"[fish_twin] tail_dynamics accepted {self.accepted} commands, {self.stream.missing} missing "
              f"in the stream, {self.filled} states filled into its holes, "
              f"last stamp {self._origin.text(self.stream.last_stamp)}", flush=True)


def main(args: Sequence[str] | None = None) -> int:
    """Run the node until a stop signal; the exit code (see :func:`~fish_twin.nodes.run.run_node`)."""
    return run_node(TailDynamics, args)


if __name__ == "__main__":
    raise SystemExit(main())
