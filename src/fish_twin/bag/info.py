"""``fish-twin bag info``: what a bag holds, as ``ros2 bag info`` tells it (no rosbag2 needed).

Storage and compression, parts, span, and per topic its type, message count, mean rate and the QoS its
publishers offered; for a bag of ours, the metadata fish_twin stored (namespace, installed κ1,
which parameter file).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

from fish_twin.bag.reader import open_reader
from fish_twin.interfaces import NS_PER_S

__all__ = ["bag_info"]


def _qos(connections: list[Any]) -> list[str]:
    out = []
    for conn in connections:
        for q in getattr(conn.ext, "offered_qos_profiles", None) or []:
            if hasattr(q, "reliability"):
                out.append(f"{q.reliability.name.lower()}, {q.durability.name.lower()}, depth {q.depth}")
    return sorted(set(out))


def _storage(infos: list[dict[str, Any]], paths: list[Path]) -> tuple[str, str | None]:
    """(storage, compression) from the metadata (the files' suffixes if it does not say)."""
    kinds = {str(i.get("storage_identifier") or "") for i in infos} - {""}
    if not kinds:
        kinds = {f.suffix.lstrip(".").replace("db3", "sqlite3") for p in paths for f in p.iterdir()
                 if f.suffix in (".mcap", ".db3")}
    compressions = {f"{i.get('compression_format')} ({str(i.get('compression_mode')).lower()})" for i in infos
                    if i.get("compression_format")}
    return ", ".join(sorted(kinds)) or "unknown", ", ".join(sorted(compressions)) or None


def bag_info(path: Path) -> dict[str, Any]:
    """A bag's summary: storage, parts, span [s], messages, topics (type, count, rate [Hz], QoS), our metadata.

    Raises :class:`~fish_twin.bag.errors.BagError` if it is not a readable bag.
    """
    reader, paths = open_reader(Path(path))
    try:
        start, end = int(reader.start_time), int(reader.end_time)
        span = max(0.0, (end - start) / NS_PER_S)
        topics: dict[str, Any] = {}
        for name in sorted({c.topic for c in reader.connections}):
            conns = [c for c in reader.connections if c.topic == name]
            count = sum(int(c.msgcount) for c in conns)
            topics[name] = {"type": conns[0].msgtype, "messages": count,
                            "rate_hz": round(count / span, 3) if span > 0 else None, "offered_qos": _qos(conns)}
        custom: dict[str, str] = {}
        infos: list[dict[str, Any]] = []
        for part in paths:
            try:
                info = yaml.safe_load((part / "metadata.yaml").read_text(encoding="utf-8"))
                infos.append(info["rosbag2_bagfile_information"])
                custom.update(infos[-1].get("custom_data") or {})
            except (OSError, KeyError, TypeError, AttributeError, yaml.YAMLError):
                continue
        storage, compression = _storage(infos, paths)
        ours = {key.removeprefix("fish_twin."): value for key, value in custom.items()
                if key.startswith("fish_twin.") and key not in ("fish_twin.fish_params", "fish_twin.twin_params")}
        stored = [key.removeprefix("fish_twin.") for key in ("fish_twin.fish_params", "fish_twin.twin_params")
                  if key in custom]
        return {"bag": str(path), "storage": storage, "compression": compression, "parts": len(paths),
                "start_s": start / NS_PER_S, "duration_s": span,
                "messages": sum(t["messages"] for t in topics.values()), "topics": topics,
                "fish_twin": {**ours, "stored_files": stored} if ours or stored else None}
    finally:
        reader.close()
