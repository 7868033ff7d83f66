"""One DiagnosticStatus per node on ``/diagnostics``, with refusal counters."""

from __future__ import annotations

import time
from collections import Counter
from collections.abc import Callable
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node

from fish_twin.interfaces import DIAGNOSTICS
from fish_twin.nodes.qos import qos_profile

__all__ = ["ERROR", "OK", "QOS_ERROR_S", "WARN", "Diagnostics", "Report"]

REFUSAL_LOG_S = 1.0
"""Least time between two log lines of one refusal reason [s]."""
QOS_ERROR_S = 10.0
"""How long an incompatible-QoS event keeps a node's status at ERROR [s] (rmw reports no end)."""

OK, WARN, ERROR = 0, 1, 2
"""diagnostic_msgs/DiagnosticStatus levels as ints (the message field takes a byte)."""

Report = tuple[int, str, dict[str, Any]]
"""(level, message, key-values) of a node's diagnostic report."""


class Diagnostics:
    """Publishes one DiagnosticStatus for a node on ``/diagnostics`` at ``rate_hz``.

    ``report()`` returns (level, message, key-values); refusal counters are added to the values.
    Nothing is published while the node's clock reads zero (sim time before the first /clock).
    """

    def __init__(self, node: Node, report: Callable[[], tuple[int, str, dict[str, Any]]],
                 rate_hz: float = 1.0) -> None:
        self._node = node
        self._report = report
        self.refused: Counter[str] = Counter()
        self.qos_incompatible: dict[str, tuple[str, int, float]] = {}   # "topic (role)" → (policy, count, time)
        self._reported_refusals = 0
        self._logged: dict[str, tuple[float, int]] = {}   # reason → (monotonic time logged, count then)
        self._pub = node.create_publisher(DiagnosticArray, DIAGNOSTICS.name, qos_profile(DIAGNOSTICS))
        self._timer = node.create_timer(1.0 / rate_hz, self.publish)

    def refuse(self, reason: str, detail: str) -> None:
        """Count a refused input and log why, once per ``REFUSAL_LOG_S`` per reason.

        The throttle is ours: rclpy's ``throttle_duration_sec`` inspects the caller's frame on every
        call, 1.1 ms here: a node refusing a 1 kHz stream of malformed commands spent all its time in
        the logger, and a fuzz run on a slow day saw ~10 % of them never refused (0.5 µs with this check).
        """
        self.refused[reason] += 1
        now = time.monotonic()
        last = self._logged.get(reason)
        if last is not None and now - last[0] < REFUSAL_LOG_S:
            return
        more = self.refused[reason] - last[1] - 1 if last is not None else 0
        self._logged[reason] = (now, self.refused[reason])
        suffix = f" ({more} more since the last)" if more > 0 else ""
        self._node.get_logger().warning(f"refused ({reason}): {detail}{suffix}")

    def incompatible_qos(self, topic: str, role: str, policy: str, total: int) -> None:
        """Record an incompatible-QoS event (ERROR for ``QOS_ERROR_S``) and report it at once."""
        key = f"{topic} ({role})"
        self.qos_incompatible[key] = (policy, total, time.monotonic())
        self._node.get_logger().error(f"incompatible QoS on {key}: {policy} — no data flows between them")
        self.publish()

    def publish(self) -> None:
        """Publish the node's status now (the timer calls this at ``rate_hz``)."""
        now = self._node.get_clock().now()
        if now.nanoseconds == 0:
            return
        level, message, values = self._report()
        recent = [(k, p) for k, (p, _, seen) in self.qos_incompatible.items()
                  if time.monotonic() - seen < QOS_ERROR_S]
        if recent:
            level = ERROR
            message = "incompatible QoS on " + ", ".join(f"{k}: {p}" for k, p in recent) + f"; {message}"
        for k, (p, n, _) in self.qos_incompatible.items():
            values = {**values, f"qos_incompatible {k}": f"{p} x{n}"}
        total = sum(self.refused.values())
        if total > self._reported_refusals:      # WARN while refusals keep coming
            level = max(level, WARN)
            message = f"{message}; refused {total - self._reported_refusals} input(s) since last report"
        self._reported_refusals = total
        if self.refused:
            values = {**values, **{f"refused_{k}": v for k, v in sorted(self.refused.items())},
                      "refused_total": sum(self.refused.values())}
        status = DiagnosticStatus(level=bytes([level]),
                                  name=f"{self._node.get_namespace().rstrip('/')}/{self._node.get_name()}",
                                  message=message, hardware_id="fish_twin",
                                  values=[KeyValue(key=k, value=_fmt(v)) for k, v in values.items()])
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = now.to_msg()
        self._pub.publish(msg)


def _fmt(v: Any) -> str:
    return f"{v:.6g}" if isinstance(v, float) else str(v)
