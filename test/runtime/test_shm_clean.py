"""Shared-memory files of killed Fast DDS processes are removed; those of living ones stay."""

from __future__ import annotations

import fcntl
from pathlib import Path

from fish_twin.runtime.shm_clean import clean_zombie_shm


def test_only_unlocked_fast_dds_files_are_removed(tmp_path: Path) -> None:
    names = ["fastdds_0123456789abcdef", "fastdds_0123456789abcdef_el",          # a dead segment (3.x)
             "fastrtps_port7411", "fastrtps_port7411_el", "sem.fastrtps_port7411_mutex",   # a dead port (2.x)
             "fastdds_fedcba9876543210", "fastdds_fedcba9876543210_el",          # a living segment
             "not_fast_dds", "fastdds_port12_x"]                                 # not Fast DDS's
    for name in names:
        (tmp_path / name).write_bytes(b"")
    with open(tmp_path / "fastdds_fedcba9876543210_el", "ab") as held:
        fcntl.flock(held, fcntl.LOCK_EX | fcntl.LOCK_NB)                        # its owner is alive
        assert clean_zombie_shm(tmp_path) == 5
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(names[5:])
