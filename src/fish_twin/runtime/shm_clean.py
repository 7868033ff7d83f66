"""Remove the shared-memory files Fast DDS leaves behind when a process is killed (kill -9).

A participant's segments and ports in ``/dev/shm`` each have a lock file (``_el`` or ``_sl``)
that the owner holds locked while it lives (``flock``). A killed process's files stay; a node
respawned in their place may then fail to open its port ("open_and_lock_file failed") and
receive nothing. This is the rule of eProsima's own ``fastdds shm clean`` (which needs psutil):
a lock file that can be locked belongs to a dead process, and its files go. Both Fast DDS
generations' names are handled (``fastrtps_`` 2.x, ``fastdds_`` 3.x).

A port also has a mutex, the POSIX named semaphore ``sem.<port>_mutex``, which a participant
holds while it opens the port. A process killed inside that moment leaves it held, and every
later participant given that port (one domain, one participant index) blocks in its creation
forever: seen in CI, where a Jazzy graph on domain 45 never got its third node ready, because
``sem.fastrtps_port18665_mutex`` stayed locked from a kill -9 hours before (its port had no
lock file left, so the rule above did not see it). A port mutex still held after
``stuck_wait_s`` (opening a port holds it for microseconds) whose port no living process owns
is removed with its port file; the next participant creates both afresh.
"""

from __future__ import annotations

import fcntl
import os
import re
import time
from pathlib import Path

__all__ = ["SHM_DIR", "clean_stuck_port_mutexes", "clean_zombie_shm", "held_port_mutexes"]

SHM_DIR = Path("/dev/shm")
_SEGMENT_LOCK = re.compile(r"^(fastdds|fastrtps)_[0-9a-z]{16}(_el|_sl)$")
_PORT_LOCK = re.compile(r"^(fastdds|fastrtps)_port\d{1,5}(_el|_sl)$")
_PORT_MUTEX = re.compile(r"^sem\.((fastdds|fastrtps)_port\d{1,5})_mutex$")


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


def _held(path: Path) -> bool:
    """Whether the POSIX named semaphore in file ``path`` has a count of 0 (is held).

    Read, never taken: glibc keeps the count in the first 32-bit word of the file (little
    endian on x86-64 and aarch64); a scan that took each free mutex for a moment disturbed
    the participants of a running graph (kill -9 test: 2 failures in 7 runs).
    """
    try:
        head = path.read_bytes()[:4]
    except OSError:
        return False
    return len(head) == 4 and int.from_bytes(head, "little") == 0


def _owned(shm_dir: Path, port: str) -> bool:
    """Whether a living process holds one of the lock files of ``port``."""
    return any((shm_dir / f"{port}{suffix}").exists() and _locked(shm_dir / f"{port}{suffix}")
               for suffix in ("_el", "_sl"))


def held_port_mutexes(shm_dir: Path = SHM_DIR) -> list[tuple[str, bool]]:
    """The port mutexes held now, each with whether a living process owns its port (a diagnostic)."""
    try:
        names = os.listdir(shm_dir)
    except OSError:
        return []
    ports = [m.group(1) for m in map(_PORT_MUTEX.match, names) if m]
    return [(p, _owned(shm_dir, p)) for p in sorted(ports) if _held(shm_dir / f"sem.{p}_mutex")]


def clean_stuck_port_mutexes(shm_dir: Path = SHM_DIR, stuck_wait_s: float = 0.5) -> int:
    """Remove the port mutexes held by dead processes, and their ports; the number of files removed.

    A mutex counts as stuck when it is held now and still after ``stuck_wait_s`` [s], and no
    living process owns its port.
    """
    try:
        names = os.listdir(shm_dir)
    except OSError:
        return 0
    ports = [m.group(1) for m in map(_PORT_MUTEX.match, names) if m]
    held = [p for p in ports if _held(shm_dir / f"sem.{p}_mutex") and not _owned(shm_dir, p)]
    if not held:
        return 0
    time.sleep(stuck_wait_s)
    stuck = [p for p in held if _held(shm_dir / f"sem.{p}_mutex") and not _owned(shm_dir, p)]
    return sum(_remove(shm_dir / f"sem.{p}_mutex") + _remove(shm_dir / p) for p in stuck)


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
