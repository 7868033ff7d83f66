"""bag_recorder as its own process: every published message recorded (two readers agree),
bounded loss after SIGKILL with recovery, and a live-graph bag that reproduces the tuner."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rclpy.duration import Duration
from rclpy.node import Node
from rosbags.highlevel import AnyReader
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from fish_twin.bag.recover import recover_bag
from fish_twin.cli.main import main as cli_main
from fish_twin.client import TwinClient
from fish_twin.model.analysis import cycle_metrics
from fish_twin.model.params import load_params
from fish_twin.model.steady_state import periodic_steady_state
from fish_twin.nodes.qos import reliable_qos
from fish_twin.runtime.discovery import use_fast_discovery

from ..graph_process import running_graph
from ..ros_helpers import pace, private_domain, ros_context, spin_until

pytestmark = [pytest.mark.ros, pytest.mark.timeout(180)]


def start_recorder(bag: Path, domain: int) -> subprocess.Popen[str]:
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               PYTHONUNBUFFERED="1")
    use_fast_discovery(env)
    return subprocess.Popen([sys.executable, "-m", "fish_twin.nodes.bag_recorder", "--ros-args", "-r",
                             "__ns:=/fish", "-p", f"output_dir:={bag}"], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)


def publish(seconds: float, domain: int, kill_after_s: float | None = None,
            recorder: subprocess.Popen[str] | None = None) -> tuple[dict[str, int], int]:
    """1 kHz JointState plus wrench/power at 100 Hz and diagnostics at 10 Hz; returns counts
    (and how many commands were published before the kill)."""
    counts = {"/fish/reel/command": 0, "/fish/tail/wrench": 0, "/fish/motor/power": 0, "/diagnostics": 0}
    before_kill = -1
    with ros_context(domain) as (context, executor, _):
        node = Node("publisher", context=context)
        executor.add_node(node)
        pubs = {"/fish/reel/command": node.create_publisher(JointState, "/fish/reel/command", reliable_qos()),
                "/fish/tail/wrench": node.create_publisher(WrenchStamped, "/fish/tail/wrench", reliable_qos()),
                "/fish/motor/power": node.create_publisher(Float64, "/fish/motor/power", reliable_qos()),
                "/diagnostics": node.create_publisher(DiagnosticArray, "/diagnostics", 50)}
        assert spin_until(executor, lambda: all(p.get_subscription_count() > 0 for p in pubs.values()), 30)
        t0 = time.monotonic()
        for k in range(int(seconds * 1000)):
            pace(t0 + k * 1e-3)
            stamp = 1_700_000_000 * 10**9 + k * 1_000_000
            js = JointState(name=["motor"], position=[k * 1e-3], velocity=[float(k)])
            js.header.stamp.sec, js.header.stamp.nanosec = divmod(stamp, 10**9)
            pubs["/fish/reel/command"].publish(js)
            counts["/fish/reel/command"] += 1
            if k % 10 == 0:
                w = WrenchStamped()
                w.header.stamp = js.header.stamp
                w.wrench.force.x = -k * 1e-3
                pubs["/fish/tail/wrench"].publish(w)
                pubs["/fish/motor/power"].publish(Float64(data=k * 0.5))
                counts["/fish/tail/wrench"] += 1
                counts["/fish/motor/power"] += 1
            if k % 100 == 0:
                pubs["/diagnostics"].publish(DiagnosticArray())
                counts["/diagnostics"] += 1
            if kill_after_s is not None and recorder is not None and k == int(kill_after_s * 1000):
                recorder.send_signal(signal.SIGKILL)
                before_kill = k
        if kill_after_s is None:
            # Every message in the recorder's readers before it is stopped (it writes what they hold at
            # the stop); a lost one comes again at a heartbeat, later on a loaded host: a fixed wait could cut it off.
            for topic, pub in pubs.items():
                assert pub.wait_for_all_acked(Duration(seconds=30)), f"{topic}: not acknowledged in 30 s"
    return counts, before_kill


def test_records_every_message(tmp_path: Path) -> None:
    domain, bag = private_domain(), tmp_path / "bag"
    recorder = start_recorder(bag, domain)
    try:
        counts, _ = publish(10.0, domain)
    finally:
        recorder.send_signal(signal.SIGINT)
        out, _ = recorder.communicate(timeout=20)
    assert recorder.returncode == 0, out
    with AnyReader([bag]) as reader:
        got = {c.topic: c.msgcount for c in reader.connections}
        # /diagnostics also holds the recorder's own reports: count ours (empty status lists).
        got["/diagnostics"] = sum(1 for c, _, raw in reader.messages() if c.topic == "/diagnostics"
                                  and not reader.deserialize(raw, c.msgtype).status)
        commands = [(t, reader.deserialize(raw, c.msgtype)) for c, t, raw in reader.messages()
                    if c.topic == "/fish/reel/command"]
    for topic, n in counts.items():
        assert got[topic] == n, (topic, got[topic], n)
    for k, (_, msg) in enumerate(commands):
        assert msg.position[0] == k * 1e-3 and msg.velocity[0] == float(k)
        assert msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec == 1_700_000_000 * 10**9 + k * 1_000_000
    (mcap_file,) = bag.glob("*.mcap")
    with mcap_file.open("rb") as fh:
        decoded = [m for m in make_reader(fh, decoder_factories=[DecoderFactory()]).iter_decoded_messages()
                   if m.channel.topic == "/fish/reel/command"]
    assert len(decoded) == counts["/fish/reel/command"]
    assert decoded[4321].decoded_message.position[0] == pytest.approx(4.321)


def test_sigkill_loses_at_most_a_second_and_recovers(tmp_path: Path) -> None:
    domain, bag = private_domain(), tmp_path / "bag"
    recorder = start_recorder(bag, domain)
    try:
        _, before_kill = publish(7.0, domain, kill_after_s=5.0, recorder=recorder)
    finally:
        if recorder.poll() is None:
            recorder.kill()
        recorder.communicate(timeout=20)
    assert recorder.returncode == -signal.SIGKILL
    summary = recover_bag(bag)
    recovered = summary["counts"]["/fish/reel/command"]
    # ≤ 1 s of received data unflushed, plus what was still queued for the recorder (≤ 0.5 s)
    assert before_kill - 1500 <= recovered <= before_kill + 1
    with AnyReader([Path(summary["recovered"])]) as reader:
        assert sum(c.msgcount for c in reader.connections if c.topic == "/fish/reel/command") == recovered


def test_live_bag_analysis_reproduces_the_tuner(tmp_path: Path, monkeypatch, capsys) -> None:
    domain, bag = private_domain(), tmp_path / "live"
    monkeypatch.setenv("ROS_DOMAIN_ID", str(domain))
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    with running_graph(domain, "--record", str(bag)) as graph, TwinClient() as twin:
        twin.wait_until_ready(60)
        twin.wait_for_stats(count=3, timeout_s=60)
        live = twin.tune()["aes_stiffness_optimal"]
        twin.wait_for_stats(count=3, timeout_s=60)     # the recorder, started with the graph, records on
        # The client leaves before the graph stops: destroying its publishers while the stopping nodes'
        # departures are being processed can deadlock Fast DDS 2.14 (eProsima/Fast-DDS#6502; docs/robustness.md).
        twin.close()
        code = graph.stop()
    assert code == 0, graph.output()
    capsys.readouterr()
    assert cli_main(["analyze", str(bag), "--skip-s", "0.5"]) == 0
    summary = yaml.safe_load(capsys.readouterr().out)
    assert summary["aes_stiffness_optimal"] == pytest.approx(live, rel=0.01)
    # Mean thrust over the analysed whole cycles: the model's steady value, up to what is left of
    # the start-up transient in the first windows.
    params = load_params()
    steady = cycle_metrics(periodic_steady_state(params, 6.0, params.pes_stiffness), params.aes_stiffness)
    print("thrust over the windows", summary["thrust_mean"], "steady", float(steady.thrust_mean[0]))
    assert summary["thrust_mean"] == pytest.approx(float(steady.thrust_mean[0]), rel=0.3)
    # Every message of every topic reads in rosbags, which refuses bytes past a message's end
    # (reel_commander's packed commands had 4 too many: "CDR message size mismatch").
    with AnyReader([bag]) as reader:
        counts: dict[str, int] = {}
        for c, _, raw in reader.messages():
            reader.deserialize(raw, c.msgtype)
            counts[c.topic] = counts.get(c.topic, 0) + 1
    assert counts.get("/fish/reel/command", 0) > 1000 and counts.get("/fish/tail/joint_states", 0) > 1000, counts
