"""The launcher's environment: private domain, localhost discovery, the fast-discovery profile."""

from __future__ import annotations

import xml.etree.ElementTree as ET

from fish_twin.discovery import DISCOVERY_PROFILE, use_fast_discovery
from fish_twin.launcher import ros_env


def test_profile_is_a_fast_dds_participant_profile() -> None:
    ns = {"d": "http://www.eprosima.com"}
    root = ET.parse(DISCOVERY_PROFILE).getroot()
    participant = root.find("d:profiles/d:participant", ns)
    assert participant is not None and participant.get("is_default_profile") == "true"
    lease = participant.find("d:rtps/d:builtin/d:discovery_config/d:leaseAnnouncement/d:nanosec", ns)
    assert lease is not None and 0 < int(lease.text or "0") < 1_000_000_000


def test_children_get_isolation_and_the_profile(monkeypatch) -> None:
    monkeypatch.delenv("FASTDDS_DEFAULT_PROFILES_FILE", raising=False)
    monkeypatch.delenv("FASTRTPS_DEFAULT_PROFILES_FILE", raising=False)
    env = ros_env(42, isolate=True)
    assert env["ROS_DOMAIN_ID"] == "42" and env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    assert env["FASTDDS_DEFAULT_PROFILES_FILE"] == str(DISCOVERY_PROFILE)


def test_a_users_own_profile_is_kept() -> None:
    env = {"FASTRTPS_DEFAULT_PROFILES_FILE": "/etc/my_dds.xml"}
    use_fast_discovery(env)
    assert "FASTDDS_DEFAULT_PROFILES_FILE" not in env
    env = {"FASTDDS_DEFAULT_PROFILES_FILE": "/etc/my_dds.xml"}
    use_fast_discovery(env)
    assert env["FASTDDS_DEFAULT_PROFILES_FILE"] == "/etc/my_dds.xml"
