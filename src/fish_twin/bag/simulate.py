"""``fish-twin simulate --bag``: the live graph's bag, written from the offline model.

The same topics, types and stamps as the graph would publish for a commander at ``rate_hz``:
commands on an exact grid, the tail integrated message by message (:class:`TailIntegrator`, as
tail_dynamics does), the motor from the tail state (:class:`MotorFromTail`, as motor_power
does), statistics per window of whole cycles (:class:`PowerWindow`). Log time = stamp.
Ctrl-C/SIGTERM stops after the current command and the bag is closed intact.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from fish_twin.bag.writer import BagWriter, typestore
from fish_twin.interfaces import (
    AES_ENERGY,
    AES_STIFFNESS,
    MOTOR_POWER,
    MOTOR_POWER_STATS,
    MOTOR_STATE,
    NS_PER_S,
    REEL_COMMAND,
    TAIL_JOINT_STATES,
    TAIL_WRENCH,
    TUNER_AES_COMMAND,
    TUNER_AES_SETPOINT,
    TUNER_OPTIMUM,
    TWIN_TOPICS,
)
from fish_twin.live.command import Command
from fish_twin.live.motor_from_tail import MotorFromTail
from fish_twin.live.power_window import POWER_STATS_FIELDS, PowerStats, PowerWindow
from fish_twin.live.tail_integrator import TailIntegrator
from fish_twin.model.kinematics import reel_from_motor
from fish_twin.model.params import FishParams, params_to_mapping
from fish_twin.runtime.stop_signals import deferred_stop

__all__ = ["SimulatedBag", "write_simulated_bag"]


@dataclass(frozen=True)
class SimulatedBag:
    """What ``simulate --bag`` wrote: path, message counts, simulated and wall seconds."""

    path: Path
    messages: int
    commands: int
    windows: int
    seconds_simulated: float
    seconds_wall: float
    interrupted: bool = False


class _Serializer:
    """CDR for the twin's message types, built with the rosbags typestore (no rclpy needed)."""

    def __init__(self) -> None:
        ts = typestore()
        self.ts = ts
        self.joint_state, self.header, self.time = (ts.types[n] for n in (
            "sensor_msgs/msg/JointState", "std_msgs/msg/Header", "builtin_interfaces/msg/Time"))
        self.wrench_stamped, self.wrench, self.vector = (ts.types[n] for n in (
            "geometry_msgs/msg/WrenchStamped", "geometry_msgs/msg/Wrench", "geometry_msgs/msg/Vector3"))
        self.f64, self.f64_array, self.layout, self.dim = (ts.types[n] for n in (
            "std_msgs/msg/Float64", "std_msgs/msg/Float64MultiArray", "std_msgs/msg/MultiArrayLayout",
            "std_msgs/msg/MultiArrayDimension"))
        self.empty = np.zeros(0)

    def _cdr(self, msg: Any) -> bytes:
        return bytes(self.ts.serialize_cdr(msg, msg.__msgtype__))

    def stamp(self, stamp_ns: int) -> Any:
        return self.time(sec=stamp_ns // NS_PER_S, nanosec=stamp_ns % NS_PER_S)

    def joints(self, stamp: Any, names: list[str], position: list[float], velocity: list[float],
               effort: list[float] | None = None) -> bytes:
        return self._cdr(self.joint_state(
            header=self.header(stamp=stamp, frame_id=""), name=names, position=np.array(position),
            velocity=np.array(velocity), effort=self.empty if effort is None else np.array(effort)))

    def wrench_msg(self, stamp: Any, fx: float, fy: float, mz: float) -> bytes:
        return self._cdr(self.wrench_stamped(
            header=self.header(stamp=stamp, frame_id="tail_base"),
            wrench=self.wrench(force=self.vector(x=fx, y=fy, z=0.0), torque=self.vector(x=0.0, y=0.0, z=mz))))

    def scalar(self, value: float) -> bytes:
        return self._cdr(self.f64(data=value))

    def stats(self, values: list[float]) -> bytes:
        label = ",".join(POWER_STATS_FIELDS)
        return self._cdr(self.f64_array(
            layout=self.layout(dim=[self.dim(label=label, size=len(values), stride=len(values))], data_offset=0),
            data=np.array(values)))


class _GraphOnBag:
    """What the live graph publishes for each command of a commander's grid, written to a bag."""

    def __init__(self, params: FishParams, writer: BagWriter, *, frequency_hz: float, aes_stiffness: float,
                 pes_stiffness: float, rate_hz: float, window_cycles: int, namespace: str, t0_ns: int) -> None:
        self.writer, self.cdr = writer, _Serializer()
        ns = namespace.rstrip("/")
        self.topics = {t.name: t.resolve(ns) for t in TWIN_TOPICS}
        for t in TWIN_TOPICS:
            if t not in (TUNER_OPTIMUM, TUNER_AES_COMMAND, TUNER_AES_SETPOINT):   # no tuner or scheduler here
                writer.add_topic(self.topics[t.name], t.type_name)
        self.omega = 2.0 * math.pi * frequency_hz
        self.rate_hz, self.t0_ns = rate_hz, t0_ns
        self.aes_stiffness, self.pes_stiffness = aes_stiffness, pes_stiffness
        self.eccentric_ratio = params.transmission.eccentric_ratio
        self.integrator = TailIntegrator(params, pes_stiffness)
        self.motor = MotorFromTail(params)
        self.window = PowerWindow(window_cycles, aes_stiffness=aes_stiffness, pes_stiffness=pes_stiffness)
        self.announced = False

    def step(self, k: int) -> PowerStats | None:
        """Command k of the grid and what the graph publishes for it; a window's statistics if it closed."""
        cdr, write, topics = self.cdr, self.writer.write, self.topics
        stamp_ns = self.t0_ns + round(k * 1e9 / self.rate_hz)
        t = (stamp_ns - self.t0_ns) * 1e-9
        phi = (self.omega * t) % (2.0 * math.pi)
        reel = reel_from_motor(phi, self.omega, self.eccentric_ratio)
        stamp = cdr.stamp(stamp_ns)
        write(topics[REEL_COMMAND.name], stamp_ns, cdr.joints(
            stamp, ["motor", "reel"], [phi, float(reel.angle)], [self.omega, float(reel.rate)]))
        sample = self.integrator.push(Command(t, motor_angle=phi, motor_speed=self.omega))
        if sample is None:
            return None
        ld = sample.loads
        write(topics[TAIL_JOINT_STATES.name], stamp_ns, cdr.joints(
            stamp, ["aes", "pes"], [float(ld.theta1), float(ld.theta_s)],
            [float(ld.theta1_rate), float(ld.theta_s_rate)],
            [float(ld.joint_torque), self.pes_stiffness * float(ld.theta_s)]))
        write(topics[TAIL_WRENCH.name], stamp_ns, cdr.wrench_msg(
            stamp, float(ld.force_x), float(ld.force_y), float(ld.moment_z)))
        if not self.announced:            # motor_power announces its κ1 with the first state
            self.announced = True
            write(topics[AES_STIFFNESS.name], stamp_ns, cdr.joints(stamp, ["aes"], [self.aes_stiffness], []))
        m = self.motor.sample(t, float(ld.theta1), float(ld.theta1_rate), float(ld.joint_torque), self.aes_stiffness)
        write(topics[MOTOR_STATE.name], stamp_ns, cdr.joints(stamp, ["motor"], [m.phase], [m.omega], [m.torque]))
        write(topics[MOTOR_POWER.name], stamp_ns, cdr.scalar(m.power))
        write(topics[AES_ENERGY.name], stamp_ns, cdr.scalar(m.energy))
        stats = self.window.add(t, m.phase, m.a, m.b, m.power, m.omega)
        if stats is not None:
            values = stats.to_list()
            values[POWER_STATS_FIELDS.index("window_start_s")] += self.t0_ns * 1e-9
            write(topics[MOTOR_POWER_STATS.name], stamp_ns, cdr.stats(values))
        return stats


def write_simulated_bag(params: FishParams, path: Path, *, frequency_hz: float, duration_s: float,
                        aes_stiffness: float, pes_stiffness: float, rate_hz: float = 1000.0,
                        window_cycles: int = 6, namespace: str = "/fish", storage: str = "mcap",
                        start_time_s: float | None = None) -> SimulatedBag:
    """Write ``duration_s`` of the twin at ``frequency_hz`` (Hz) into a new bag at ``path``.

    κ1 = ``aes_stiffness`` and κ2 = ``pes_stiffness`` in N·m/rad. A stop signal ends the run
    after the current command; the bag is closed with what was written (``interrupted``).
    """
    import yaml

    t_wall = time.perf_counter()
    writer = BagWriter(path, storage=storage, flush_period_s=1e9, custom_data={
        "fish_twin.fish_params": yaml.safe_dump(params_to_mapping(params), sort_keys=False),
        "fish_twin.aes_stiffness": repr(float(aes_stiffness)), "fish_twin.namespace": namespace or "/",
        "fish_twin.source": "fish-twin simulate --bag"})
    t0_ns = math.floor(time.time() if start_time_s is None else start_time_s) * NS_PER_S
    graph = _GraphOnBag(params, writer, frequency_hz=frequency_hz, aes_stiffness=aes_stiffness,
                        pes_stiffness=pes_stiffness, rate_hz=rate_hz, window_cycles=window_cycles,
                        namespace=namespace, t0_ns=t0_ns)
    done = windows = 0
    with deferred_stop() as stop:
        try:
            for k in range(1, round(duration_s * rate_hz) + 1):
                if stop.requested:
                    break
                if graph.step(k) is not None:
                    windows += 1
                done = k
        finally:
            writer.close()
    return SimulatedBag(path=Path(path), messages=writer.written, commands=done, windows=windows,
                        seconds_simulated=done / rate_hz, seconds_wall=time.perf_counter() - t_wall,
                        interrupted=stop.requested)
