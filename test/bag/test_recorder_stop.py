"""bag_recorder at a stop signal: what its subscriptions still hold is written before the bag closes.

In sim mode the graph stops as soon as the recorder has acked the last motor/state, while the same
burst's motor/power may still wait in its queue (a clean CI run lost 30 of 6000 that way)."""

from __future__ import annotations

from pathlib import Path

import pytest
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosbags.highlevel import AnyReader
from std_msgs.msg import Float64

from fish_twin.nodes.bag_recorder import BagRecorder
from fish_twin.nodes.qos import reliable_qos

from ..ros_helpers import ros_context, spin_until

pytestmark = [pytest.mark.ros, pytest.mark.timeout(60)]


def test_messages_still_queued_at_the_stop_are_in_the_bag(tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    with ros_context() as (context, executor, _):
        recorder = BagRecorder(context=context, namespace="/fish", parameter_overrides=[
            Parameter("output_dir", value=str(bag)), Parameter("twin_topics", value=False),
            Parameter("topics", value="motor/power")])
        source = Node("source", context=context, namespace="/fish")
        pub = source.create_publisher(Float64, "motor/power", reliable_qos())
        executor.add_node(recorder)
        executor.add_node(source)
        assert spin_until(executor, lambda: pub.get_subscription_count() > 0, 30)
        n = 250
        for k in range(n):                 # the same context: each lands in the recorder's queue at once
            pub.publish(Float64(data=float(k)))
        recorder.on_shutdown()             # as run_node does after a stop signal: no spin in between
        executor.remove_node(recorder)
        recorder.destroy_node()
    parts = sorted(p for p in tmp_path.iterdir() if p.name.startswith("bag"))
    with AnyReader(parts) as reader:
        values = [reader.deserialize(raw, c.msgtype).data for c, _, raw in reader.messages()
                  if c.topic == "/fish/motor/power"]
    assert values == [float(k) for k in range(n)]
