"""Helpers for ROS tests: a private domain per test, localhost discovery, bounded waits."""

from __future__ import annotations

import os
import struct
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor

from fish_twin.runtime.discovery import use_fast_discovery
from fish_twin.runtime.domains import DomainClaim, claim_domain
from fish_twin.runtime.shm_clean import clean_stuck_port_mutexes, clean_zombie_shm

from .waiting import until_done_or_stalled

__all__ = ["header_stamp_ns", "pace", "private_domain", "release_domains", "ros_context", "spin_until",
           "until_done_or_stalled"]

_CLAIMS: list[DomainClaim] = []


def private_domain() -> int:
    """A domain id for one test graph, claimed on this host (fish_twin.runtime.domains): no other
    test run, twin or ROS 2 graph on the machine uses it. Released after the test (conftest)."""
    claim = claim_domain(1, 101)
    _CLAIMS.append(claim)
    return claim.domain


def release_domains() -> None:
    """Release the domains this process claimed for the test that ended."""
    while _CLAIMS:
        _CLAIMS.pop().release()


@contextmanager
def ros_context(domain: int | None = None) -> Iterator[tuple[Context, SingleThreadedExecutor, int]]:
    """An rclpy context in its own domain with localhost-only discovery; always shut down."""
    domain = private_domain() if domain is None else domain
    saved = {k: os.environ.get(k) for k in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE",
                                            "FASTDDS_DEFAULT_PROFILES_FILE", "FASTRTPS_DEFAULT_PROFILES_FILE")}
    os.environ["ROS_DOMAIN_ID"] = str(domain)
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    use_fast_discovery(os.environ)
    clean_zombie_shm()         # a port left locked by a killed process would block this participant
    clean_stuck_port_mutexes()
    context = Context()
    rclpy.init(context=context)
    executor = SingleThreadedExecutor(context=context)
    try:
        yield context, executor, domain
    finally:
        executor.shutdown()
        for node in list(executor.get_nodes()):
            node.destroy_node()
        rclpy.try_shutdown(context=context)
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def spin_until(executor: SingleThreadedExecutor, predicate: Callable[[], Any], timeout_s: float = 10.0) -> bool:
    """Spin until ``predicate()`` is true or the timeout passes (never a fixed sleep)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        executor.spin_once(timeout_sec=0.02)
    return bool(predicate())


def header_stamp_ns(data: bytes) -> int:
    """header.stamp [ns] of a serialized (little-endian CDR) message with a std_msgs/Header first: a
    reader in the test process that only needs the stamp spares itself deserializing each message."""
    sec, nanosec = struct.unpack_from("<iI", data, 4)
    return int(sec) * 10**9 + int(nanosec)


def pace(due: float) -> None:
    """Wait until ``time.monotonic()`` reaches ``due`` by sleeping (a busy wait would take a core
    from the graph under test on a 2-core machine)."""
    delay = due - time.monotonic()
    if delay > 0:
        time.sleep(delay)
