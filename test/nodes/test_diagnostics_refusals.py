"""Refusals: every one counted, one log line per reason and second (the logger is not called per
refusal: rclpy's own throttle costs 1.1 ms a call, more than a 1 kHz flood leaves)."""

from __future__ import annotations

import pytest
from rclpy.node import Node

from fish_twin.nodes import diagnostics
from fish_twin.nodes.diagnostics import OK, Diagnostics

from ..ros_helpers import ros_context

pytestmark = pytest.mark.ros


class Lines:
    """A logger stand-in that keeps the warnings."""

    def __init__(self) -> None:
        self.lines: list[str] = []

    def warning(self, text: str, **_: object) -> None:
        self.lines.append(text)


def test_every_refusal_counts_and_each_reason_logs_once_a_second(monkeypatch: pytest.MonkeyPatch) -> None:
    with ros_context() as (context, _, _):
        node = Node("refuser", context=context)
        lines = Lines()
        monkeypatch.setattr(node, "get_logger", lambda: lines)
        diag = Diagnostics(node, lambda: (OK, "ok", {}))
        clock = [100.0]
        monkeypatch.setattr(diagnostics.time, "monotonic", lambda: clock[0])
        for k in range(2000):                       # 1 kHz for 2 s, two reasons
            clock[0] = 100.0 + k * 1e-3
            diag.refuse("empty" if k % 2 else "non_finite", f"message {k}")
        assert diag.refused == {"empty": 1000, "non_finite": 1000}
        assert [line.split(":")[0] for line in lines.lines] == ["refused (non_finite)", "refused (empty)"] * 2
        assert lines.lines[2] == "refused (non_finite): message 1000 (499 more since the last)"
        node.destroy_node()

