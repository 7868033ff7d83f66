"""``fish-twin bag recover``: rebuild a readable bag from what a crashed recorder left on disk.

A recorder killed with SIGKILL leaves MCAP files without a summary and no metadata.yaml. The
records up to the last complete chunk are intact; :func:`recover_bag` reads them with the
``mcap`` stream reader (stopping cleanly at the truncated tail) and writes a new, complete
rosbag2 bag next to the original, which is left untouched.
"""

from __future__ import annotations

from pathlib import Path

from mcap.records import Channel, Message, Schema
from mcap.stream_reader import StreamReader

from fish_twin.bag.errors import BagError
from fish_twin.bag.writer import BagWriter

__all__ = ["recover_bag"]


def _records(path: Path) -> tuple[dict[int, Schema], dict[int, Channel], list[Message], bool]:
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    messages: list[Message] = []
    truncated = False
    with path.open("rb") as fh:
        try:
            for record in StreamReader(fh, skip_magic=False).records:
                if isinstance(record, Schema):
                    schemas[record.id] = record
                elif isinstance(record, Channel):
                    channels[record.id] = record
                elif isinstance(record, Message):
                    messages.append(record)
        except Exception:
            truncated = True
    return schemas, channels, messages, truncated


def recover_bag(src: Path, out: Path | None = None) -> dict[str, object]:
    """Rebuild ``src`` (a bag directory or one ``.mcap`` file) into ``out``.

    ``out`` defaults to ``<src>_recovered``. Returns a summary: messages per topic, files, whether cut.
    """
    src = Path(src)
    if not src.exists():
        raise BagError(f"{src} does not exist")
    files = sorted(src.rglob("*.mcap")) if src.is_dir() else [src]
    if not files:
        raise BagError(f"{src}: no .mcap files to recover (sqlite3 bags cannot be recovered)")
    out = Path(out) if out is not None else src.with_name(src.name + "_recovered")
    if out.exists():
        raise BagError(f"{out} already exists: not overwriting")
    writer = BagWriter(out, flush_period_s=1e9)
    counts: dict[str, int] = {}
    cut = False
    for f in files:
        schemas, channels, messages, truncated = _records(f)
        cut |= truncated
        if not channels and not messages:
            continue
        for ch in channels.values():
            schema = schemas.get(ch.schema_id)
            if schema is None:
                raise BagError(f"{f}: channel {ch.topic} has no schema record")
            writer.add_topic(ch.topic, schema.name)
        for m in sorted(messages, key=lambda m: m.log_time):
            topic = channels[m.channel_id].topic
            writer.write(topic, m.log_time, m.data)
            counts[topic] = counts.get(topic, 0) + 1
    if not counts:
        raise BagError(f"{src}: no complete message found (is it an MCAP bag?)")
    writer.close()
    return {"source": str(src), "recovered": str(out), "files": [str(f) for f in files], "truncated": cut,
            "messages": sum(counts.values()), "counts": counts}
