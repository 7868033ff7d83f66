"""Serialized messages of a fixed shape, packed with :mod:`struct` and published raw.

A node that publishes the same message shape at 1 kHz (tail_dynamics' ``tail/joint_states``
and wrench, motor_power's ``motor/state``) spends most of each publish converting the
Python message to its C form: rclpy's ``publish(bytes)`` skips that and hands the CDR bytes
to the middleware (``make bench-publish``: about half the CPU per JointState publish, and
``make bench-chain``: the sim graph's message chain ×2 faster).

:class:`RawLayout` learns a shape's serialized form from rclpy itself, not from a CDR
implementation of ours: it serializes a prototype with a distinct sentinel in every variable
field, finds each sentinel's bytes, and packs new values into those places with one
precompiled :class:`struct.Struct`. Padding (the bytes no field reads: flipping one leaves the
deserialized message unchanged) is zeroed, so equal values give equal bytes in every process,
and the message ends where a publish of it ends on the wire (``serialize_message`` adds 4 bytes
per empty array of doubles, which rosbags refuses).
The constructor checks the result round-trips through ``deserialize_message`` and raises
``ValueError`` otherwise (the caller then publishes messages as before). Variable-length
parts (names, frame_id, array lengths) are part of the shape and stay as in the prototype.
"""

from __future__ import annotations

import itertools
import os
import random
import struct
import sys
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from typing import Any, NamedTuple

from rclpy.serialization import deserialize_message, serialize_message

__all__ = ["JointStateDecoder", "JointStateView", "RawLayout", "joint_state_layout", "layout_or_none", "wrench_layout"]

_SIZES = {"i": 4, "I": 4, "d": 8}


def _set(msg: Any, path: str, value: Any) -> None:
    parts = path.split(".")
    if parts[-1].isdigit():
        owner = msg
        for part in parts[:-2]:
            owner = getattr(owner, part)
        values = list(getattr(owner, parts[-2]))
        values[int(parts[-1])] = value
        setattr(owner, parts[-2], values)
        return
    for part in parts[:-1]:
        msg = getattr(msg, part)
    setattr(msg, parts[-1], value)


def _sentinel(code: str, k: int) -> int | float:
    if code == "d":
        return 12345.678901 + 1.000003 * k          # distinct 8-byte patterns, none zero
    if code == "i":
        return 0x3B1D2C00 + 0x010203 * k
    return 0xC3B1D200 + 0x010203 * k


@contextmanager
def _quiet_stderr() -> Iterator[None]:
    sys.stderr.flush()
    saved = os.dup(2)
    try:
        with open(os.devnull, "wb") as null:
            os.dup2(null.fileno(), 2)
            yield
    finally:
        os.dup2(saved, 2)
        os.close(saved)


