"""Sim mode's repeat filter (fish_twin.bag.repeats): each stamp of a chain topic recorded once."""

from __future__ import annotations

import pytest
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from fish_twin.bag.repeats import RepeatFilter, header_stamp_ns
from fish_twin.interfaces import set_stamp

pytestmark = pytest.mark.ros


def joint_state(stamp_ns: int) -> bytes:
    msg = JointState(name=["motor"], position=[0.1], velocity=[2.0], effort=[0.3])
    set_stamp(msg.header.stamp, stamp_ns)
    return bytes(serialize_message(msg))


def test_the_stamp_is_read_from_the_cdr_bytes() -> None:
    for stamp in (1, 999_999_999, 1_000_000_000, 7_123_456_789):
        assert header_stamp_ns(joint_state(stamp)) == stamp
    assert header_stamp_ns(b"\x00\x01\x00") is None


def test_a_respawned_publisher_repeating_a_burst_is_recorded_once() -> None:
    filt = RepeatFilter(["/fish/motor/state"])
    published = [k * 1_000_000 for k in range(1, 51)]
    replayed = published + [k * 1_000_000 for k in range(41, 81)]     # 41–50 published twice
    kept = [s for s in replayed if filt.keep("/fish/motor/state", joint_state(s))[0]]
    assert kept == [k * 1_000_000 for k in range(1, 81)]
    assert filt.dropped == 10


def test_other_topics_and_short_messages_are_kept() -> None:
    filt = RepeatFilter(["/fish/motor/state"])
    power = bytes(serialize_message(Float64(data=1.5)))
    assert all(filt.keep("/fish/motor/power", power)[0] for _ in range(3))
    assert filt.keep("/fish/motor/state", b"\x00\x01")[0]
    assert filt.dropped == 0
