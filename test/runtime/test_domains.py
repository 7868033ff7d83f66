"""Domain ids claimed on the host: never one another process of ours holds, never one in use."""

from __future__ import annotations

import signal
import socket
import subprocess
import sys
from contextlib import ExitStack
from pathlib import Path

import pytest
import rclpy

from fish_twin.runtime import launcher
from fish_twin.runtime.domains import claim_domain, domain_in_use, metatraffic_port

from ..ros_helpers import ros_context

pytestmark = pytest.mark.ros


def quiet_domains() -> tuple[int, int]:
    """Domain ids whose metatraffic ports all lie above the kernel's ephemeral port range.

    Below it, any socket bound to port 0 may land on a participant's port: each Fast DDS
    participant binds two such senders (37593 and 45494 for one here), and a local make test
    once found one of the first nine ports of its 2xx domain bound with our participant at
    p >= 9. Linux's default range ends at 60999: ids 215..232.
    """
    try:
        high = int(Path("/proc/sys/net/ipv4/ip_local_port_range").read_text().split()[1])
    except (OSError, IndexError, ValueError):
        high = 60999
    low = max(0, -(-(high + 1 - metatraffic_port(0, 0)) // 250))
    if low > 225:
        pytest.skip(f"the ephemeral port range reaches {high}: no domain above it")
    return low, 232


def test_a_claimed_domain_is_not_claimed_again_until_released(tmp_path: Path) -> None:
    free = claim_domain(200, 232)           # a domain nobody uses, for the rest of the test
    d = free.domain
    free.release()
    first = claim_domain(d, d, lock_dir=tmp_path)
    with pytest.raises(RuntimeError, match=f"no free ROS domain id in {d}..{d}"):
        claim_domain(d, d, lock_dir=tmp_path)
    first.release()
    first.release()                          # idempotent
    claim_domain(d, d, lock_dir=tmp_path).release()


def test_a_domain_with_a_bound_metatraffic_port_is_in_use(tmp_path: Path) -> None:
    claim = claim_domain(*quiet_domains())
    d = claim.domain
    assert metatraffic_port(0, 0) == 7410 and metatraffic_port(1, 2) == 7664      # RTPS PB + DG·d + d1 + PG·p
    assert not domain_in_use(d)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", metatraffic_port(d, 3)))                           # participant 3 of a foreign graph
        assert domain_in_use(d)
        with pytest.raises(RuntimeError):
            claim_domain(d, d, lock_dir=tmp_path / "other")                     # our lock is not the only check
    assert not domain_in_use(d)
    claim.release()


@pytest.mark.timeout(60)
def test_a_ros_participant_makes_its_domain_in_use() -> None:
    # The port formula as this distribution's Fast DDS binds it (both wheel sets in CI). Fast DDS
    # numbers participants per process across domains: with 9 held elsewhere, ours is p = 9 or more.
    claim, others = claim_domain(*quiet_domains()), [claim_domain(150, 199) for _ in range(9)]
    try:
        with ExitStack() as stack:
            nodes = []                      # rmw creates a context's participant with its first node
            for k, other in enumerate(others):
                ctx = stack.enter_context(ros_context(other.domain))[0]
                nodes.append(rclpy.create_node(f"elsewhere_{k}", context=ctx))
            context, _, d = stack.enter_context(ros_context(claim.domain))
            nodes.append(rclpy.create_node("domain_probe", context=context))
            assert domain_in_use(d)
            assert not domain_in_use(d, participants=9)          # not among the first nine ports
            for node in nodes:
                node.destroy_node()
    finally:
        for c in (claim, *others):
            c.release()


@pytest.mark.timeout(60)
def test_a_killed_holder_leaves_its_domain_free(tmp_path: Path) -> None:
    code = ("import time; from pathlib import Path; from fish_twin.runtime.domains import claim_domain; "
            f"c = claim_domain(200, 232, lock_dir=Path({str(tmp_path)!r})); print(c.domain, flush=True); "
            "time.sleep(60)")
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout is not None
        d = int(proc.stdout.readline())
        with pytest.raises(RuntimeError):
            claim_domain(d, d, lock_dir=tmp_path)
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait(10)
    claim_domain(d, d, lock_dir=tmp_path).release()                              # the kernel dropped its lock


def test_the_launchers_default_domains_differ_and_are_held(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("FASTDDS_DEFAULT_PROFILES_FILE", raising=False)
    monkeypatch.delenv("FASTRTPS_DEFAULT_PROFILES_FILE", raising=False)
    held = len(launcher._HELD)
    try:
        a = int(launcher.ros_env(None, isolate=True)["ROS_DOMAIN_ID"])
        b = int(launcher.ros_env(None, isolate=True)["ROS_DOMAIN_ID"])
        assert a != b and 10 <= min(a, b) and max(a, b) <= 101
        with pytest.raises(RuntimeError):
            claim_domain(a, a)
    finally:
        while len(launcher._HELD) > held:
            launcher._HELD.pop().release()


def test_the_highest_domain_is_probed_only_where_its_ports_exist() -> None:
    # 7400 + 250·232 + 10 + 2·p passes 65535 at p = 63: those participants cannot exist.
    assert metatraffic_port(232, 62) <= 65535 < metatraffic_port(232, 63)
    domain_in_use(232)                       # no OverflowError (a claim in 200..232 drew 232 once)


def test_a_bad_range_is_refused() -> None:
    with pytest.raises(ValueError, match="expected 0 <= low <= high <= 232"):
        claim_domain(50, 40)
    with pytest.raises(ValueError):
        claim_domain(0, 233)
