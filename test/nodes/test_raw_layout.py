"""Packed CDR publishing (nodes/raw_layout.py): the bytes are rclpy's message, padding zeroed, bad shapes refused."""

from __future__ import annotations

import math
import random
from typing import Any

import pytest
from geometry_msgs.msg import WrenchStamped
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from fish_twin.bag.writer import typestore
from fish_twin.nodes.messages import COMMAND_JOINTS, command_from_joint_state
from fish_twin.nodes.raw_layout import JointStateDecoder, JointStateView, RawLayout, joint_state_layout, wrench_layout
from fish_twin.nodes.stamps import StampOrigin

pytestmark = pytest.mark.ros


@pytest.mark.parametrize("names", [("motor",), ("aes", "pes"), ("a", "bb", "ccc"), ("a_long_joint_name", "x")])
@pytest.mark.parametrize("frame_id", ["", "tail_base", "f"])
def test_packed_joint_state_is_the_message(names: tuple[str, ...], frame_id: str) -> None:
    layout = joint_state_layout(names, frame_id)
    rng = random.Random(len(names) + len(frame_id))
    n = len(names)
    for _ in range(20):
        sec, nanosec = rng.randrange(2**31), rng.randrange(10**9)
        values = [rng.choice([rng.uniform(-1e6, 1e6), 0.0, -0.0, math.pi, 1e-300]) for _ in range(3 * n)]
        got = deserialize_message(layout.pack(sec, nanosec, *values), JointState)
        want = JointState(name=list(names), position=values[:n], velocity=values[n:2 * n], effort=values[2 * n:])
        want.header.stamp.sec, want.header.stamp.nanosec = sec, nanosec
        want.header.frame_id = frame_id
        assert got == want
        _assert_strict_readers_take(layout.pack(sec, nanosec, *values), "sensor_msgs/msg/JointState")


def _assert_strict_readers_take(data: bytes, msgtype: str) -> None:
    """As long as a publish of the message puts on the wire: rosbags reads it and writes it so."""
    store = typestore()
    msg = store.deserialize_cdr(data, msgtype)         # refuses 4 bytes or more past the end
    assert len(data) == len(store.serialize_cdr(msg, msgtype))


@pytest.mark.parametrize("arrays", [("position", "velocity"), ("position",), ("position", "velocity", "effort")])
@pytest.mark.parametrize("names", [("motor", "reel"), ("motor",), ("reel",)])
def test_a_command_with_empty_arrays_ends_where_its_last_field_does(names: tuple[str, ...],
                                                                   arrays: tuple[str, ...]) -> None:
    # reel_commander's shapes: rclpy's serialize_message pads them up to 8 bytes further (100 bytes
    # for both joints, the wire's 96), and a bag of them failed rosbags' "CDR message size mismatch".
    layout = joint_state_layout(names, "", arrays)
    values = [0.25 * k for k in range(len(names) * len(arrays))]
    data = layout.pack(5, 7, *values)
    _assert_strict_readers_take(data, "sensor_msgs/msg/JointState")
    assert len(data) <= len(serialize_message(deserialize_message(data, JointState)))
    assert layout.unpack(data) == (5, 7, *values)
    assert layout.unpack(serialize_message(deserialize_message(data, JointState))) == (5, 7, *values)


def test_equal_values_give_equal_bytes_and_padding_is_zero() -> None:
    a, b = joint_state_layout(("aes", "pes")), joint_state_layout(("aes", "pes"))
    values = (3, 5, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6)
    assert a.pack(*values) == b.pack(*values)
    data = a.pack(*values)
    # Every non-zero byte is read (a value, a length, a name): flipping it changes the message,
    # so no uninitialised padding (rclpy's own serialization leaves some) reaches a bag.
    msg = deserialize_message(data, JointState)
    for i in range(4, len(data)):
        if data[i] == 0:
            continue
        trial = bytearray(data)
        trial[i] ^= 0x01
        try:
            changed = deserialize_message(bytes(trial), JointState) != msg
        except Exception:
            changed = True
        assert changed, i


def test_packed_wrench_is_the_message() -> None:
    layout = wrench_layout("tail_base")
    got = deserialize_message(layout.pack(7, 9, 1.5, -2.5, 0.0, 0.0, 0.0, 3.25), WrenchStamped)
    assert (got.header.stamp.sec, got.header.stamp.nanosec, got.header.frame_id) == (7, 9, "tail_base")
    assert (got.wrench.force.x, got.wrench.force.y, got.wrench.force.z) == (1.5, -2.5, 0.0)
    assert (got.wrench.torque.x, got.wrench.torque.y, got.wrench.torque.z) == (0.0, 0.0, 3.25)
    _assert_strict_readers_take(layout.pack(7, 9, 1.5, -2.5, 0.0, 0.0, 0.0, 3.25), "geometry_msgs/msg/WrenchStamped")


