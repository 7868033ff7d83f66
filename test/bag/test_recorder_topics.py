"""bag_recorder told to record some topics only (``twin_topics`` off): ready at once, and never taken
for deaf because of the twin topics it does not record."""

from __future__ import annotations

import time
from pathlib import Path

import pytest
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosbags.highlevel import AnyReader
from sensor_msgs.msg import JointState

from fish_twin.nodes.bag_recorder import BagRecorder
from fish_twin.nodes.qos import reliable_qos

from ..graph_process import running_graph
from ..ros_helpers import pace, private_domain, ros_context, spin_until

pytestmark = [pytest.mark.ros, pytest.mark.timeout(60)]


@pytest.mark.parametrize("named", [("topics", "reel/command"), ("topic_regex", "/reel/comm")])
def test_a_recorder_of_the_commands_alone_is_ready_and_records_past_its_deaf_timeout(
        tmp_path: Path, named: tuple[str, str]) -> None:
    # Before: it awaited the chain topics the launcher names (tail/joint_states, …), which it never
    # subscribes to, and its watchdog took tail/joint_states (published, never recorded) beside
    # growing commands for a transport left deaf: it stopped after deaf_timeout_s.
    bag = tmp_path / "bag"
    with ros_context() as (context, executor, _):
        recorder = BagRecorder(context=context, namespace="/fish", parameter_overrides=[
            Parameter("output_dir", value=str(bag)), Parameter("twin_topics", value=False),
            Parameter(named[0], value=named[1]), Parameter("discovery_period_s", value=0.1),
            Parameter("deaf_timeout_s", value=1.0),
            Parameter("await_publishers", value="/fish/tail/joint_states,/fish/motor/state")])
        source = Node("source", context=context, namespace="/fish")
        commands = source.create_publisher(JointState, "reel/command", reliable_qos())
        source.create_publisher(JointState, "tail/joint_states", reliable_qos())   # published, not recorded
        executor.add_node(recorder)
        executor.add_node(source)
        assert recorder.awaiting() == []
        assert spin_until(executor, lambda: commands.get_subscription_count() > 0, 30)
        n, rate = 600, 200.0
        start = time.monotonic()
        for k in range(n):                 # 3 s, three times the deaf timeout
            pace(start + k / rate)
            commands.publish(JointState(name=["motor"], position=[float(k)], velocity=[0.0]))
            executor.spin_once(timeout_sec=0.0)
        assert spin_until(executor, lambda: recorder.writer.counts().get("/fish/reel/command", 0) == n, 10)
        assert context.ok(), "the recorder stopped itself as deaf"
        recorder.on_shutdown()
        executor.remove_node(recorder)
        recorder.destroy_node()
    with AnyReader(sorted(p for p in tmp_path.iterdir() if p.name.startswith("bag"))) as reader:
        assert {c.topic for c in reader.connections} == {"/fish/reel/command"}
        values = [reader.deserialize(raw, c.msgtype).position[0] for c, _, raw in reader.messages()]
    assert values == [float(k) for k in range(n)]


def test_a_sim_mode_run_recording_the_commands_alone_records_every_one(tmp_path: Path) -> None:
    # Before: the launcher made the recorder a lockstep consumer, whose ack (motor/state, not
    # recorded) never came: the commander held the graph at its first command until stopped.
    # Its subscription, found by discovery 1 s in, also missed the first commands (286 of 2000).
    bag = tmp_path / "bag"
    with running_graph(private_domain(), "--sim", "--real-time-factor", "max", "--sim-duration", "2",
                       "--record", str(bag), "--param", "bag_recorder:twin_topics:=false",
                       "--param", "bag_recorder:topics:=reel/command") as graph:
        assert graph.proc.wait(60) == 0, graph.output()
    with AnyReader([bag]) as reader:
        assert {c.topic: c.msgcount for c in reader.connections} == {"/fish/reel/command": 2000}
