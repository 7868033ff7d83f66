"""What ``bag_player`` publishes, and when: a recorded bag's messages on a wall-clock schedule.

ROS-free (rosbags only): the node (:mod:`fish_twin.nodes.bag_player`) opens a :class:`PlayPlan`,
paces it with a :class:`Pacer` and publishes each message's raw CDR as recorded.

Which topics: by default every ``*/reel/command`` in the bag with its namespace's measured power
(``motor/state_measured``, ``motor/power_measured``): what a real controller and a real motor's
driver send the twin. They are published under relative names (``reel/command``, …), so they land
in the player's namespace whatever namespace they were recorded in. ``SRC[:=DST],…`` names other
topics: ``SRC`` as recorded, ``DST`` where to publish it (relative names resolve in the player's
namespace; by default ``SRC`` itself).

When: message k goes out at the wall time origin + (t_k − t_0)/rate, t_k its log (receive) time,
plus the time spent paused: the recording's own timing, gaps, bursts and repeats included. The
header stamps are the recorded ones unless ``restamp``: then every stamp moves by one constant, the
wall time of the first message less its recorded log time, so a stream keeps its jitter and its
clock offsets but reads as current.
"""

from __future__ import annotations

import math
import struct
from collections import Counter
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from fish_twin.bag.errors import BagError
from fish_twin.bag.reader import open_reader
from fish_twin.interfaces import MOTOR_POWER_MEASURED, MOTOR_STATE_MEASURED, NS_PER_S, REEL_COMMAND

__all__ = ["Pacer", "PlayPlan", "PlayTopic", "default_topics", "parse_topics", "shift_stamp"]

HEADER = "std_msgs/msg/Header"


@dataclass(frozen=True)
class PlayTopic:
    """One topic to play: where it was recorded, where it goes, its type, QoS and size."""

    source: str
    """The topic in the bag (absolute)."""
    target: str
    """Where it is published (relative names resolve in the player's namespace)."""
    type_name: str
    messages: int
    """Messages of it in the played span."""
    transient_local: bool
    """Every recorded publisher offered transient-local: so does the player (latched topics)."""
    stamped: bool
    """The message starts with a std_msgs/Header (its stamp can be moved: ``restamp``)."""


def parse_topics(text: str) -> list[tuple[str, str | None]]:
    """``"SRC[:=DST],…"`` → [(SRC, DST or None)]; SRC made absolute. Raises ValueError on a bad item."""
    out: list[tuple[str, str | None]] = []
    for item in (part.strip() for part in text.split(",")):
        if not item:
            continue
        source, sep, target = (s.strip() for s in item.partition(":="))
        if not source or (sep and not target) or any(c.isspace() for c in source + target):
            raise ValueError(f"topics item {item!r}: expected SRC or SRC:=DST (topic names, no spaces)")
        out.append(("/" + source.lstrip("/"), target or None))
    if len({s for s, _ in out}) != len(out):
        raise ValueError(f"topics = {text!r}: a topic is named twice")
    return out


def default_topics(topics: dict[str, str]) -> list[tuple[str, str]]:
    """Every ``*/reel/command`` with its namespace's measured power, to relative names.

    ``topics``: the bag's topic → type. Two namespaces with commands would be published onto one
    topic: refused (name them with ``topics``).
    """
    suffix = "/" + REEL_COMMAND.name
    commands = sorted(t for t in topics if t.endswith(suffix))
    if len(commands) > 1:
        raise BagError(f"the bag has commands in several namespaces ({', '.join(commands)}): name the ones to "
                       "play (topics: SRC[:=DST],…)")
    out: list[tuple[str, str]] = []
    for name in commands:
        ns = name[: -len(suffix)]
        out.append((name, REEL_COMMAND.name))
        out += [(t.resolve(ns), t.name) for t in (MOTOR_STATE_MEASURED, MOTOR_POWER_MEASURED)
                if t.resolve(ns) in topics]
    return out


