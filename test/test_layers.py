"""The house plan holds: imports run downwards only, and the model and live layers stay ROS-free."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "src" / "fish_twin"

# What each layer may import from fish_twin (besides itself); "paths" and "interfaces" are leaves.
ALLOWED = {
    "model": {"paths"},
    "calibration": {"model", "paths"},
    "live": {"model", "paths", "interfaces"},
    "interfaces": set(),
    "paths": set(),
    "nodes": {"model", "live", "interfaces", "paths", "runtime", "bag"},
    "bag": {"model", "live", "calibration", "interfaces", "paths", "runtime"},
    "runtime": {"model", "live", "interfaces", "paths", "bag", "client"},
    "client": {"model", "live", "interfaces", "paths", "runtime", "nodes"},
    "cli": {"model", "live", "calibration", "interfaces", "paths", "bag", "runtime"},
}
ROS = ("rclpy", "std_msgs", "sensor_msgs", "geometry_msgs", "std_srvs", "diagnostic_msgs", "rcl_interfaces",
       "rosgraph_msgs", "builtin_interfaces", "rosbags", "mcap")


def _layer(path: Path) -> str:
    rel = path.relative_to(PACKAGE)
    return rel.parts[0] if len(rel.parts) > 1 else rel.stem


def _imports(path: Path) -> list[str]:
    names = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            names += [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.append(node.module)
    return names


MODULES = sorted(p for p in PACKAGE.rglob("*.py") if p.name != "__init__.py" or p.parent != PACKAGE)


@pytest.mark.parametrize("path", MODULES, ids=lambda p: str(p.relative_to(PACKAGE)))
def test_imports_run_downwards(path: Path) -> None:
    layer = _layer(path)
    assert layer in ALLOWED, f"{path}: unknown layer {layer!r}: add it to the house plan"
    for name in _imports(path):
        parts = name.split(".")
        if parts[0] == "fish_twin" and len(parts) > 1:
            assert parts[1] == layer or parts[1] in ALLOWED[layer], f"{path} imports {name} (upwards)"
        if layer in ("model", "live", "calibration", "interfaces", "paths"):
            assert parts[0] not in ROS, f"{path} imports {name}: the {layer} layer stays ROS-free"
