"""Opening a bag: its directory (or split parts) and a rosbags reader over it (no analysis imported)."""

from __future__ import annotations

from pathlib import Path

from rosbags.highlevel import AnyReader

from fish_twin.bag.errors import BagError

__all__ = ["bag_paths", "open_reader"]


def bag_paths(path: Path) -> list[Path]:
    """A bag directory, or a directory of split parts (``part_*``)."""
    path = Path(path)
    if not path.exists():
        raise BagError(f"{path} does not exist")
    if not path.is_dir():
        raise BagError(f"{path} is not a bag directory")
    if (path / "metadata.yaml").is_file():
        return [path]
    parts = sorted(p for p in path.iterdir() if p.is_dir() and (p / "metadata.yaml").is_file())
    if not parts:
        raise BagError(f"{path}: no metadata.yaml (a foreign or crashed bag? try 'fish-twin bag recover')")
    return parts


def open_reader(path: Path) -> tuple[AnyReader, list[Path]]:
    """An opened reader over the bag (or split parts) at ``path``, and the parts' paths."""
    paths = bag_paths(path)
    try:
        reader = AnyReader(paths)
        reader.open()
    except Exception as exc:
        raise BagError(f"{path}: cannot read the bag ({exc})") from None
    return reader, paths
