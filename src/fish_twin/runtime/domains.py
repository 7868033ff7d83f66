"""A ROS domain id no other graph on this host uses, for an isolated twin or a test graph.

A random id from 101 collides: two test runs at once on one machine (a shared CI host, or a
developer's loop beside CI) drew the same domain, and a sim-mode graph then took a wall-clock
graph's messages (its tail_dynamics refused a stamp 1.8e9 s ahead, motor_power logged
"incompatible QoS … DURABILITY", and the test failed). :func:`claim_domain` takes an id that is

- not claimed by another process of ours: an ``flock`` on ``<tmp>/fish_twin_domains/<id>.lock``,
  held until :meth:`DomainClaim.release` or the process's exit (the kernel drops it then, so a
  killed process leaves nothing held);
- not in use by anyone: no UDP socket bound on the metatraffic unicast port of any participant
  of that domain (RTPS's well-known ports, 7400 + 250·d + 10 + 2·p for p = 0…119; Fast DDS binds
  them without address reuse, so another ROS 2 graph there makes our bind fail). Every p, not
  the first few: Fast DDS numbers participants per process across domains, so a process that
  holds 8 participants elsewhere puts its next one at p = 8 (seen in the test suite).

Where the lock directory cannot be written (another user's, read-only), the port check alone
decides. Domain ids ≤ 232 (the last whose ports fit in 16 bits). Ids 102–214 have ports in
Linux's ephemeral range (32768–60999), where any socket bound to port 0 may land (each Fast DDS
participant binds two): such an id can look in use when it is not, and is skipped; the launcher
and the demo claim from 10–101, below it.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import os
import random
import socket
import tempfile
from dataclasses import dataclass
from pathlib import Path

__all__ = ["DOMAIN_MAX", "DomainClaim", "claim_domain", "domain_in_use", "metatraffic_port"]

DOMAIN_MAX = 232
"""The highest ROS domain id whose RTPS ports fit in 16 bits."""
PROBED_PARTICIPANTS = 120
"""Participant indices whose ports are probed: all of a domain's (10 + 2·119 < 250)."""


def metatraffic_port(domain: int, participant: int = 0) -> int:
    """The RTPS metatraffic unicast port of ``participant`` in ``domain`` (PB 7400, DG 250, PG 2, d1 10)."""
    return 7400 + 250 * domain + 10 + 2 * participant


def domain_in_use(domain: int, participants: int = PROBED_PARTICIPANTS) -> bool:
    """Whether a process on this host has bound a metatraffic port of ``domain`` (participants 0…n−1; ~2 ms)."""
    for p in range(participants):
        if metatraffic_port(domain, p) > 65535:
            break                            # high domains have fewer participant ports (232: p ≤ 62)
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            try:
                s.bind(("127.0.0.1", metatraffic_port(domain, p)))
            except OSError as exc:
                if exc.errno == errno.EADDRINUSE:
                    return True
                raise
    return False


def _lock_dir() -> Path | None:
    path = Path(tempfile.gettempdir()) / "fish_twin_domains"
    try:
        path.mkdir(mode=0o1777, exist_ok=True)
        return path if os.access(path, os.W_OK) else None
    except OSError:
        return None


@dataclass
class DomainClaim:
    """A domain id this process holds (see the module docstring); :meth:`release` it when done."""

    domain: int
    _fd: int | None = None

    def release(self) -> None:
        """Let other processes claim the id (idempotent)."""
        if self._fd is not None:
            with contextlib.suppress(OSError):
                os.close(self._fd)          # closing drops the flock
            self._fd = None


def _try_lock(directory: Path, domain: int) -> int | None:
    """An fd holding ``directory/<domain>.lock`` exclusively, or None if another holder has it."""
    fd = os.open(directory / f"{domain}.lock", os.O_RDWR | os.O_CREAT, 0o666)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        os.close(fd)
        return None
    return fd


def claim_domain(low: int = 10, high: int = 101, *, rng: random.Random | None = None,
                 lock_dir: Path | None = None) -> DomainClaim:
    """A free domain id in ``low…high`` (inclusive), tried in random order; raises RuntimeError if none.

    ``lock_dir`` defaults to ``<tmp>/fish_twin_domains``.
    """
    if not 0 <= low <= high <= DOMAIN_MAX:
        raise ValueError(f"domain range {low}..{high}: expected 0 <= low <= high <= {DOMAIN_MAX}")
    order = list(range(low, high + 1))
    (rng or random.Random()).shuffle(order)
    directory = lock_dir if lock_dir is not None else _lock_dir()
    for d in order:
        claim = DomainClaim(d)
        if directory is not None:
            try:
                claim._fd = _try_lock(directory, d)
                if claim._fd is None:
                    continue                 # another process of ours holds it
            except OSError:
                pass                         # no lock file here: the port check alone
        if domain_in_use(d):
            claim.release()
            continue
        return claim
    raise RuntimeError(f"no free ROS domain id in {low}..{high} on this host")
