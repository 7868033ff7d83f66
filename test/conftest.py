"""Shared fixtures: the default parameter set and small helpers."""

from __future__ import annotations

import faulthandler
import os
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from fish_twin.model.params import FishParams, load_params

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "config"


HARD_TIMEOUT_MARGIN_S = 60.0
"""Seconds past a test's pytest-timeout at which faulthandler ends the run (see below)."""

HARD_TIMEOUT_DIR = ROOT / ".pytest_cache" / "hard-timeout"
"""Where a hard timeout's tracebacks go, one file per test process (`make test` prints them)."""

_hard_timeout_log: list[Any] = []


def _hard_timeout_file() -> Any:
    """This process's file for the watchdog's tracebacks (opened once, emptied for each test)."""
    if not _hard_timeout_log:
        HARD_TIMEOUT_DIR.mkdir(parents=True, exist_ok=True)
        _hard_timeout_log.append(open(HARD_TIMEOUT_DIR / f"{os.getpid()}.txt", "w+"))
    return _hard_timeout_log[0]


@pytest.fixture(autouse=True)
def _hard_timeout(request: pytest.FixtureRequest) -> Iterator[None]:
    """End the whole run, with every thread's traceback, if a test outlives its timeout by a minute.

    pytest-timeout needs the GIL, and a thread blocked in rclpy holds it: a Fast DDS 2.14 deadlock
    (rcl_publisher_fini → ResourceEvent::unregister_timer, against PDP::removeWriterProxyData on a
    receive thread; eProsima/Fast-DDS#6502) hung `make test` for 18 minutes past the 240 s timeout of
    test_kill_9_and_respawn. faulthandler's watchdog is a C thread that needs no GIL; the graph's
    launcher stops its nodes when the test process dies (test/graph_process.py). Its tracebacks go
    to a file: pytest captures file descriptor 2 during a test, and a process that ends there
    takes what it wrote with it (a clean CI run ended so, in the same test, with no output).
    """
    marker = request.node.get_closest_marker("timeout")
    limit = float(marker.args[0]) if marker and marker.args else float(request.config.getini("timeout") or 120)
    log = _hard_timeout_file()
    log.seek(0)
    log.truncate()
    log.write(f"hard timeout: {request.node.nodeid} ran {HARD_TIMEOUT_MARGIN_S:.0f} s past its "
              f"{limit:.0f} s timeout; every thread:\n")
    log.flush()
    faulthandler.dump_traceback_later(limit + HARD_TIMEOUT_MARGIN_S, exit=True, file=log)
    yield
    faulthandler.cancel_dump_traceback_later()
    log.seek(0)
    log.truncate()


_DDS_ENV = ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE", "FASTDDS_DEFAULT_PROFILES_FILE",
            "FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_BUILTIN_TRANSPORTS")


@pytest.fixture(autouse=True)
def _restore_dds_environment() -> Iterator[None]:
    """Each test starts from the run's DDS environment: TwinClient sets a profile variable in
    os.environ for its process (before its participant exists), which no monkeypatch undoes, and a
    later test's graph then ran with that profile instead of the one its own settings choose."""
    saved = {k: os.environ.get(k) for k in _DDS_ENV}
    yield
    for k, v in saved.items():
        if v is None:
            os.environ.pop(k, None)
        else:
            os.environ[k] = v


@pytest.fixture(autouse=True)
def _release_claimed_domains() -> Iterator[None]:
    """Every domain a test claimed (ros_helpers.private_domain) is free again once it ends."""
    yield
    helpers = sys.modules.get(f"{__package__}.ros_helpers")
    if helpers is not None:
        helpers.release_domains()


@pytest.fixture
def domain(monkeypatch: pytest.MonkeyPatch) -> int:
    """A private ROS domain for a graph test, set in this process's environment (the client's too)."""
    from .ros_helpers import private_domain

    d = private_domain()
    monkeypatch.setenv("ROS_DOMAIN_ID", str(d))
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    return d


@pytest.fixture(scope="session")
def params() -> FishParams:
    return load_params(CONFIG / "fish.yaml")


@pytest.fixture(scope="session")
def reactive_params() -> FishParams:
    """The shipped default is the morison_reactive variant (chosen by cross-validation)."""
    p = load_params(CONFIG / "fish.yaml")
    assert p.model.hydrodynamics.value == "morison_reactive"
    return p


@pytest.fixture(scope="session")
def morison_params() -> FishParams:
    """The printed model (hydrodynamics: morison), shipped as an option."""
    return load_params(CONFIG / "fish_printed_model.yaml")


@pytest.fixture(scope="session")
def md8_params() -> FishParams:
    """MODEL.md §8's values (the printed model's published start), kept in config/start/."""
    return load_params(CONFIG / "start" / "fish_model_md8.yaml")


@pytest.fixture(scope="session")
def md9_params() -> FishParams:
    """MODEL.md §9's values for hydrodynamics: morison_reactive, kept in config/start/."""
    return load_params(CONFIG / "start" / "fish_model_md9.yaml")


def drag_free(p: FishParams) -> FishParams:
    """The same fish with every drag and reactive force off."""
    return p.replace(**{
        "aes_link.normal_drag_area": 0.0, "aes_link.tangential_drag_area": 0.0,
        "fin_link.normal_drag_area": 0.0, "fin_link.tangential_drag_area": 0.0,
        "reactive.trailing_edge_added_mass": 0.0,
    })
