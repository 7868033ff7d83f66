"""reel_commander: publishes ``reel/command`` (sensor_msgs/JointState) for a constant-speed motor.

Joints ``motor`` (φm in [0, 2π) [rad], ω [rad/s]) and ``reel`` (φD [rad], φ̇D [rad/s]) from M1.
``clock_mode: sim`` also publishes ``/clock`` at ``real_time_factor`` so that a graph running
with ``use_sim_time`` goes faster than real time. A frequency change keeps φm continuous.
A ``frequency_profile`` (``t:f`` pairs, :class:`~fish_twin.model.mission_profile.FrequencyProfile`)
replaces ``frequency_hz``: from the first command (or from when it is set) the frequency ramps
and steps through its knots and then holds, φm the exact integral of 2π f(t).
"""

from __future__ import annotations

import functools
import math
import threading
import time
from collections.abc import Sequence
from typing import Any

from rclpy.clock import Clock
from rclpy.clock_type import ClockType
from sensor_msgs.msg import JointState

from fish_twin.interfaces import NS_PER_S, REEL_COMMAND, set_stamp
from fish_twin.model.kinematics import reel_from_motor
from fish_twin.model.mission import MissionError
from fish_twin.model.mission_profile import FrequencyProfile
from fish_twin.nodes.diagnostics import OK, WARN
from fish_twin.nodes.parameters import ParamSpec
from fish_twin.nodes.raw_layout import joint_state_layout, layout_or_none
from fish_twin.nodes.run import run_node
from fish_twin.nodes.sim_driver import SimDriver
from fish_twin.nodes.twin_node import TwinNode, guarded


def _profile_error(text: str) -> str | None:
    if not text.strip():
        return None
    try:
        FrequencyProfile.parse(text)
    except MissionError as exc:
        return f"frequency_profile refused: {exc}"
    return None


SPECS = (
    ParamSpec("frequency_hz", 6.0, "tail-beat (motor) frequency f; 0 stops the motor", "Hz", 0.0, 20.0),
    ParamSpec("frequency_profile", "", "mission profile 't:f,t:f,...' (s, Hz; ramps between knots, a repeated "
              "time is a step, the last frequency holds); empty = frequency_hz", validate=_profile_error),
    ParamSpec("rate_hz", 1000.0, "command rate", "Hz", 1.0, 5000.0),
    ParamSpec("clock_mode", "wall", "time source: wall clock, or simulated time published on /clock",
              choices=("wall", "sim"), read_only=True),
    ParamSpec("real_time_factor", 1.0, "clock_mode sim: simulated seconds per wall second at most; 0 = as fast "
              "as the lockstep consumers allow", "-", 0.0, 1000.0),
    ParamSpec("clock_rate_hz", 20.0, "clock_mode sim: /clock messages per simulated second (every node with "
              "use_sim_time wakes for each; commands carry their own stamps)", "Hz", 1.0, 1000.0, read_only=True),
    ParamSpec("lockstep_consumers", "tail_dynamics,motor_power", "clock_mode sim: nodes (names) that must ack "
              "on sim/ack before commands start; any other node that acks joins", read_only=True),
    ParamSpec("lockstep_window_s", 0.2, "clock_mode sim: most command time ahead of the slowest consumer's ack",
              "s", 0.001, 10.0, read_only=True),
    ParamSpec("on_consumer_lost", "pause", "clock_mode sim: a consumer silent for 1 s pauses the graph until it "
              "is back, or is left out", choices=("pause", "continue"), read_only=True),
    ParamSpec("sim_duration_s", 0.0, "clock_mode sim: stop commanding after this much simulated time "
              "(0 = never)", "s", 0.0, 1e6, read_only=True),
    ParamSpec("joints", "both", "joints sent: both, motor only, or reel only (like a reel encoder)",
              choices=("both", "motor", "reel")),
    ParamSpec("burst", 3, "wall mode: commands published together per wake-up (their stamps stay on the "
              "rate_hz grid); >1 trades latency for CPU in every subscriber", "commands", 1, 100),
    ParamSpec("await_subscribers", 0, "wall mode: subscriptions matched on reel/command before the first command "
              "(the launcher sets its graph's count), waiting at most await_timeout_s", "subscriptions", 0, 1000,
              read_only=True),
    ParamSpec("start_phase", 0.0, "motor angle at the first command", "rad", 0.0, 2.0 * math.pi,
              read_only=True),
)

JOINT_NAMES: dict[str, tuple[str, ...]] = {"both": ("motor", "reel"), "motor": ("motor",), "reel": ("reel",)}
"""The command's joint names per ``joints`` setting."""

# Wall mode: ticks published late at most (a longer stall restarts the tick grid).
_MAX_CATCH_UP = 200


