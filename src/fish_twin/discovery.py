"""Fast DDS discovery settings shared by the launcher, :class:`TwinClient` and the tests.

Fast DDS reads ``FASTDDS_DEFAULT_PROFILES_FILE`` when a participant is created. Our profile
(``fastdds_discovery.xml``) announces a new participant every 20 ms at start and every 0.2 s
after (defaults: 5 × 100 ms, then 3 s), so a restarted node is matched in < 0.5 s instead of up
to ~3 s. A profile the user has set (either variable name) is never replaced.
"""

from __future__ import annotations

from collections.abc import MutableMapping
from pathlib import Path

__all__ = ["DISCOVERY_PROFILE", "use_fast_discovery"]

DISCOVERY_PROFILE = Path(__file__).with_name("fastdds_discovery.xml")
_VARIABLES = ("FASTDDS_DEFAULT_PROFILES_FILE", "FASTRTPS_DEFAULT_PROFILES_FILE")


def use_fast_discovery(env: MutableMapping[str, str]) -> None:
    """Point ``env`` at the fast-discovery profile unless a profile file is already set."""
    if not any(env.get(name) for name in _VARIABLES) and DISCOVERY_PROFILE.is_file():
        env["FASTDDS_DEFAULT_PROFILES_FILE"] = str(DISCOVERY_PROFILE)
