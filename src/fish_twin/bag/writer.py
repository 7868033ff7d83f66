"""A rosbag2 writer with bounded loss on a crash, splitting, and self-describing metadata.

rosbags' MCAP writer buffers a chunk of up to 1 MiB (~3.6 s of 1 kHz JointState) in memory;
:class:`BagWriter` closes the chunk and flushes the file every ``flush_period_s`` of data, so a
SIGKILL loses at most that much, and ``fish-twin bag recover`` rebuilds a readable bag from the
chunks on disk. Splitting by duration and/or size writes numbered bags ``part_0000/``, … inside
the output directory, each a complete rosbag2 bag.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from fish_twin.bag.errors import BagError

__all__ = ["BagWriter", "typestore"]

_TYPESTORE = None


def typestore() -> Any:
    """The ROS 2 Kilted message definitions (std, sensor, geometry, diagnostic, rosgraph msgs)."""
    global _TYPESTORE
    if _TYPESTORE is None:
        _TYPESTORE = get_typestore(Stores.ROS2_KILTED)
    return _TYPESTORE


@dataclass
class _Topic:
    msgtype: str
    qos: Any
    count: int = 0


@dataclass
class BagWriter:
    """Write raw CDR messages to a rosbag2 bag (MCAP by default) at ``path``.

    Parameters
    ----------
    path : the bag directory; must not exist (nothing is ever overwritten)
    storage : "mcap" or "sqlite3"
    flush_period_s : data time between chunk flushes (MCAP; bounds the loss on SIGKILL)
    split_duration_s, split_size_bytes : start a new part after this much (0 = never)
    custom_data : stored in every part's metadata (parameters of the twin, …)
    """

    path: Path
    storage: str = "mcap"
    flush_period_s: float = 1.0
    split_duration_s: float = 0.0
    split_size_bytes: int = 0
    custom_data: dict[str, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.storage not in ("mcap", "sqlite3"):
            raise BagError(f"storage {self.storage!r}: use mcap or sqlite3")
        self.path = Path(self.path)
        if self.path.exists():
            raise BagError(f"{self.path} already exists: not overwriting")
        self._topics: dict[str, _Topic] = {}
        self._writer: Writer | None = None
        self._connections: dict[str, Any] = {}
        self._part = 0
        self._part_start_ns: int | None = None
        self._part_bytes = 0
        self._last_flush_ns: int | None = None
        self.parts: list[Path] = []
        self.written = 0

    @property
    def split(self) -> bool:
        """Close the current part and start the next; False if there was nothing to split."""
        return self.split_duration_s > 0 or self.split_size_bytes > 0

    def _open_part(self) -> None:
        path = self.path / f"part_{self._part:04d}" if self.split else self.path
        if self.split:
            self.path.mkdir(parents=True, exist_ok=True)
        plugin = StoragePlugin.MCAP if self.storage == "mcap" else StoragePlugin.SQLITE3
        writer = Writer(path, version=9, storage_plugin=plugin)
        for key, value in self.custom_data.items():
            writer.set_custom_data(key, value)
        writer.open()
        self._writer = writer
        self._connections = {}
        self.parts.append(path)
        for topic, info in self._topics.items():
            self._add(topic, info)

    def _add(self, topic: str, info: _Topic) -> None:
        assert self._writer is not None
        self._connections[topic] = self._writer.add_connection(
            topic, info.msgtype, typestore=typestore(), offered_qos_profiles=info.qos)

    def add_topic(self, topic: str, msgtype: str, offered_qos: Any = ()) -> None:
        """Register a topic (type as ``pkg/msg/Type``) before writing to it."""
        if topic in self._topics:
            return
        if msgtype not in typestore().fielddefs:
            raise BagError(f"{topic}: message type {msgtype} is not in the ROS 2 Kilted definitions")
        self._topics[topic] = _Topic(msgtype, list(offered_qos))
        if self._writer is not None:
            self._add(topic, self._topics[topic])

    def set_custom_data(self, key: str, value: str) -> None:
        """Set one ``custom_data`` entry of the bag's metadata (written on close)."""
        self.custom_data[key] = value
        if self._writer is not None:
            self._writer.set_custom_data(key, value)

    def write(self, topic: str, log_time_ns: int, data: bytes) -> None:
        """Write one serialized message received at ``log_time_ns``."""
        if self._writer is None:
            self._open_part()
            self._part_start_ns = log_time_ns
            self._last_flush_ns = log_time_ns
        elif self._part_due(log_time_ns):
            self._close_part()
            self._part += 1
            self._open_part()
            self._part_start_ns = log_time_ns
        assert self._writer is not None
        self._writer.write(self._connections[topic], log_time_ns, data)
        self._topics[topic].count += 1
        self.written += 1
        self._part_bytes += len(data)
        if self._last_flush_ns is not None and log_time_ns - self._last_flush_ns >= self.flush_period_s * 1e9:
            self.flush()
            self._last_flush_ns = log_time_ns

    def _part_due(self, now_ns: int) -> bool:
        if not self.split or self._part_start_ns is None:
            return False
        if self.split_duration_s > 0 and now_ns - self._part_start_ns >= self.split_duration_s * 1e9:
            return True
        return self.split_size_bytes > 0 and self._part_bytes >= self.split_size_bytes

    def flush(self) -> None:
        """Put everything written so far on disk (closes the MCAP chunk in memory)."""
        storage = getattr(self._writer, "storage", None)
        if storage is None:
            return
        if hasattr(storage, "close_chunk") and storage.chunk.bio.tell():
            storage.close_chunk()
        bio = getattr(storage, "bio", None)
        if bio is not None:
            bio.flush()

    def _close_part(self) -> None:
        if self._writer is not None:
            self._writer.close()
            self._writer = None
            self._part_bytes = 0

    def close(self) -> list[Path]:
        """Close the bag (writes metadata.yaml); an empty recording still leaves a valid bag."""
        if self._writer is None and not self.parts:
            self._open_part()
        self._close_part()
        return self.parts

    def counts(self) -> dict[str, int]:
        """Messages written per topic, over all parts."""
        return {t: info.count for t, info in self._topics.items()}
