"""A controller on the other ROS 2 distribution commands the twin, and calls tune and apply.

The suite runs under Jazzy and under Kilted wheels (``.ci/run``); here the twin runs on the
suite's distribution and a plain-rclpy controller on the other one (its own virtualenv). Both
runs together cover Jazzy → Kilted and Kilted → Jazzy. The wheels' bootstrapper marks the
environment and sets ``LD_LIBRARY_PATH`` for its own libraries: the other venv's python must not
inherit either, or its rclpy loads the wrong libraries.
"""

from __future__ import annotations

import importlib.metadata
import json
import math
import os
import subprocess
from pathlib import Path

import pytest
import yaml

from fish_twin.model.analysis import tune
from fish_twin.model.params import FishParams
from fish_twin.model.stiffness import pes_stiffness
from fish_twin.paths import REPO_ROOT
from fish_twin.runtime.discovery import use_fast_discovery
from fish_twin.runtime.launcher import ros_env

from ..graph_process import running_graph
from ..ros_helpers import private_domain

pytestmark = [pytest.mark.ros, pytest.mark.timeout(240)]

CONTROLLER = Path(__file__).with_name("cross_distro_controller.py")


def this_distro() -> str:
    for distro, dist in (("jazzy", "ros-jazzy-rclpy"), ("kilted", "ros-rclpy"), ("kilted", "ros-kilted-rclpy")):
        try:
            importlib.metadata.version(dist)
            return distro
        except importlib.metadata.PackageNotFoundError:
            continue
    return os.environ.get("ROS_DISTRO", "sourced")


def other_python() -> tuple[str, Path] | None:
    """The other distribution's venv python, if it was made (``make install ROS_DISTRO=...``)."""
    other = {"jazzy": "kilted", "kilted": "jazzy"}.get(this_distro())
    if other is None:
        return None
    venv = REPO_ROOT / (".venv" if other == "jazzy" else f".venv-{other}")
    marker = venv / ".ros-distro"
    if not marker.is_file() or marker.read_text().strip() != other:
        return None
    return other, venv / "bin" / "python"


def clean_env(env: dict[str, str]) -> dict[str, str]:
    """``env`` for a python of another venv: without the wheels' bootstrap mark and library path."""
    return {k: v for k, v in env.items() if k not in ("_ROS_WHEELS_BOOTSTRAP_COMPLETE", "LD_LIBRARY_PATH")}


def test_a_controller_on_the_other_distribution_drives_the_twin(params: FishParams) -> None:
    found = other_python()
    if found is None:
        if os.environ.get("CI"):
            pytest.fail("CI builds both wheel sets (.ci/run): the other distribution's venv is missing")
        pytest.skip("the other distribution's venv is not installed (make install ROS_DISTRO=kilted|jazzy)")
    other, python = found
    domain = private_domain()
    k2 = float(pes_stiffness(params, 0.8e-3))
    with running_graph(domain, "--no-commander", "--param", f"tail_dynamics:pes_stiffness:={k2}",
                       "--param", f"motor_power:pes_stiffness:={k2}",
                       "--param", "motor_power:aes_thickness_mm:=0.4") as graph:
        assert graph.wait_for_line(r"all nodes ready", 60), graph.output()
        env = clean_env(ros_env(domain, isolate=True))
        # The controller's own Fast DDS generation reads its own profile variable and dialect.
        for variable in ("FASTDDS_DEFAULT_PROFILES_FILE", "FASTRTPS_DEFAULT_PROFILES_FILE"):
            env.pop(variable, None)
        env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
        use_fast_discovery(env, generation=2 if other == "jazzy" else 3)
        done = subprocess.run([str(python), str(CONTROLLER), "8"], env=env, capture_output=True, text=True,
                              timeout=120)
        assert done.returncode == 0, (done.stdout, done.stderr[-3000:])
        report = json.loads(done.stdout.strip().splitlines()[-1])
        assert f"/.venv{'' if other == 'jazzy' else '-' + other}/" in report["rclpy"]     # really the other one
        assert report["matched"] >= 1 and report["sent"] == 4000
        assert report["tune"]["success"], report["tune"]
        tuned = yaml.safe_load(report["tune"]["message"])
        offline = tune(params, 6.0, k2)
        # Stamped at publish time on another distribution, best effort, at 500 Hz: still the model's κ1*.
        assert tuned["aes_stiffness_optimal"] == pytest.approx(offline.aes_stiffness_optimal, rel=0.01)
        assert report["apply"]["success"], report["apply"]
        applied = yaml.safe_load(report["apply"]["message"])["applied_aes_stiffness"]
        assert math.isclose(applied, offline.stock_stiffness, rel_tol=1e-9)
        assert graph.stop() == 0
