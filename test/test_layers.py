"""The house plan holds: imports run downwards only, and the model and live layers stay ROS-free.

And the test plan: a test module that brings up rclpy or the launcher is marked ``ros`` (`make
test` runs the others in parallel, then these one at a time: a graph never runs beside another test)."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "src" / "fish_twin"
TESTS = ROOT / "test"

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


def _dotted(path: Path) -> str:
    rel = path.relative_to(PACKAGE.parent if path.is_relative_to(PACKAGE) else ROOT).with_suffix("")
    parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
    return ".".join(parts)


def _eager(tree: ast.AST) -> list[ast.AST]:
    """The nodes of a module run when it is imported: function bodies left out."""
    out, todo = [], [tree]
    while todo:
        node = todo.pop()
        out.append(node)
        todo += [c for c in ast.iter_child_nodes(node) if not isinstance(c, ast.FunctionDef | ast.AsyncFunctionDef)]
    return out


def _all_imports(path: Path, lazy: bool) -> set[str]:
    """The modules ``path`` imports when imported (``lazy``: also inside its functions), resolved:
    ``from a import b`` gives ``a`` and ``a.b`` (b may be a module), relative imports included."""
    name = _dotted(path)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    tree = ast.parse(path.read_text(encoding="utf-8"))
    found: set[str] = set()
    for node in ast.walk(tree) if lazy else _eager(tree):
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            base = package.split(".")[: len(package.split(".")) - node.level + 1] if node.level else []
            module = ".".join([*base, *([node.module] if node.module else [])])
            found |= {module} | {f"{module}.{a.name}" for a in node.names}
    return found


SOURCES = {_dotted(p): p for p in [*PACKAGE.rglob("*.py"), *TESTS.rglob("*.py")]}


# What starts ROS 2 in other processes: the launcher (and the tests' graph helper around it).
_STARTS_ROS = frozenset({"rclpy", "fish_twin.runtime.launcher", "test.graph_process"})
_MEMO: dict[tuple[frozenset[str], str], bool] = {}


def _reaches(name: str, targets: frozenset[str]) -> bool:
    """Whether importing ``name`` imports one of ``targets`` (or a submodule), through fish_twin's
    and the tests' own modules, each package's ``__init__`` included; imports inside functions run
    only when called."""
    parts = name.split(".")
    for module in (".".join(parts[:k]) for k in range(1, len(parts) + 1)):
        if module in targets:
            return True
        key = (targets, module)
        if module in SOURCES and key not in _MEMO:
            _MEMO[key] = False                 # an import cycle adds nothing
            _MEMO[key] = any(_reaches(n, targets) for n in _all_imports(SOURCES[module], lazy=False))
        if _MEMO.get(key, False):
            return True
    return False


def _brings_up_ros(name: str) -> bool:
    """Whether importing ``name`` imports rclpy or the launcher."""
    return _reaches(name, _STARTS_ROS)


TEST_MODULES = sorted(TESTS.rglob("test_*.py"))


def _marked_ros(path: Path) -> bool:
    for node in ast.parse(path.read_text(encoding="utf-8")).body:
        if isinstance(node, ast.Assign) and any(isinstance(t, ast.Name) and t.id == "pytestmark" for t in node.targets):
            return "pytest.mark.ros" in ast.unparse(node.value)
    return False


@pytest.mark.parametrize("path", TEST_MODULES, ids=lambda p: str(p.relative_to(TESTS)))
def test_a_test_module_that_brings_up_ros_is_marked_ros(path: Path) -> None:
    # its own imports inside test functions count: they run in the test
    ros = any(_brings_up_ros(n) for n in _all_imports(path, lazy=True) | {_dotted(path)})
    assert ros <= _marked_ros(path), f"{path.name} brings up ROS 2: add `pytestmark = pytest.mark.ros`"


def test_the_ros_check_sees_through_helpers_and_packages() -> None:
    assert _brings_up_ros("test.test_graph")            # via .graph_process / fish_twin.client
    assert _brings_up_ros("fish_twin.nodes.lockstep")
    assert not _brings_up_ros("fish_twin.model.dynamics")
    assert not _brings_up_ros("test.model.test_dynamics")


# The nodes on the command → power chain need no optimiser and no compiled kernel: importing
# scipy.optimize and numba (through model.stiffness or model.design) cost motor_power and the
# reel commander ~2 s of start-up each, and every graph start waited for them.
LIGHT_NODES = ["fish_twin.nodes.tail_dynamics", "fish_twin.nodes.motor_power", "fish_twin.nodes.reel_commander",
               "fish_twin.nodes.bag_recorder", "fish_twin.nodes.bag_player"]
HEAVY = frozenset({"scipy", "numba", "fish_twin.model.steady_state", "fish_twin.model.stiffness",
                   "fish_twin.model.design", "fish_twin.model.analysis"})


@pytest.mark.parametrize("name", LIGHT_NODES)
def test_the_chains_nodes_start_without_scipy_or_the_solver(name: str) -> None:
    assert not _reaches(name, HEAVY), f"{name} imports scipy, numba or the steady-state solver at start-up"


def test_the_import_check_sees_the_solver_behind_a_model_module() -> None:
    assert _reaches("fish_twin.nodes.stiffness_tuner", HEAVY)
    assert _reaches("fish_twin.model.mission_profile", frozenset({"fish_twin.model.mission"}))
    assert not _reaches("fish_twin.model.spine", HEAVY)
