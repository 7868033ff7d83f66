"""Helpers shared by the benchmark scripts: process CPU time, the JSON report, the graph runner,
a base commit's worktree.

The graph runner is a test helper (``test/graph_process.py``): the repository root goes on
``sys.path`` so that the benchmarks use the same one.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from test.graph_process import alive, running_graph

ROOT = Path(__file__).resolve().parents[1]

__all__ = ["alive", "base_worktree", "cpu_seconds", "running_graph", "save_report"]

TICKS = os.sysconf("SC_CLK_TCK")


def cpu_seconds(pid: int) -> float:
    """User + system CPU seconds of process ``pid`` so far (from /proc)."""
    with open(f"/proc/{pid}/stat") as fh:
        fields = fh.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / TICKS


def save_report(report: dict[str, Any], path: str | None) -> None:
    if path:
        with open(path, "w", encoding="utf-8") as fh:
            json.dump(report, fh, indent=2)


@contextmanager
def base_worktree(commit: str) -> Iterator[Path]:
    """A detached git worktree of ``commit`` (the "before" of a side-by-side run), in a temporary
    directory; on exit the worktree is removed from git and the directory from disk.

    Both trees are byte-compiled first, the base's and this one's: a fresh checkout otherwise
    pays for compiling every module on its first import (measured: the stiffness tuner's import
    3.09 s against 1.45 s for the same commit, in the first round), and where the environment sets
    PYTHONDONTWRITEBYTECODE, on every import (docs/performance.md).
    """
    with tempfile.TemporaryDirectory(prefix="fish_twin_base_") as tmp:
        tree = Path(tmp) / "tree"
        subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(tree), commit], check=True,
                       capture_output=True)
        try:
            for root in (tree, ROOT):
                subprocess.run([sys.executable, "-m", "compileall", "-q", str(root / "src"), str(root / "test")],
                               check=True, capture_output=True)
            yield tree
        finally:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(tree)], check=False,
                           capture_output=True)
