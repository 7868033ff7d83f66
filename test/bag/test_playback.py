"""What bag_player plays, and when (fish_twin.bag.playback, ROS-free): topics, span, order, stamps, pacing."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime

from fish_twin.bag.errors import BagError
from fish_twin.bag.playback import Pacer, PlayPlan, default_topics, parse_topics, shift_stamp
from fish_twin.bag.writer import BagWriter, typestore

T0_NS = 1_700_000_000 * 10**9


def _qos(durability: QosDurability) -> Qos:
    zero = QosTime(0, 0)
    return Qos(history=QosHistory.KEEP_LAST, depth=1, reliability=QosReliability.RELIABLE, durability=durability,
               deadline=zero, lifespan=zero, liveliness=QosLiveliness.AUTOMATIC, liveliness_lease_duration=zero,
               avoid_ros_namespace_conventions=False)


def _joint_state(ns: int, value: float) -> bytes:
    ts = typestore()
    js, header, time_ = (ts.types[n] for n in ("sensor_msgs/msg/JointState", "std_msgs/msg/Header",
                                               "builtin_interfaces/msg/Time"))
    msg = js(header=header(stamp=time_(sec=ns // 10**9, nanosec=ns % 10**9), frame_id=""), name=["motor"],
             position=np.array([value]), velocity=np.array([1.0]), effort=np.array([], dtype=float))
    return bytes(ts.serialize_cdr(msg, msg.__msgtype__))


def _float64(value: float) -> bytes:
    ts = typestore()
    msg = ts.types["std_msgs/msg/Float64"](data=value)
    return bytes(ts.serialize_cdr(msg, msg.__msgtype__))


@pytest.fixture
def bag(tmp_path: Path) -> Path:
    return write_small_bag(tmp_path / "bag")


def write_small_bag(path: Path) -> Path:
    """2 s of commands at 100 Hz (stamps 0.5 s behind their log time, every 10th repeated) and a
    measured power at 50 Hz in /fish, an unrelated topic, and a latched one."""
    writer = BagWriter(path)
    writer.add_topic("/fish/reel/command", "sensor_msgs/msg/JointState")
    writer.add_topic("/fish/motor/power_measured", "std_msgs/msg/Float64")
    writer.add_topic("/other/chatter", "std_msgs/msg/Float64")
    writer.add_topic("/fish/motor/power_stats", "std_msgs/msg/Float64MultiArray",
                     [_qos(QosDurability.TRANSIENT_LOCAL)])
    events = []
    for k in range(200):
        log = T0_NS + k * 10_000_000
        events.append((log, "/fish/reel/command", _joint_state(log - 500_000_000, 0.01 * k)))
        if k % 10 == 0:
            events.append((log + 1000, "/fish/reel/command", _joint_state(log - 500_000_000, 0.01 * k)))
        if k % 2 == 0:
            events.append((log + 5_000_000, "/fish/motor/power_measured", _float64(float(k))))
            events.append((log + 5_000_000, "/other/chatter", _float64(-1.0)))
    for log, topic, data in sorted(events):
        writer.write(topic, log, data)
    writer.close()
    return path


def test_default_plan_is_the_commands_and_measured_power_to_relative_names(bag: Path) -> None:
    plan = PlayPlan(bag)
    try:
        by_source = {t.source: t for t in plan.topics}
        assert set(by_source) == {"/fish/reel/command", "/fish/motor/power_measured"}
        assert by_source["/fish/reel/command"].target == "reel/command"
        assert by_source["/fish/motor/power_measured"].target == "motor/power_measured"
        assert by_source["/fish/reel/command"].messages == 220            # repeats are played as recorded
        assert by_source["/fish/reel/command"].stamped and not by_source["/fish/motor/power_measured"].stamped
        assert plan.messages_total == 320
        assert plan.span_s == pytest.approx(1.99, abs=1e-6)          # first to last log time
        offsets = [o for o, _, _ in plan.messages()]
        assert len(offsets) == 320 and offsets[0] == 0 and offsets == sorted(offsets)
    finally:
        plan.close()


def test_messages_are_the_recorded_bytes_at_their_log_times(bag: Path) -> None:
    plan = PlayPlan(bag, "/fish/reel/command")
    try:
        got = list(plan.messages())
    finally:
        plan.close()
    assert plan.topics[0].target == "/fish/reel/command"                   # no DST: as recorded
    first = [(o, raw) for o, _, raw in got if o % 10_000_000 == 0]
    assert len(first) == 200
    for k, (offset, raw) in enumerate(first):
        assert offset == k * 10_000_000
        assert raw == _joint_state(T0_NS + offset - 500_000_000, 0.01 * k)


def test_span_by_start_offset_and_duration(bag: Path) -> None:
    plan = PlayPlan(bag, "/fish/reel/command:=cmd", start_offset_s=0.5, duration_s=1.0)
    try:
        offsets = [o for o, _, _ in plan.messages()]
        assert plan.topics[0].messages == len(offsets)
    finally:
        plan.close()
    # log times 0.5 … 1.5 s: 101 commands and the repeats of 0.5, 0.6, …, 1.4 s (10)
    assert len(offsets) == 111 and offsets[0] == 0 and offsets[-1] == 1_000_000_000
    assert plan.topics[0].target == "cmd"


def test_a_latched_topic_is_played_latched(bag: Path) -> None:
    plan = PlayPlan(bag, "/fish/motor/power_stats,/other/chatter:=/x")
    try:
        latched = {t.source: t.transient_local for t in plan.topics}
    finally:
        plan.close()
    assert latched == {"/fish/motor/power_stats": True, "/other/chatter": False}


@pytest.mark.parametrize(("topics", "kw", "match"), [
    ("/nope", {}, "no topic /nope"),
    ("/fish/reel/command:=x,/other/chatter:=x", {}, "two topics would be published on one"),
    ("", {"start_offset_s": 5.0}, "past the recording"),
    ("/a:=", {}, "expected SRC or SRC:=DST"),
    ("/fish/reel/command,fish/reel/command", {}, "named twice"),
    ("", {"duration_s": -1.0}, "must be ≥ 0"),
])
def test_bad_plans_say_why(bag: Path, topics: str, kw: dict, match: str) -> None:
    with pytest.raises((BagError, ValueError), match=match):
        PlayPlan(bag, topics, **kw)


def test_no_bag_and_no_commands_say_why(tmp_path: Path) -> None:
    with pytest.raises(BagError, match="does not exist"):
        PlayPlan(tmp_path / "missing")
    path = tmp_path / "chatter"
    writer = BagWriter(path)
    writer.add_topic("/chatter", "std_msgs/msg/Float64")
    writer.write("/chatter", T0_NS, _float64(1.0))
    writer.close()
    with pytest.raises(BagError, match=r"nothing to play.*/chatter \(std_msgs/msg/Float64\)"):
        PlayPlan(path)


def test_default_topics_refuses_two_namespaces_of_commands() -> None:
    types = {"/a/reel/command": "sensor_msgs/msg/JointState", "/b/reel/command": "sensor_msgs/msg/JointState"}
    with pytest.raises(BagError, match="several namespaces"):
        default_topics(types)
    assert default_topics({"/reel/command": "x", "/motor/state_measured": "y"}) == [
        ("/reel/command", "reel/command"), ("/motor/state_measured", "motor/state_measured")]


def test_parse_topics() -> None:
    assert parse_topics(" ctrl/cmd:=reel/command , /driver/js ") == [("/ctrl/cmd", "reel/command"),
                                                                     ("/driver/js", None)]
    for bad in ("a b", ":=x", "a:=b c"):
        with pytest.raises(ValueError):
            parse_topics(bad)


@pytest.mark.parametrize("shift_ns", [0, 1, 999_999_999, 10**9, -400_000_001, 37 * 10**9 + 123])
def test_shift_stamp_moves_only_the_stamp(shift_ns: int) -> None:
    stamp = T0_NS + 600_000_000
    moved = shift_stamp(_joint_state(stamp, 0.25), shift_ns)
    assert moved == _joint_state(stamp + shift_ns, 0.25)
    ts = typestore()
    msg = ts.deserialize_cdr(moved, "sensor_msgs/msg/JointState")
    assert msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec == stamp + shift_ns
    assert list(msg.position) == [0.25]


def test_shift_stamp_refuses_what_it_cannot_move() -> None:
    with pytest.raises(ValueError, match="before the epoch"):
        shift_stamp(_joint_state(5, 0.0), -6)
    with pytest.raises(ValueError, match="bytes"):
        shift_stamp(b"\x00\x01\x00\x00", 1)


def test_pacer_timing_pause_and_rate() -> None:
    pacer = Pacer(2.0, origin_s=100.0)
    assert pacer.due_s(1_000_000_000) == pytest.approx(100.5)         # 1 recorded second at ×2
    assert pacer.position_ns(100.25) == 500_000_000
    assert pacer.pause(100.25) and not pacer.pause(100.3)
    assert pacer.paused and math.isinf(pacer.due_s(600_000_000))
    assert pacer.position_ns(105.0) == 500_000_000                     # held while paused
    assert pacer.resume(110.25) and not pacer.resume(110.3)
    assert pacer.due_s(1_000_000_000) == pytest.approx(110.5)         # continues where it paused
    pacer.set_rate(0.5, 110.5)                                          # at recorded 1.0 s
    assert pacer.position_ns(110.5) == 1_000_000_000
    assert pacer.due_s(2_000_000_000) == pytest.approx(112.5)         # 1 more recorded second at ×0.5
    with pytest.raises(ValueError):
        Pacer(0.0, 0.0)
    with pytest.raises(ValueError):
        pacer.set_rate(float("nan"), 0.0)
