"""Helpers shared by the benchmark scripts: process CPU time, the JSON report, the graph runner.

The graph runner is a test helper (``test/graph_process.py``): the repository root goes on
``sys.path`` so that the benchmarks use the same one.
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from test.graph_process import alive, running_graph

__all__ = ["alive", "cpu_seconds", "running_graph", "save_report"]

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