def test_a_scalar_message_and_values_in_any_field_order() -> None:
    layout = RawLayout(Float64, Float64(), [("data", "d")])
    assert deserialize_message(layout.pack(-4.5), Float64).data == -4.5
    _assert_strict_readers_take(layout.pack(-4.5), "std_msgs/msg/Float64")
    proto = JointState(name=["m"], position=[0.0], velocity=[0.0], effort=[0.0])
    reordered = RawLayout(JointState, proto, [("effort.0", "d"), ("header.stamp.nanosec", "I"), ("position.0", "d")])
    got = deserialize_message(reordered.pack(3.0, 11, 1.0), JointState)
    assert (got.effort[0], got.header.stamp.nanosec, got.position[0], got.velocity[0]) == (3.0, 11, 1.0, 0.0)


@pytest.mark.parametrize("fields", [
    [],                                          # nothing to pack
    [("data", "q")],                             # an unsupported code
    [("no_such_field", "d")],                    # not in the message
    [("position.3", "d")],                       # beyond the prototype's array
])
def test_shapes_that_cannot_be_packed_are_refused(fields: list[tuple[str, str]]) -> None:
    msg_type, proto = (Float64, Float64()) if fields and fields[0][0] != "position.3" else \
        (JointState, JointState(name=["m"], position=[0.0]))
    with pytest.raises(ValueError):
        RawLayout(msg_type, proto, fields)


def _fields(msg: object) -> tuple[object, ...]:
    m: Any = msg
    return (m.header.stamp.sec, m.header.stamp.nanosec, list(m.name), list(m.position), list(m.velocity),
            list(m.effort))


def test_the_decoder_reads_the_expected_shape_by_struct_and_any_other_as_a_message() -> None:
    decode = JointStateDecoder([(COMMAND_JOINTS, ("position", "velocity")), (("motor",), ("position", "velocity"))])
    rng = random.Random(3)
    for _ in range(50):
        msg = JointState(name=list(COMMAND_JOINTS), position=[rng.uniform(-7, 7) for _ in range(2)],
                         velocity=[rng.uniform(-90, 90) for _ in range(2)])
        msg.header.stamp.sec, msg.header.stamp.nanosec = rng.randrange(2**31), rng.randrange(10**9)
        # rclpy's own serialization (uninitialised padding) takes the fast path too.
        got = decode(serialize_message(msg))
        assert isinstance(got, JointStateView)
        assert _fields(got) == _fields(msg)
        origin_a, origin_b = StampOrigin(), StampOrigin()
        assert command_from_joint_state(got, origin_a) == command_from_joint_state(msg, origin_b)
    assert (decode.fast, decode.slow) == (50, 0)
    one_joint = JointState(name=["motor"], position=[1.0], velocity=[2.0])     # the second shape
    got = decode(serialize_message(one_joint))
    assert isinstance(got, JointStateView) and _fields(got) == _fields(one_joint)
    assert decode.fast == 51
    others = [JointState(name=["reel"], position=[1.0], velocity=[2.0]),                   # not expected
              JointState(name=["reel", "motor"], position=[1.0, 2.0], velocity=[3.0, 4.0]),   # other order
              JointState(name=list(COMMAND_JOINTS), position=[1.0, 2.0], velocity=[3.0, 4.0], effort=[0.0, 0.0]),
              JointState(name=list(COMMAND_JOINTS), position=[1.0, 2.0])]                  # no velocities
    framed = JointState(name=list(COMMAND_JOINTS), position=[1.0, 2.0], velocity=[3.0, 4.0])
    framed.header.frame_id = "controller"
    for msg in [*others, framed]:
        got = decode(serialize_message(msg))
        assert isinstance(got, JointState) and got == msg
    assert decode.slow == 5


def test_a_decoder_whose_shapes_cannot_be_packed_deserializes_everything(monkeypatch) -> None:
    from fish_twin.nodes import raw_layout

    def refuse(*_: object, **__: object) -> None:
        raise ValueError("test: no packing")
    monkeypatch.setattr(raw_layout, "joint_state_layout", refuse)
    decode = JointStateDecoder([(COMMAND_JOINTS, ("position", "velocity"))])
    msg = JointState(name=list(COMMAND_JOINTS), position=[1.0, 2.0], velocity=[3.0, 4.0])
    assert decode(serialize_message(msg)) == msg
    assert (decode.fast, decode.slow) == (0, 1)
