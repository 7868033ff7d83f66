"""Fast DDS discovery settings shared by the launcher, :class:`TwinClient` and the tests.

Fast DDS 3 (Kilted) reads ``FASTDDS_DEFAULT_PROFILES_FILE`` when a participant is created,
Fast DDS 2 (Jazzy) reads ``FASTRTPS_DEFAULT_PROFILES_FILE`` (and Kilted's rmw still honours that
one too, with a deprecation warning). Each XML dialect rejects a whole file for one element it
does not know (``fastrtps_localhost.xml`` differs from ``fastdds_localhost.xml`` only in
``heartbeatPeriod``), so only the variable of this process's Fast DDS generation is set, to the
profile in its dialect (:func:`fast_dds_generation`; pass ``generation`` for another process). Both of our
profiles announce a new participant every 20 ms at start and every 0.2 s after (defaults:
5 × 100 ms, then 3 s), so a restarted node is matched in < 0.5 s instead of up to ~3 s.

Localhost-only discovery (``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``, the launcher's default)
is provided by ``fastdds_localhost.xml`` instead of rmw_fastrtps, because for LOCALHOST
rmw_fastrtps replaces a profile's transports by its own (shared memory with default settings
+ UDP bound to 0.0.0.0). Our profile keeps shared memory for data, restricts UDP to 127.0.0.1
(no multicast, initial peers on localhost), shortens the shared-memory health check of a dead
process's port from 1 s to 0.1 s and the writers' heartbeat period from 3 s to 0.1 s (a reader
joining a running reliable stream waits for a heartbeat): after a kill -9 under ``--respawn``
the graph publishes again about twice as fast (figures: README, ``make bench-faults``). The
range is then set to ``SYSTEM_DEFAULT`` so that rmw leaves the profile in place; processes with
rmw's own LOCALHOST setting still talk to ours. A profile the user has set (either variable
name) is never replaced; then LOCALHOST stays rmw's.

:func:`without_shared_memory`: the environment of a node restarted after a kill by a signal.
A killed process leaves its shared-memory ports as they were, possibly mid-push with a port
mutex held, and a replacement that maps them again could not open its own port ("init_port …
open_and_lock_file failed": a respawned bag_recorder, deaf for 60 s, once in CI and once in a
local make test). The replacement uses
UDP on 127.0.0.1 only (our profile without its SHM transport, or ``FASTDDS_BUILTIN_TRANSPORTS=UDPv4``
for builtin transports); the other nodes reach it over UDP, which they have too.
"""

from __future__ import annotations

import importlib.metadata
import os
import re
from collections.abc import Mapping, MutableMapping
from pathlib import Path

__all__ = [
    "DISCOVERY_PROFILE",
    "LOCALHOST_PROFILE",
    "LOCALHOST_PROFILE_V2",
    "describe_discovery",
    "fast_dds_generation",
    "profile_without_shared_memory",
    "use_fast_discovery",
    "without_shared_memory",
]

DISCOVERY_PROFILE = Path(__file__).with_name("fastdds_discovery.xml")
LOCALHOST_PROFILE = Path(__file__).with_name("fastdds_localhost.xml")
LOCALHOST_PROFILE_V2 = Path(__file__).with_name("fastrtps_localhost.xml")
"""The same profile for Fast DDS 2.x (ROS 2 Jazzy)."""
_VARIABLES = ("FASTDDS_DEFAULT_PROFILES_FILE", "FASTRTPS_DEFAULT_PROFILES_FILE")
_RANGE = "ROS_AUTOMATIC_DISCOVERY_RANGE"


def fast_dds_generation() -> int:
    """The major version of this process's Fast DDS: 2 (ROS 2 Jazzy and older) or 3 (Kilted, Lyrical).

    A sourced installation says so in ``ROS_DISTRO``; the PyPI wheels by their Fast DDS package.
    """
    distro = os.environ.get("ROS_DISTRO", "")
    if distro:
        return 2 if distro in ("humble", "iron", "jazzy") else 3
    for dist, generation in (("ros-fastdds", 3), ("ros-fastrtps", 2)):
        try:
            importlib.metadata.version(dist)
            return generation
        except importlib.metadata.PackageNotFoundError:
            continue
    return 3


def use_fast_discovery(env: MutableMapping[str, str], generation: int | None = None) -> None:
    """Point ``env`` at our profile unless a profile file is already set.

    With ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` the localhost profile is chosen and the range
    becomes ``SYSTEM_DEFAULT`` (the profile, not rmw, keeps everything on 127.0.0.1).
    ``generation`` is the Fast DDS major version of the process that gets ``env`` (default: this one's).
    """
    if any(env.get(name) for name in _VARIABLES):
        return
    localhost = env.get(_RANGE) == "LOCALHOST"
    if localhost:
        env[_RANGE] = "SYSTEM_DEFAULT"
    if (generation or fast_dds_generation()) >= 3:
        env["FASTDDS_DEFAULT_PROFILES_FILE"] = str(LOCALHOST_PROFILE if localhost else DISCOVERY_PROFILE)
    else:
        env["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(LOCALHOST_PROFILE_V2 if localhost else DISCOVERY_PROFILE)


def describe_discovery(env: MutableMapping[str, str]) -> str:
    """One line for logs: which discovery range is in force and who enforces it."""
    profile = next((env[name] for name in _VARIABLES if env.get(name)), None)
    if profile in (str(LOCALHOST_PROFILE), str(LOCALHOST_PROFILE_V2)):
        return "localhost only (fish_twin profile: shared memory + UDP on 127.0.0.1, no multicast)"
    range_ = env.get(_RANGE) or "(default)"
    return f"{range_}" + (f" (profile {profile})" if profile else "")


_SHM_USE = re.compile(r"\s*<transport_id>fish_twin_shm</transport_id>(?=(?:(?!<userTransports>).)*</userTransports>)",
                      re.DOTALL)


def profile_without_shared_memory(text: str) -> str:
    """Our profile's XML with the SHM transport dropped from the participant's ``userTransports``.

    The transport's descriptor stays (unused); UDP on 127.0.0.1 carries data and discovery.
    """
    out, count = _SHM_USE.subn("", text)
    if count != 1:
        raise ValueError(f"expected one use of fish_twin_shm in userTransports, found {count}")
    return out


def without_shared_memory(env: Mapping[str, str], directory: Path) -> dict[str, str]:
    """``env`` for a process that must not use Fast DDS shared memory (see the module docstring).

    Our localhost profile is rewritten into ``directory`` (once) without its SHM transport; a
    builtin-transport set-up gets ``FASTDDS_BUILTIN_TRANSPORTS=UDPv4`` (Fast DDS ≥ 2.13). A
    user's own profile file is left as it is (its transports are the user's choice).
    """
    out = dict(env)
    out["FASTDDS_BUILTIN_TRANSPORTS"] = "UDPv4"
    for name in _VARIABLES:
        path = out.get(name)
        if path not in (str(LOCALHOST_PROFILE), str(LOCALHOST_PROFILE_V2)):
            continue
        source = Path(path)
        target = directory / f"udp_only_{source.name}"
        if not target.exists():
            tmp = target.with_suffix(".tmp")
            tmp.write_text(profile_without_shared_memory(source.read_text(encoding="utf-8")), encoding="utf-8")
            tmp.replace(target)
        out[name] = str(target)
    return out