class ReelCommander(TwinNode):
    """The ``reel_commander`` node (see the module docstring)."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("reel_commander", SPECS, **kwargs)
        self._pub = self.publisher(JointState, REEL_COMMAND)
        self._sim = self.param("clock_mode") == "sim"
        self._wall = Clock(clock_type=ClockType.SYSTEM_TIME)
        self._omega = 2.0 * math.pi * self.param("frequency_hz")
        self._period_ns = 1e9 / self.param("rate_hz")       # cached: used at every tick
        self._burst = self.param("burst")
        self._joints = self.param("joints")             # cached: read at every command
        # Commands go out as packed CDR bytes (raw_layout.py), one layout per joints setting.
        self._raw = {joints: layout_or_none(functools.partial(joint_state_layout, names, "", ("position", "velocity")),
                                            self.get_logger())
                     for joints, names in JOINT_NAMES.items()}
        self._phase0 = self.param("start_phase")
        self._t_ref_ns: int | None = None         # time at which φm = _phase0
        self._profile = self._parse_profile(self.param("frequency_profile"))
        self._sim_ns = 0
        self._tick_index = 0
        self._grid_origin_ns: int | None = None
        self._last_ns: int | None = None
        self.sent = 0
        self.stalls = 0                 # wall mode: stalls over _MAX_CATCH_UP ticks, after which the grid restarts
        self.last_sent_ns = 0
        self._timer = None
        self._driver: SimDriver | None = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._make_timer()
        self.add_post_set_parameters_callback(self._on_parameters_set)

    def _make_timer(self) -> None:
        if self._sim:
            if self._driver is None:
                self._driver = SimDriver(
                    self, self._publish_sim, rate_hz=self.param("rate_hz"),
                    real_time_factor=self.param("real_time_factor"),
                    consumers=[c.strip() for c in self.param("lockstep_consumers").split(",") if c.strip()],
                    window_s=self.param("lockstep_window_s"), pause_on_loss=self.param("on_consumer_lost") == "pause",
                    clock_rate_hz=self.param("clock_rate_hz"), duration_s=self.param("sim_duration_s"))
        elif self._thread is None:
            # Wall mode: a plain thread sleeps to the next due tick and publishes. At 1 kHz an
            # rclpy timer costs ~2x the CPU (an executor wake-up per tick); the executor thread
            # stays free for parameters and diagnostics.
            self._thread = threading.Thread(target=self._run_wall, name="reel_commander", daemon=True)
            self._thread.start()

    def awaiting(self) -> list[str]:
        """Besides the publishers awaited, in wall mode ``await_subscribers`` matched on reel/command."""
        short = 0 if self._sim else self.param("await_subscribers") - self._pub.get_subscription_count()
        return super().awaiting() + ([f"{short} more subscriptions on {self._pub.topic_name}"] if short > 0 else [])

    def _run_wall(self) -> None:
        # The first command waits on discovery: a subscriber matched later misses the start.
        deadline = time.monotonic() + float(self.param("await_timeout_s"))
        while self.awaiting() and time.monotonic() < deadline and not self._stop.is_set() and self.context.ok():
            self._stop.wait(0.01)
        catch_up = guarded(self, self._catch_up)
        while not self._stop.is_set() and self.context.ok():
            with self._lock:
                catch_up()
                due = self._tick_index + self._burst - 1
                wait = (self._tick_ns(due, self._grid_origin_ns or 0) - self._now_ns()) * 1e-9
            if wait > 0:
                self._stop.wait(wait)

    def on_shutdown(self) -> None:
        """Print the node's final counters (the launcher and the tests read this line)."""
        if self._stop.is_set():
            return
        self._stop.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=1.0)
        last = f"{self.last_sent_ns * 1e-9:.6f} s" if self.sent else "none"
        sim = f"; {self._driver.summary()}" if self._driver is not None else ""
        print(f"[fish_twin] reel_commander sent {self.sent} commands, last stamp {last}{sim}", flush=True)

    def destroy_node(self) -> None:
        """Stop the publishing thread, then destroy the node."""
        self.on_shutdown()
        super().destroy_node()

    def _now_ns(self) -> int:
        return self._sim_ns if self._sim else self._wall.now().nanoseconds

    def _parse_profile(self, text: str) -> FrequencyProfile | None:
        if not text.strip():
            return None
        try:
            return FrequencyProfile.parse(text)
        except MissionError as exc:       # a bad start value: refused, the constant frequency stays
            self.diagnostics.refuse("bad_parameter", f"frequency_profile refused: {exc}")
            return None

    def motor_angle(self, t_ns: int) -> float:
        """φm(t) [rad], continuous across frequency changes (times in integer ns: no rounding)."""
        if self._t_ref_ns is None:
            self._t_ref_ns = t_ns
        if self._profile is not None:
            return float(self._phase0 + self._profile.phase_at((t_ns - self._t_ref_ns) * 1e-9))
        return float(self._phase0 + self._omega * (t_ns - self._t_ref_ns) * 1e-9)

    def motor_speed(self, t_ns: int) -> float:
        """ω(t) [rad/s] (the profile's 2π f(t), else the constant frequency's)."""
        if self._profile is not None and self._t_ref_ns is not None:
            return 2.0 * math.pi * self._profile.frequency_at((t_ns - self._t_ref_ns) * 1e-9)
        return float(self._omega)

    def _on_parameters_set(self, params: list[Any]) -> None:
        with self._lock:
            self._apply_parameters({p.name for p in params})

    def _apply_parameters(self, names: set[str]) -> None:
        if names & {"frequency_hz", "frequency_profile"}:
            t = self._last_ns if self._last_ns is not None else self._now_ns()
            self._phase0 = self.motor_angle(t) % (2.0 * math.pi)
            self._t_ref_ns = t if self._last_ns is not None else None
            self._omega = 2.0 * math.pi * self.param("frequency_hz")
            self._profile = self._parse_profile(self.param("frequency_profile"))
        if "burst" in names:
            self._burst = self.param("burst")
        if "joints" in names:
            self._joints = self.param("joints")
        if self._driver is not None and "real_time_factor" in names:
            gate, factor = self._driver.gate, self.param("real_time_factor")
            if factor > 0 and gate.started_s is not None:    # continue from here at the new pace
                gate.started_s = time.monotonic() - gate.newest_ns * 1e-9 / factor
            gate.real_time_factor = factor
        if "rate_hz" in names and self._driver is not None:
            self._driver.period_ns = 1e9 / self.param("rate_hz")
            self._driver.tick = math.floor(self._sim_ns / self._driver.period_ns) + 1
        elif "rate_hz" in names:
            self._period_ns = 1e9 / self.param("rate_hz")
            self._grid_origin_ns = None                       # wall: a new grid from now

    def _publish_sim(self, t_ns: int) -> None:
        self._sim_ns = t_ns
        self._publish(t_ns)

    def _tick_ns(self, k: int, origin: int) -> int:
        return int(origin + round(k * self._period_ns))

    def _catch_up(self) -> None:
        """Wall mode: publish every tick of the nominal grid t_k = t_0 + k/rate that is due.

        Stamps stay on a uniform grid even when the timer fires late (a busy machine), so the
        stream has no gaps; after a stall longer than _MAX_CATCH_UP ticks the grid restarts.
        """
        now = self._now_ns()
        if self._grid_origin_ns is None or now - self._tick_ns(self._tick_index, self._grid_origin_ns) > \
                _MAX_CATCH_UP * self._period_ns:
            if self._grid_origin_ns is not None:
                self.stalls += 1
                self.get_logger().warning(
                    f"stalled {(now - self._tick_ns(self._tick_index, self._grid_origin_ns)) * 1e-6:.0f} ms, over "
                    f"{_MAX_CATCH_UP} commands: the command grid restarts from now (those are not sent)")
            self._grid_origin_ns, self._tick_index = now, 0
        burst = self._burst
        # Due ticks go out when a whole burst is due (burst = 1: every tick as soon as it is due).
        while self._tick_ns(self._tick_index + burst - 1, self._grid_origin_ns) <= now:
            for _ in range(burst):
                self._publish(self._tick_ns(self._tick_index, self._grid_origin_ns))
                self._tick_index += 1

    def _publish(self, t_ns: int) -> None:
        self._last_ns = t_ns
        phi = self.motor_angle(t_ns) % (2.0 * math.pi)
        omega = self.motor_speed(t_ns)
        reel = reel_from_motor(phi, omega, self.fish.transmission.eccentric_ratio)
        joints = self._joints
        names = JOINT_NAMES[joints]
        values = {"motor": (phi, omega), "reel": (float(reel.angle), float(reel.rate))}
        positions = [values[name][0] for name in names]
        velocities = [values[name][1] for name in names]
        layout = self._raw.get(joints)
        if layout is not None:
            self._pub.publish(layout.pack(*divmod(int(t_ns), NS_PER_S), *positions, *velocities))
        else:
            msg = JointState(name=list(names), position=positions, velocity=velocities)
            set_stamp(msg.header.stamp, t_ns)
            self._pub.publish(msg)
        self.sent += 1
        self.last_sent_ns = t_ns

    def diagnostic_report(self) -> tuple[int, str, dict[str, Any]]:
        """The node's status for ``/diagnostics``: (level, message, values)."""
        frequency = self.motor_speed(self._last_ns or 0) / (2.0 * math.pi)
        values: dict[str, Any] = {}
        level, note = OK, ""
        if self._driver is not None:
            values = self._driver.diagnostic_values()
            factor = self._driver.gate.real_time_factor
            if values["waiting_for"]:
                level, note = WARN, f"; waiting for {values['waiting_for']}"
            elif self._driver.behind:
                level, note = WARN, f"; ×{values['achieved_factor']:.2f} achieved of ×{factor:g} requested"
        return level, f"commanding {frequency:g} Hz" + (" (profile)" if self._profile else "") + note, {**values,
            "frequency_hz": frequency, "rate_hz": self.param("rate_hz"),
            "clock_mode": self.param("clock_mode"), "commands_sent": self.sent, "stalls": self.stalls,
            "profile_origin_ns": self._t_ref_ns if self._profile is not None and self._t_ref_ns is not None else 0}


def main(args: Sequence[str] | None = None) -> int:
    """Run the node until a stop signal; the exit code (see :func:`~fish_twin.nodes.run.run_node`)."""
    return run_node(ReelCommander, args)


if __name__ == "__main__":
    raise SystemExit(main())