def _latched(connections: Sequence[Any]) -> bool:
    """Whether every recorded publisher offered transient-local durability (at least one said)."""
    offered = [q for c in connections for q in (getattr(c.ext, "offered_qos_profiles", None) or [])
               if hasattr(q, "durability")]
    return bool(offered) and all(getattr(q.durability, "name", "") == "TRANSIENT_LOCAL" for q in offered)


def _stamped(typestore: Any, type_name: str) -> bool:
    try:
        fields = typestore.fielddefs[type_name][1]
    except (KeyError, AttributeError, IndexError, TypeError):
        return False
    return bool(fields) and fields[0][0] == "header" and fields[0][1][1] == HEADER


class PlayPlan:
    """A bag opened for playback: the topics, the played span and the messages in log-time order.

    Parameters
    ----------
    path : Path
        The bag directory (or a directory of split parts).
    topics : str
        ``SRC[:=DST],…``; empty: :func:`default_topics`.
    start_offset_s : float
        Seconds of the recording skipped from its first message [s].
    duration_s : float
        Seconds of recording played from there; 0 = to the end [s].

    Raises :class:`~fish_twin.bag.errors.BagError` (no such bag, nothing to play) or ValueError
    (a bad ``topics`` item).
    """

    def __init__(self, path: Path, topics: str = "", *, start_offset_s: float = 0.0, duration_s: float = 0.0) -> None:
        if not (math.isfinite(start_offset_s) and start_offset_s >= 0):
            raise ValueError(f"start_offset_s = {start_offset_s}: must be ≥ 0 s")
        if not (math.isfinite(duration_s) and duration_s >= 0):
            raise ValueError(f"duration_s = {duration_s}: must be ≥ 0 s (0: to the end)")
        self.path = Path(path)
        self._reader, _ = open_reader(self.path)
        try:
            self._setup(topics, start_offset_s, duration_s)
        except Exception:
            self.close()
            raise

    def _setup(self, topics: str, start_offset_s: float, duration_s: float) -> None:
        reader = self._reader
        types = {c.topic: c.msgtype for c in reader.connections}
        have = ", ".join(f"{t} ({types[t]})" for t in sorted(types)) or "none"
        wanted = parse_topics(topics) if topics.strip() else default_topics(types)
        if not wanted:
            raise BagError(f"{self.path}: nothing to play: no */{REEL_COMMAND.name} (topics: {have}; "
                           "name others with topics: SRC[:=DST],…)")
        missing = [s for s, _ in wanted if s not in types]
        if missing:
            raise BagError(f"{self.path}: no topic {', '.join(missing)} (topics: {have})")
        targets = [d or s for s, d in wanted]
        if len(set(targets)) != len(targets):
            raise BagError(f"topics: two topics would be published on one ({', '.join(targets)})")
        self.start_ns = int(reader.start_time) + round(start_offset_s * NS_PER_S)
        end = int(reader.end_time)
        self.stop_ns = end if duration_s == 0 else min(end, self.start_ns + round(duration_s * NS_PER_S))
        if self.start_ns > end:
            raise BagError(f"{self.path}: start_offset_s = {start_offset_s:g} s is past the recording's "
                           f"{(end - int(reader.start_time)) / NS_PER_S:.3f} s")
        self._connections = {s: [c for c in reader.connections if c.topic == s] for s, _ in wanted}
        counts: Counter[str] = Counter()
        whole = self.start_ns == int(reader.start_time) and self.stop_ns == end
        if whole:
            for s, conns in self._connections.items():
                counts[s] = sum(int(c.msgcount) for c in conns)
        else:
            for conn, _, _ in reader.messages(connections=[c for cs in self._connections.values() for c in cs],
                                              start=self.start_ns, stop=self.stop_ns + 1):
                counts[conn.topic] += 1
        typestore = getattr(reader, "typestore", None)
        self.topics: tuple[PlayTopic, ...] = tuple(
            PlayTopic(s, d or s, types[s], counts[s], _latched(self._connections[s]), _stamped(typestore, types[s]))
            for s, d in wanted)
        self._index = {t.source: i for i, t in enumerate(self.topics)}

    @property
    def messages_total(self) -> int:
        """Messages to play over every topic."""
        return sum(t.messages for t in self.topics)

    @property
    def span_s(self) -> float:
        """Recorded seconds played [s]."""
        return (self.stop_ns - self.start_ns) / NS_PER_S

    def messages(self) -> Iterator[tuple[int, int, bytes]]:
        """(log time − start [ns], index into :attr:`topics`, raw CDR) of each message, in log-time order.

        Streams from the bag (nothing is loaded whole).
        """
        conns = [c for cs in self._connections.values() for c in cs]
        for conn, log_ns, raw in self._reader.messages(connections=conns, start=self.start_ns, stop=self.stop_ns + 1):
            yield int(log_ns) - self.start_ns, self._index[conn.topic], bytes(raw)

    def close(self) -> None:
        """Close the bag."""
        try:
            self._reader.close()
        except Exception:       # already closed, or never opened
            pass


