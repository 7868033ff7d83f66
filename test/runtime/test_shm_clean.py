"""Shared-memory files of killed Fast DDS processes are removed; those of living ones stay."""

from __future__ import annotations

import ctypes
import fcntl
import os
from pathlib import Path

from fish_twin.runtime.shm_clean import SHM_DIR, clean_stuck_port_mutexes, clean_zombie_shm, held_port_mutexes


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


def test_a_port_mutex_left_held_by_a_dead_process_is_removed_with_its_port() -> None:
    # Named semaphores live in the system's /dev/shm: three made-up ports of a domain no test uses.
    libc = ctypes.CDLL(None, use_errno=True)
    libc.sem_open.restype = ctypes.c_void_p
    libc.sem_open.argtypes = [ctypes.c_char_p, ctypes.c_int, ctypes.c_uint, ctypes.c_uint]
    libc.sem_close.argtypes = [ctypes.c_void_p]
    stuck, owned, free = "fastrtps_port64999", "fastrtps_port64997", "fastdds_port64995"
    made = []
    try:
        for port, value in ((stuck, 0), (owned, 0), (free, 1)):     # 0: held
            sem = libc.sem_open(f"/{port}_mutex".encode(), os.O_CREAT | os.O_EXCL, 0o600, value)
            assert sem not in (None, ctypes.c_void_p(-1).value), ctypes.get_errno()
            libc.sem_close(sem)
            made.append(port)
            (SHM_DIR / port).write_bytes(b"")
        (SHM_DIR / f"{owned}_el").write_bytes(b"")
        with open(SHM_DIR / f"{owned}_el", "ab") as held:
            fcntl.flock(held, fcntl.LOCK_EX | fcntl.LOCK_NB)        # the owned port's listener is alive
            report = dict(held_port_mutexes())
            assert report[stuck] is False and report[owned] is True and free not in report
            assert clean_stuck_port_mutexes(stuck_wait_s=0.05) >= 2
        assert not (SHM_DIR / f"sem.{stuck}_mutex").exists() and not (SHM_DIR / stuck).exists()
        for port in (owned, free):
            assert (SHM_DIR / f"sem.{port}_mutex").exists() and (SHM_DIR / port).exists()
    finally:
        for port in made:
            for name in (f"sem.{port}_mutex", port, f"{port}_el"):
                (SHM_DIR / name).unlink(missing_ok=True)
