"""Remove the shared-memory files Fast DDS leaves behind when a process is killed (kill -9).

A participant's segments and ports in ``/dev/shm`` each have a lock file (``_el`` or ``_sl``)
that the owner holds locked while it lives (``flock``). A killed process's files stay; a node
respawned in their place may then fail to open its port ("open_and_lock_file failed") and
receive nothing. This is the rule of eProsima's own ``fastdds shm clean`` (which needs psutil):
a lock file that can be locked belongs to a dead process, and its files go. Both Fast DDS
generations' names are handled (``fastrtps_`` 2.x, ``fastdds_`` 3.x).
"""

from __future__ import annotations

import fcntl
import os
import re
from pathlib import Path

__all__ = ["SHM_DIR", "clean_zombie_shm"]

SHM_DIR = Path("/dev/shm")
_SEGMENT_LOCK = re.compile(r"^(fastdds|fastrtps)_[0-9a-z]{16}(_el|_sl)$")
_PORT_LOCK = re.compile(r"^(fastdds|fastrtps)_port\d{1,5}(_el|_sl)$")


def _locked(path: Path) -> bool:
    try:
        with open(path, "ab") as fh:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)     # released when the file closes
        return False
    except OSError:
        return True


def _remove(path: Path) -> bool:
    try:
        path.unlink()
        return True
    except OSError:
        return False


def clean_zombie_shm(shm_dir: Path = SHM_DIR) -> int:
    """Remove the Fast DDS segments and ports no living process holds; the number of files removed."""
    try:
        names = os.listdir(shm_dir)
    except OSError:
        return 0
    removed = 0
    for name in names:
        segment, port = _SEGMENT_LOCK.match(name), _PORT_LOCK.match(name)
        if not (segment or port) or _locked(shm_dir / name):
            continue
        base = name[:-3]
        files = [shm_dir / name, shm_dir / base] + ([shm_dir / f"sem.{base}_mutex"] if port else [])
        removed += sum(_remove(f) for f in files)
    return removed