def shift_stamp(raw: bytes, shift_ns: int) -> bytes:
    """The CDR message ``raw`` (one starting with a std_msgs/Header) with its stamp moved by ``shift_ns`` [ns].

    The stamp is the first 8 bytes after the 4-byte encapsulation header: int32 sec, uint32
    nanosec, in the byte order that header names. A stamp moved before the epoch raises ValueError.
    """
    if len(raw) < 12:
        raise ValueError(f"a stamped message of {len(raw)} bytes (a header needs 12)")
    order = "<" if raw[1] & 1 else ">"
    sec, nanosec = struct.unpack_from(order + "iI", raw, 4)
    total = sec * NS_PER_S + nanosec + shift_ns
    if total < 0:
        raise ValueError("the stamp would be before the epoch")
    sec, nanosec = divmod(total, NS_PER_S)
    if sec > 2**31 - 1:
        raise ValueError("the stamp would overflow int32 seconds")
    out = bytearray(raw)
    struct.pack_into(order + "iI", out, 4, sec, nanosec)
    return bytes(out)


class Pacer:
    """When each recorded instant is due on the wall clock, at ``rate`` × real time, with pauses.

    Wall times are in seconds of a monotonic clock; recorded offsets in ns from the played span's
    start. A rate change or a resume continues from where the playback is.
    """

    def __init__(self, rate: float, origin_s: float) -> None:
        if not (math.isfinite(rate) and rate > 0):
            raise ValueError(f"rate = {rate}: must be > 0")
        self.rate = rate
        self._origin_s = origin_s        # wall time of recorded offset 0 (pauses folded in)
        self._paused_at: float | None = None

    @property
    def paused(self) -> bool:
        """Whether the playback is paused."""
        return self._paused_at is not None

    def due_s(self, offset_ns: int) -> float:
        """The wall time [s] recorded offset ``offset_ns`` [ns] is due (inf while paused)."""
        if self._paused_at is not None:
            return math.inf
        return self._origin_s + offset_ns * 1e-9 / self.rate

    def position_ns(self, now_s: float) -> int:
        """The recorded offset [ns] the playback has reached at wall time ``now_s`` [s]."""
        at = self._paused_at if self._paused_at is not None else now_s
        return max(0, round((at - self._origin_s) * self.rate * 1e9))

    def pause(self, now_s: float) -> bool:
        """Pause at ``now_s``; False if already paused."""
        if self._paused_at is not None:
            return False
        self._paused_at = now_s
        return True

    def resume(self, now_s: float) -> bool:
        """Resume at ``now_s`` from where it paused; False if it was not paused."""
        if self._paused_at is None:
            return False
        self._origin_s += now_s - self._paused_at
        self._paused_at = None
        return True

    def set_rate(self, rate: float, now_s: float) -> None:
        """Play at ``rate`` from ``now_s`` on, continuing from the position reached."""
        if not (math.isfinite(rate) and rate > 0):
            raise ValueError(f"rate = {rate}: must be > 0")
        at = self._paused_at if self._paused_at is not None else now_s
        position = (at - self._origin_s) * self.rate
        self.rate = rate
        self._origin_s = at - position / rate