class RawLayout:
    """One message shape's CDR form, its ``fields`` packed by :meth:`pack`.

    ``fields``: ``(path, code)`` pairs such as ``("header.stamp.sec", "i")`` or
    ``("position.0", "d")``; codes ``i`` int32, ``I`` uint32, ``d`` float64.
    """

    def __init__(self, msg_type: Any, prototype: Any, fields: Sequence[tuple[str, str]]) -> None:
        self.msg_type = msg_type
        self.fields = tuple(fields)
        if not self.fields or any(code not in _SIZES for _, code in self.fields):
            raise ValueError(f"fields need codes in {sorted(_SIZES)}: {self.fields}")
        proto = deserialize_message(serialize_message(prototype), msg_type)      # a private copy
        sentinels = [_sentinel(code, k) for k, (_, code) in enumerate(self.fields)]
        try:
            for (path, _), value in zip(self.fields, sentinels, strict=True):
                _set(proto, path, value)
        except (AttributeError, IndexError, TypeError, AssertionError, ValueError) as exc:
            raise ValueError(f"cannot set the fields {self.fields} of {msg_type.__name__}: {exc}") from exc
        data = bytearray(serialize_message(proto))
        places: list[tuple[int, int]] = []                    # (offset, field index)
        for k, ((path, code), value) in enumerate(zip(self.fields, sentinels, strict=True)):
            pattern = struct.pack("<" + code, value)
            at = data.find(pattern)
            if at < 0 or data.find(pattern, at + 1) >= 0:
                raise ValueError(f"field {path!r} not found once in the serialized {msg_type.__name__}")
            places.append((at, k))
        places.sort()
        for (a, ka), (b, _) in itertools.pairwise(places):
            if a + _SIZES[self.fields[ka][1]] > b:
                raise ValueError("fields overlap in the serialized message")
        field_bytes = {i for at, k in places for i in range(at, at + _SIZES[self.fields[k][1]])}
        with _quiet_stderr():          # a changed length makes the C deserializer print to stderr
            padding = self._padding(data, proto, field_bytes)
        # serialize_message sizes an empty array of doubles as 8 bytes, not its 4-byte length; a
        # publish of the message puts only the bytes up to its last field (to 4) on the wire, and
        # strict readers refuse more (rosbags: "CDR message size mismatch"). reel_commander's
        # JointState, with no efforts, was 4 bytes too long.
        end = len(data)
        while end > 4 and end - 1 in padding:
            end -= 1
        end = -(-end // 4) * 4
        del data[end:]
        padding = {i for i in padding if i < end}
        # One struct over the whole message: constant bytes (encapsulation, lengths, names) as
        # "Ns" items, padding as "x" (zero when packed, ignored when unpacked), each field in place.
        fmt, consts, cursor = ["<"], list[Any](), 0
        self._slots: list[tuple[int, int]] = []        # (item index in the pack arguments, field)
        self._const_items: list[tuple[int, bytes]] = []   # (item index in the unpacked tuple, bytes)
        items = 0

        def constant(begin: int, end: int) -> None:
            nonlocal items
            i = begin
            while i < end:
                j = i
                while j < end and (j in padding) == (i in padding):
                    j += 1
                if i in padding:
                    fmt.append(f"{j - i}x")
                else:
                    fmt.append(f"{j - i}s")
                    consts.append(bytes(data[i:j]))
                    self._const_items.append((items, bytes(data[i:j])))
                    items += 1
                i = j

        self._field_items = [0] * len(self.fields)
        for at, k in places:
            constant(cursor, at)
            fmt.append(self.fields[k][1])
            self._slots.append((len(consts), k))
            consts.append(0)
            self._field_items[k] = items
            items += 1
            cursor = at + _SIZES[self.fields[k][1]]
        constant(cursor, len(data))
        self._struct = struct.Struct("".join(fmt))
        self._args: list[Any] = consts
        self.size = self._struct.size
        self._check(proto)

    def _padding(self, data: bytearray, proto: Any, fields: set[int]) -> set[int]:
        """The bytes no field reads: changing one leaves the deserialized message as it was."""
        padding = set()
        for i in range(len(data)):
            if i < 4 or i in fields:       # the encapsulation header is kept as rclpy wrote it
                continue
            trial = bytearray(data)
            trial[i] ^= 0x5A
            try:
                same = bool(deserialize_message(bytes(trial), self.msg_type) == proto)
            except Exception:      # the byte matters (a length, say)
                same = False
            if same:
                padding.add(i)
        return padding

    def _check(self, proto: Any) -> None:
        rng = random.Random(7)
        values: list[int | float] = []
        for _, code in self.fields:
            values.append(rng.uniform(-1e3, 1e3) if code == "d" else rng.randrange(0, 2**31 if code == "i" else 2**32))
        got = deserialize_message(self.pack(*values), self.msg_type)
        for (path, _), value in zip(self.fields, values, strict=True):
            _set(proto, path, value)
        if got != proto:
            raise ValueError(f"packed {self.msg_type.__name__} does not round-trip")

    def pack(self, *values: int | float) -> bytes:
        """The serialized message with ``values`` (in the order of ``fields``, in their units)."""
        args = self._args.copy()
        for slot, k in self._slots:
            args[slot] = values[k]
        return self._struct.pack(*args)

    def unpack(self, data: bytes) -> tuple[Any, ...] | None:
        """The fields' values of a serialized message of this shape, or None if ``data`` has another shape.

        Another shape (other names, array lengths, frame_id, encapsulation): the caller
        deserializes it as usual. Padding is not compared (other writers leave it uninitialised).
        """
        if len(data) < self.size:       # bytes past the end are ignored, as by any CDR reader:
            return None                 # serialize_message adds 4 per empty array of doubles
        items = self._struct.unpack_from(data)
        for i, const in self._const_items:
            if items[i] != const:
                return None
        return tuple(items[i] for i in self._field_items)


STAMP_FIELDS = (("header.stamp.sec", "i"), ("header.stamp.nanosec", "I"))


def joint_state_layout(names: Sequence[str], frame_id: str = "",
                       arrays: Sequence[str] = ("position", "velocity", "effort")) -> RawLayout:
    """sensor_msgs/JointState with ``names`` and ``arrays`` filled (the others empty).

    pack(sec, nanosec, then per array in ``arrays`` order one value per joint).
    """
    from sensor_msgs.msg import JointState
    n = len(names)
    proto = JointState(name=list(names), **{array: [0.0] * n for array in arrays})
    proto.header.frame_id = frame_id
    fields = [*STAMP_FIELDS, *((f"{array}.{i}", "d") for array in arrays for i in range(n))]
    return RawLayout(JointState, proto, fields)


class _Stamp:
    __slots__ = ("nanosec", "sec")

    def __init__(self, sec: int, nanosec: int) -> None:
        self.sec, self.nanosec = sec, nanosec


class _Header:
    __slots__ = ("frame_id", "stamp")

    def __init__(self, stamp: _Stamp, frame_id: str) -> None:
        self.stamp, self.frame_id = stamp, frame_id


class JointStateView:
    """A decoded JointState of a known shape: the message's attributes, read-only by convention."""

    __slots__ = ("effort", "header", "name", "position", "velocity")

    def __init__(self, header: _Header, name: list[str], position: list[float], velocity: list[float],
                 effort: list[float]) -> None:
        self.header, self.name = header, name
        self.position, self.velocity, self.effort = position, velocity, effort


class _Shape(NamedTuple):
    layout: RawLayout
    names: tuple[str, ...]
    slices: tuple[slice | None, ...]     # position, velocity, effort in the unpacked values


class JointStateDecoder:
    """Serialized JointState → a :class:`JointStateView` (one of the expected shapes: struct unpack) or the message.

    ``shapes``: ``(names, arrays)`` pairs, the joint names and the arrays filled (the others
    empty), tried in order. Any other shape (other joints, a frame_id, an effort array) is
    deserialized by rclpy as usual; both answer to the same attributes. A shape that cannot be
    packed on this middleware is left out (everything is then deserialized).
    """

    def __init__(self, shapes: Sequence[tuple[Sequence[str], Sequence[str]]]) -> None:
        from sensor_msgs.msg import JointState
        self._type = JointState
        self._shapes: list[_Shape] = []
        for names, arrays in shapes:
            try:
                layout = joint_state_layout(names, "", arrays)
            except ValueError:
                continue
            n, order = len(names), list(arrays)
            slices = tuple(slice(2 + order.index(a) * n, 2 + (order.index(a) + 1) * n) if a in order else None
                           for a in ("position", "velocity", "effort"))
            self._shapes.append(_Shape(layout, tuple(names), slices))
        self.fast = 0
        self.slow = 0

    def __call__(self, data: bytes) -> Any:
        """The message of ``data``: a view (an expected shape) or a deserialized JointState."""
        for shape in self._shapes:
            values = shape.layout.unpack(data)
            if values is not None:
                self.fast += 1
                arrays = [list(values[sl]) if sl is not None else [] for sl in shape.slices]
                return JointStateView(_Header(_Stamp(values[0], values[1]), ""), list(shape.names), *arrays)
        self.slow += 1
        return deserialize_message(data, self._type)


def wrench_layout(frame_id: str) -> RawLayout:
    """geometry_msgs/WrenchStamped: pack(sec, nanosec, force x, y, z [N], torque x, y, z [N m])."""
    from geometry_msgs.msg import WrenchStamped
    proto = WrenchStamped()
    proto.header.frame_id = frame_id
    fields = [*STAMP_FIELDS, *((f"wrench.{part}.{axis}", "d") for part in ("force", "torque") for axis in "xyz")]
    return RawLayout(WrenchStamped, proto, fields)


def layout_or_none(build: Callable[[], RawLayout], logger: Any) -> RawLayout | None:
    """``build()``, or None (with a warning: the node then publishes messages) if the shape cannot be packed."""
    try:
        return build()
    except ValueError as exc:
        logger.warning(f"raw publishing off, messages converted as usual: {exc}")
        return None
