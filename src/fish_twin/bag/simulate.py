"""``fish-twin simulate --bag``: the live graph's bag, written from the offline model.

The same topics, types and stamps as the graph would publish for a commander at ``rate_hz``:
commands on an exact grid, the tail integrated message by message (:class:`TailIntegrator`, as
tail_dynamics does), the motor from the tail state (:class:`MotorFromTail`, as motor_power
does), statistics per window of whole cycles (:class:`PowerWindow`). Log time = stamp.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fish_twin.bag.writer import BagWriter, typestore
from fish_twin.interfaces import TWIN_TOPICS
from fish_twin.model.command import Command
from fish_twin.model.kinematics import reel_from_motor
from fish_twin.model.live import TailIntegrator
from fish_twin.model.motor_from_tail import MotorFromTail
from fish_twin.model.params import FishParams, params_to_mapping
from fish_twin.model.power_window import PowerWindow

__all__ = ["SimulatedBag", "write_simulated_bag"]


@dataclass(frozen=True)
class SimulatedBag:
    path: Path
    messages: int
    commands: int
    windows: int
    seconds_simulated: float
    seconds_wall: float


def write_simulated_bag(params: FishParams, path: Path, *, frequency_hz: float, duration_s: float,
                        aes_stiffness: float, pes_stiffness: float, rate_hz: float = 1000.0,
                        window_cycles: int = 6, namespace: str = "/fish", storage: str = "mcap",
                        start_time_s: float | None = None) -> SimulatedBag:
    """Write ``duration_s`` of the twin at ``frequency_hz`` into a new bag at ``path``."""
    import yaml

    t_wall = time.perf_counter()
    ts = typestore()
    joint_state, header_t, time_t = (ts.types[n] for n in (
        "sensor_msgs/msg/JointState", "std_msgs/msg/Header", "builtin_interfaces/msg/Time"))
    wrench_t, wrench_inner, vec = (ts.types[n] for n in (
        "geometry_msgs/msg/WrenchStamped", "geometry_msgs/msg/Wrench", "geometry_msgs/msg/Vector3"))
    f64, f64_array, layout_t, dim_t = (ts.types[n] for n in (
        "std_msgs/msg/Float64", "std_msgs/msg/Float64MultiArray", "std_msgs/msg/MultiArrayLayout",
        "std_msgs/msg/MultiArrayDimension"))
    ser = ts.serialize_cdr
    ns = namespace.rstrip("/")
    topics = {rel: f"{ns}/{rel}" for rel in TWIN_TOPICS}
    writer = BagWriter(path, storage=storage, flush_period_s=1e9, custom_data={
        "fish_twin.fish_params": yaml.safe_dump(params_to_mapping(params), sort_keys=False),
        "fish_twin.aes_stiffness": repr(float(aes_stiffness)), "fish_twin.namespace": namespace or "/",
        "fish_twin.source": "fish-twin simulate --bag"})
    for rel, topic in topics.items():
        if rel != "tuner/optimal_aes_stiffness":
            writer.add_topic(topic, TWIN_TOPICS[rel])
    omega = 2.0 * math.pi * frequency_hz
    t0_ns = math.floor(time.time() if start_time_s is None else start_time_s) * 1_000_000_000
    n = round(duration_s * rate_hz)
    integ = TailIntegrator(params, pes_stiffness)
    motor = MotorFromTail(params)
    window = PowerWindow(window_cycles, aes_stiffness=aes_stiffness, pes_stiffness=pes_stiffness)
    a_ecc = params.transmission.eccentric_ratio
    empty = np.zeros(0)
    windows = 0
    from fish_twin.model.power_window import POWER_STATS_FIELDS

    label = ",".join(POWER_STATS_FIELDS)
    for k in range(1, n + 1):
        stamp_ns = t0_ns + round(k * 1e9 / rate_hz)
        t = (stamp_ns - t0_ns) * 1e-9
        phi = (omega * t) % (2.0 * math.pi)
        reel = reel_from_motor(phi, omega, a_ecc)
        stamp = time_t(sec=stamp_ns // 1_000_000_000, nanosec=stamp_ns % 1_000_000_000)
        header = header_t(stamp=stamp, frame_id="")
        writer.write(topics["reel/command"], stamp_ns, ser(joint_state(
            header=header, name=["motor", "reel"], position=np.array([phi, float(reel.angle)]),
            velocity=np.array([omega, float(reel.rate)]), effort=empty), joint_state.__msgtype__))
        sample = integ.push(Command(t, motor_angle=phi, motor_speed=omega))
        if sample is None:
            continue
        ld = sample.loads
        writer.write(topics["tail/joint_states"], stamp_ns, ser(joint_state(
            header=header, name=["aes", "pes"], position=np.array([float(ld.theta1), float(ld.theta_s)]),
            velocity=np.array([float(ld.theta1_rate), float(ld.theta_s_rate)]),
            effort=np.array([float(ld.joint_torque), pes_stiffness * float(ld.theta_s)])), joint_state.__msgtype__))
        writer.write(topics["tail/wrench"], stamp_ns, ser(wrench_t(
            header=header_t(stamp=stamp, frame_id="tail_base"),
            wrench=wrench_inner(force=vec(x=float(ld.force_x), y=float(ld.force_y), z=0.0),
                                torque=vec(x=0.0, y=0.0, z=float(ld.moment_z)))), wrench_t.__msgtype__))
        m = motor.sample(t, float(ld.theta1), float(ld.theta1_rate), float(ld.joint_torque), aes_stiffness)
        writer.write(topics["motor/state"], stamp_ns, ser(joint_state(
            header=header, name=["motor"], position=np.array([m.phase]), velocity=np.array([m.omega]),
            effort=np.array([m.torque])), joint_state.__msgtype__))
        writer.write(topics["motor/power"], stamp_ns, ser(f64(data=m.power), f64.__msgtype__))
        writer.write(topics["aes/energy"], stamp_ns, ser(f64(data=m.energy), f64.__msgtype__))
        stats = window.add(t, m.phase, m.a, m.b, m.power, m.omega)
        if stats is not None:
            values = stats.to_list()
            values[POWER_STATS_FIELDS.index("window_start_s")] += t0_ns * 1e-9
            writer.write(topics["motor/power_stats"], stamp_ns, ser(f64_array(
                layout=layout_t(dim=[dim_t(label=label, size=len(values), stride=len(values))], data_offset=0),
                data=np.array(values)), f64_array.__msgtype__))
            windows += 1
    writer.close()
    return SimulatedBag(path=Path(path), messages=writer.written, commands=n, windows=windows,
                        seconds_simulated=n / rate_hz, seconds_wall=time.perf_counter() - t_wall)
