"""The launcher's environment: private domain, localhost-only discovery, the fast-discovery
profiles — and that "localhost only" holds for a running node (every UDP socket on 127.0.0.1)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from fish_twin.runtime.discovery import (
    DISCOVERY_PROFILE,
    LOCALHOST_PROFILE,
    LOCALHOST_PROFILE_V2,
    describe_discovery,
    fast_dds_generation,
    profile_without_shared_memory,
    use_fast_discovery,
    without_shared_memory,
)
from fish_twin.runtime.launcher import ros_env

pytestmark = pytest.mark.ros

NS = {"d": "http://www.eprosima.com"}


@pytest.mark.parametrize("profile", [DISCOVERY_PROFILE, LOCALHOST_PROFILE])
def test_profiles_announce_fast(profile: Path) -> None:
    root = ET.parse(profile).getroot()
    participant = root.find("d:profiles/d:participant", NS)
    assert participant is not None and participant.get("is_default_profile") == "true"
    lease = participant.find("d:rtps/d:builtin/d:discovery_config/d:leaseAnnouncement/d:nanosec", NS)
    assert lease is not None and 0 < int(lease.text or "0") < 1_000_000_000


def test_localhost_profile_keeps_udp_on_loopback() -> None:
    root = ET.parse(LOCALHOST_PROFILE).getroot()
    rtps = root.find("d:profiles/d:participant/d:rtps", NS)
    assert rtps is not None and rtps.findtext("d:useBuiltinTransports", namespaces=NS) == "false"
    transports = {t.findtext("d:type", namespaces=NS): t
                  for t in root.findall("d:profiles/d:transport_descriptors/d:transport_descriptor", NS)}
    assert set(transports) == {"SHM", "UDPv4"}
    udp = transports["UDPv4"]
    assert [a.text for a in udp.findall("d:interfaceWhiteList/d:address", NS)] == ["127.0.0.1"]
    addresses = [a.text for a in rtps.iter("{http://www.eprosima.com}address")]
    assert addresses and set(addresses) == {"127.0.0.1"}
    assert rtps.find("d:builtin/d:metatrafficMulticastLocatorList", NS) is None


def test_children_get_isolation_and_the_localhost_profile(monkeypatch) -> None:
    monkeypatch.delenv("FASTDDS_DEFAULT_PROFILES_FILE", raising=False)
    monkeypatch.delenv("FASTRTPS_DEFAULT_PROFILES_FILE", raising=False)
    env = ros_env(42, isolate=True)
    assert env["ROS_DOMAIN_ID"] == "42"
    # The profile confines discovery to 127.0.0.1; rmw must not replace its transports.
    if fast_dds_generation() >= 3:                                                 # Kilted
        assert env["FASTDDS_DEFAULT_PROFILES_FILE"] == str(LOCALHOST_PROFILE)
    else:                                                                          # Jazzy
        assert env["FASTRTPS_DEFAULT_PROFILES_FILE"] == str(LOCALHOST_PROFILE_V2)
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "SYSTEM_DEFAULT"
    assert describe_discovery(env).startswith("localhost only")


def test_without_isolation_only_the_announcements_change(monkeypatch) -> None:
    monkeypatch.delenv("FASTDDS_DEFAULT_PROFILES_FILE", raising=False)
    monkeypatch.delenv("FASTRTPS_DEFAULT_PROFILES_FILE", raising=False)
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "SUBNET")
    env = ros_env(None, isolate=False)
    variable = "FASTDDS_DEFAULT_PROFILES_FILE" if fast_dds_generation() >= 3 else "FASTRTPS_DEFAULT_PROFILES_FILE"
    assert env[variable] == str(DISCOVERY_PROFILE)
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "SUBNET"


def test_a_users_own_profile_is_kept() -> None:
    env = {"FASTRTPS_DEFAULT_PROFILES_FILE": "/etc/my_dds.xml", "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    use_fast_discovery(env)
    assert "FASTDDS_DEFAULT_PROFILES_FILE" not in env and env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    env = {"FASTDDS_DEFAULT_PROFILES_FILE": "/etc/my_dds.xml"}
    use_fast_discovery(env)
    assert env["FASTDDS_DEFAULT_PROFILES_FILE"] == "/etc/my_dds.xml"


def _udp_sockets(pid: int) -> list[tuple[str, int]]:
    """(address, port) of every UDP socket the process holds, from /proc."""
    inodes = set()
    for fd in os.listdir(f"/proc/{pid}/fd"):
        try:
            target = os.readlink(f"/proc/{pid}/fd/{fd}")
        except OSError:
            continue
        if target.startswith("socket:["):
            inodes.add(target[8:-1])
    out = []
    for table in ("/proc/net/udp", "/proc/net/udp6"):
        with open(table) as fh:
            for line in fh.readlines()[1:]:
                cols = line.split()
                if cols[9] in inodes:
                    hex_ip, hex_port = cols[1].split(":")
                    if table.endswith("6"):
                        ip = "ipv6:" + hex_ip
                    else:
                        ip = ".".join(str(int(hex_ip[i:i + 2], 16)) for i in (6, 4, 2, 0))
                    out.append((ip, int(hex_port, 16)))
    return out


@pytest.mark.timeout(60)
def test_an_isolated_node_listens_only_on_loopback(monkeypatch) -> None:
    monkeypatch.delenv("FASTDDS_DEFAULT_PROFILES_FILE", raising=False)
    monkeypatch.delenv("FASTRTPS_DEFAULT_PROFILES_FILE", raising=False)
    env = ros_env(None, isolate=True)
    proc = subprocess.Popen([sys.executable, "-m", "fish_twin.nodes.stiffness_tuner"], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        assert proc.stdout is not None
        deadline = time.monotonic() + 30
        for line in proc.stdout:
            if "ready:" in line or time.monotonic() > deadline:
                break
        sockets = _udp_sockets(proc.pid)
    finally:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    assert sockets, "the node holds no UDP socket"
    assert {ip for ip, _ in sockets} == {"127.0.0.1"}, sockets     # rmw's own LOCALHOST binds 0.0.0.0


def test_the_two_profile_dialects_say_the_same() -> None:
    # One profile, two spellings: Fast DDS 2.x rejects a whole file for an element it does not know.
    def elements(path) -> list[tuple[str, str]]:
        root = ET.parse(path).getroot()
        return [(e.tag.split("}")[-1].replace("heartbeatPeriod", "heartbeat_period"), (e.text or "").strip())
                for e in root.iter()]
    assert elements(LOCALHOST_PROFILE) == elements(LOCALHOST_PROFILE_V2)
    assert "heartbeatPeriod" in LOCALHOST_PROFILE_V2.read_text()
    assert "heartbeatPeriod" not in LOCALHOST_PROFILE.read_text()


@pytest.mark.parametrize(("generation", "variable", "profile"), [
    (3, "FASTDDS_DEFAULT_PROFILES_FILE", LOCALHOST_PROFILE),
    (2, "FASTRTPS_DEFAULT_PROFILES_FILE", LOCALHOST_PROFILE_V2)])
def test_each_fast_dds_generation_gets_only_its_own_variable(generation: int, variable: str, profile) -> None:
    # Kilted's rmw also honours FASTRTPS_DEFAULT_PROFILES_FILE and rejects the 2.x dialect: one variable only.
    env = {"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    use_fast_discovery(env, generation=generation)
    assert env == {"ROS_AUTOMATIC_DISCOVERY_RANGE": "SYSTEM_DEFAULT", variable: str(profile)}


def test_the_fast_dds_generation_follows_the_distribution(monkeypatch) -> None:
    for distro, generation in (("jazzy", 2), ("humble", 2), ("kilted", 3), ("lyrical", 3)):
        monkeypatch.setenv("ROS_DISTRO", distro)
        assert fast_dds_generation() == generation



@pytest.mark.parametrize("profile", [LOCALHOST_PROFILE, LOCALHOST_PROFILE_V2])
def test_a_replacement_for_a_killed_node_gets_the_profile_without_shared_memory(profile: Path, tmp_path: Path) -> None:
    variable = "FASTDDS_DEFAULT_PROFILES_FILE" if profile == LOCALHOST_PROFILE else "FASTRTPS_DEFAULT_PROFILES_FILE"
    env = {variable: str(profile), "ROS_DOMAIN_ID": "7"}
    out = without_shared_memory(env, tmp_path)
    assert env == {variable: str(profile), "ROS_DOMAIN_ID": "7"}          # the graph's own is unchanged
    assert out["FASTDDS_BUILTIN_TRANSPORTS"] == "UDPv4" and out["ROS_DOMAIN_ID"] == "7"
    written = Path(out[variable])
    assert written.parent == tmp_path
    root = ET.parse(written).getroot()
    used = [t.text for t in root.findall("d:profiles/d:participant/d:rtps/d:userTransports/d:transport_id", NS)]
    assert used == ["fish_twin_udp_localhost"]
    # Everything else is the profile's own: only that one line went.
    original = profile.read_text(encoding="utf-8").splitlines()
    assert [line for line in original if line not in written.read_text(encoding="utf-8").splitlines()] == \
        ["          <transport_id>fish_twin_shm</transport_id>"]
    assert without_shared_memory(env, tmp_path)[variable] == str(written)   # written once, reused


def test_a_users_own_profile_is_kept_for_a_replacement_too(tmp_path: Path) -> None:
    env = {"FASTDDS_DEFAULT_PROFILES_FILE": "/etc/my_dds.xml"}
    out = without_shared_memory(env, tmp_path)
    assert out["FASTDDS_DEFAULT_PROFILES_FILE"] == "/etc/my_dds.xml" and out["FASTDDS_BUILTIN_TRANSPORTS"] == "UDPv4"
    assert not list(tmp_path.iterdir())


def test_a_profile_without_one_shm_use_is_refused() -> None:
    with pytest.raises(ValueError, match="found 0"):
        profile_without_shared_memory(DISCOVERY_PROFILE.read_text(encoding="utf-8"))
