"""Shared fixtures: the default parameter set and small helpers."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest

from fish_twin.model.params import FishParams, load_params

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "config"


@pytest.fixture(autouse=True)
def _release_claimed_domains() -> Iterator[None]:
    """Every domain a test claimed (ros_helpers.private_domain) is free again once it ends."""
    yield
    from .ros_helpers import release_domains

    release_domains()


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
