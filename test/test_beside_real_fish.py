"""Beside a real fish: an external controller drives the graph (no commander), the tuner works
from the "real" motor's measured power, and a stopped command stream holds and resumes."""

from __future__ import annotations

import math
import time
from pathlib import Path

import pytest
from rclpy.node import Node
from sensor_msgs.msg import JointState

from fish_twin.bag.measured import analyze_measured_bag
from fish_twin.client import TwinClient
from fish_twin.live.command import Command
from fish_twin.live.motor_from_tail import MotorFromTail
from fish_twin.live.power_window import PowerSource
from fish_twin.live.tail_integrator import TailIntegrator
from fish_twin.model.analysis import tune
from fish_twin.model.kinematics import reel_from_motor
from fish_twin.model.params import FishParams
from fish_twin.nodes.qos import reliable_qos

from .graph_process import running_graph
from .ros_helpers import pace, private_domain, ros_context, spin_until

pytestmark = [pytest.mark.ros, pytest.mark.timeout(180)]
F_HZ = 6.0
OMEGA = 2 * math.pi * F_HZ


def real_fish(params: FishParams) -> FishParams:
    """Another fish: more fin drag, a heavier fin (same transmission and spines)."""
    return params.replace(**{"fin_link.normal_drag_area": params.fin_link.normal_drag_area * 1.6,
                             "fin_link.mass": params.fin_link.mass * 1.3})


def drive(pubs: dict, seconds: float, start_ns: int, fish: FishParams, integ: TailIntegrator,
          motor: MotorFromTail, k1: float, origin_ns: int) -> int:
    """Publish commands (and the real motor's measured state) at 1 kHz, in real time."""
    t0 = time.monotonic()
    n = int(seconds * 1000)
    for k in range(n):
        pace(t0 + k * 1e-3)
        stamp = start_ns + k * 1_000_000
        t = (stamp - origin_ns) * 1e-9
        phi = (OMEGA * t) % (2 * math.pi)
        reel = reel_from_motor(phi, OMEGA, fish.transmission.eccentric_ratio)
        cmd = JointState(name=["motor", "reel"], position=[phi, float(reel.angle)],
                         velocity=[OMEGA, float(reel.rate)])
        cmd.header.stamp.sec, cmd.header.stamp.nanosec = divmod(stamp, 10**9)
        pubs["cmd"].publish(cmd)
        sample = integ.push(Command(t, motor_angle=phi, motor_speed=OMEGA))
        ld = sample.loads
        m = motor.sample(t, float(ld.theta1), float(ld.theta1_rate), float(ld.joint_torque), k1)
        meas = JointState(name=["motor"], position=[m.phase], velocity=[m.omega], effort=[m.torque])
        meas.header.stamp = cmd.header.stamp
        pubs["meas"].publish(meas)
    return start_ns + n * 1_000_000


def test_tuner_recovers_the_real_fish_from_measured_power(params: FishParams, monkeypatch, tmp_path: Path) -> None:
    domain = private_domain()
    monkeypatch.setenv("ROS_DOMAIN_ID", str(domain))
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    fish = real_fish(params)
    k2, k1 = params.pes_stiffness, params.aes_stiffness
    bag = tmp_path / "bag"
    with running_graph(domain, "--no-commander", "--record", str(bag), "--param", "motor_power:power_source:=measured",
                       "--param", "stiffness_tuner:source:=measured",
                       "--param", "tail_dynamics:command_timeout_s:=1.0") as graph:
        assert graph.wait_for_line(r"all nodes ready", 60), graph.output()
        with ros_context(domain) as (context, executor, _):
            node = Node("real_fish_controller", context=context)
            executor.add_node(node)
            pubs = {"cmd": node.create_publisher(JointState, "/fish/reel/command", reliable_qos()),
                    "meas": node.create_publisher(JointState, "/fish/motor/state_measured", reliable_qos())}
            assert spin_until(executor, lambda: all(p.get_subscription_count() > 0 for p in pubs.values()), 30)
            start = (time.time_ns() // 10**9) * 10**9
            end = drive(pubs, 5.0, start, fish, TailIntegrator(fish, k2), MotorFromTail(fish), k1, start)
            with TwinClient() as twin:
                stats = twin.wait_for_stats(count=1, timeout_s=20)
                assert stats.power_source is PowerSource.MEASURED
                report = twin.tune()
                assert report["power_source"] == "measured"
                # Hold: the stream stops for longer than command_timeout_s (1 s) ...
                assert twin.spin_until(lambda: any(v.get("holding") == "True"
                                                   for _, _, v in twin.node_status("tail_dynamics")), 10)
                held = [lvl for _, lvl, v in twin.node_status("tail_dynamics") if v.get("holding") == "True"]
                assert held and max(held) >= 1                  # reported as WARN
                accepted = int(twin.node_status("tail_dynamics")[-1][2]["commands_accepted"])
            # ... and resumes cleanly from the next command (restarted from rest), reporting OK again.
            with TwinClient() as twin:
                twin.spin_until(lambda: False, 0.5)           # subscribed to /diagnostics before resuming
                drive(pubs, 2.0, end + 3 * 10**9, fish, TailIntegrator(fish, k2), MotorFromTail(fish), k1, start)

                def resumed() -> bool:
                    return any(int(v["commands_accepted"]) > accepted and v["holding"] == "False"
                               for _, _, v in twin.node_status("tail_dynamics"))
                assert twin.spin_until(resumed, 15)
    real = tune(fish, F_HZ, k2).aes_stiffness_optimal
    own = tune(params, F_HZ, k2).aes_stiffness_optimal
    assert abs(own / real - 1) > 0.05                  # the twin's own parameters give another answer
    assert report["aes_stiffness_optimal"] == pytest.approx(real, rel=0.02)
    # The recording beside the fish holds its commands and measured power: analysed offline, the same answer.
    offline = analyze_measured_bag(bag).summary
    print(f"κ1*: live {report['aes_stiffness_optimal']:.4f}, from the bag {offline['aes_stiffness_optimal']:.4f}, "
          f"the real fish {real:.4f}; {offline['windows']} windows, {offline['stream_restarts']} restart")
    assert offline["measured_topic"] == "/fish/motor/state_measured" and offline["stream_restarts"] == 1
    assert offline["aes_stiffness_optimal"] == pytest.approx(real, rel=0.02)
