"""A small client for a running twin: wait for it, read statistics, tune, apply, set parameters.

    with TwinClient(namespace="/fish") as twin:
        twin.wait_until_ready()
        stats = twin.wait_for_stats()
        report = twin.tune()          # dict parsed from the tuner's YAML
        twin.apply()

Hides services, futures and discovery waits (never fixed sleeps). Uses the environment's
ROS_DOMAIN_ID; run it in the twin's domain.
"""

from __future__ import annotations

import itertools
import os
import time
from typing import Any

import rclpy
import yaml
from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType, ParameterValue
from rcl_interfaces.srv import GetParameters, SetParameters
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.utilities import try_shutdown
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

from fish_twin.interfaces import stamp_ns
from fish_twin.live.power_window import PowerStats
from fish_twin.model.errors import FishTwinError
from fish_twin.nodes.qos import latched_qos
from fish_twin.runtime.discovery import use_fast_discovery

__all__ = ["TwinClient", "TwinError"]

RESEND_AFTER_S = (0.5, 1.0, 2.0, 4.0)   # [s] the first gaps between a call's requests (TwinClient._call)


class TwinError(FishTwinError, RuntimeError):
    """The twin did not answer, or answered with a failure."""


def _value(v: Any) -> ParameterValue:
    if isinstance(v, bool):
        return ParameterValue(type=ParameterType.PARAMETER_BOOL, bool_value=v)
    if isinstance(v, int):
        return ParameterValue(type=ParameterType.PARAMETER_INTEGER, integer_value=v)
    if isinstance(v, float):
        return ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=v)
    if isinstance(v, str):
        return ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=v)
    raise TypeError(f"unsupported parameter value {v!r}")


class TwinClient:
    """Client of the twin's tuner, statistics and parameters, in its own rclpy context."""

    def __init__(self, namespace: str = "/fish", node_name: str = "twin_client") -> None:
        self.namespace = namespace.rstrip("/")
        self._closed = False
        use_fast_discovery(os.environ)      # before the participant exists (see fish_twin.runtime.discovery)
        self._context = Context()
        rclpy.init(context=self._context)
        # No /rosout and no parameter services: nothing of this client's own to publish, and a
        # reliable writer whose readers were killed can make its destruction wait.
        self.node = Node(node_name, context=self._context, enable_rosout=False, start_parameter_services=False)
        self._executor = SingleThreadedExecutor(context=self._context)
        self._executor.add_node(self.node)
        self.stats: list[PowerStats] = []
        self.node.create_subscription(Float64MultiArray, f"{self.namespace}/motor/power_stats",
                                      self._on_stats, latched_qos(depth=1))
        self.diagnostics: dict[str, list[tuple[float, int, dict[str, str]]]] = {}
        self.node.create_subscription(DiagnosticArray, "/diagnostics", self._on_diagnostics, 50)
        self._tune: Any = self.node.create_client(Trigger, f"{self.namespace}/stiffness_tuner/tune")
        self._apply: Any = self.node.create_client(Trigger, f"{self.namespace}/stiffness_tuner/apply")

    def __enter__(self) -> TwinClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Destroy the client's node and shut its private context down (again: nothing)."""
        if self._closed:
            return
        self._closed = True
        self._executor.shutdown()
        self.node.destroy_node()
        try_shutdown(context=self._context)

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        stamp = stamp_ns(msg.header.stamp) * 1e-9
        for status in msg.status:
            entry = (stamp, int.from_bytes(status.level, "little") if isinstance(status.level, bytes)
                     else int(status.level), {kv.key: kv.value for kv in status.values})
            self.diagnostics.setdefault(status.name, []).append(entry)

    def node_status(self, node: str) -> list[tuple[float, int, dict[str, str]]]:
        """Diagnostics received from ``node`` (stamp [s], level, values), oldest first."""
        return self.diagnostics.get(f"{self.namespace}/{node}", [])

    def _on_stats(self, msg: Float64MultiArray) -> None:
        try:
            self.stats.append(PowerStats.from_list(list(msg.data)))
        except ValueError:
            pass

    def spin_until(self, predicate: Any, timeout_s: float) -> bool:
        """Spin until ``predicate()`` holds or ``timeout_s`` [s] pass; whether it held."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if predicate():
                return True
            self._executor.spin_once(timeout_sec=0.05)
        return bool(predicate())

    def wait_until_ready(self, timeout_s: float = 30.0) -> None:
        """Wait until the tuner's services are discovered."""
        ok = self.spin_until(lambda: self._tune.service_is_ready() and self._apply.service_is_ready(), timeout_s)
        if not ok:
            raise TwinError(f"stiffness_tuner services not found in {self.namespace} within {timeout_s} s")

    def wait_for_stats(self, count: int = 1, timeout_s: float = 60.0,
                       after_s: float | None = None) -> PowerStats:
        """Wait for ``count`` new windows (or one starting after time ``after_s``); return the last."""
        start = len(self.stats)

        def done() -> bool:
            fresh = self.stats[start:]
            if after_s is not None:
                fresh = [s for s in fresh if s.window_start_s >= after_s]
            return len(fresh) >= count
        if not self.spin_until(done, timeout_s):
            raise TwinError(f"no motor/power_stats window within {timeout_s} s")
        return self.stats[-1]

    def _call(self, client: Any, request: Any, timeout_s: float, attempt_s: float = 5.0) -> Any:
        """Call a service [s]: the first answer to any of the requests sent, or TwinError at ``timeout_s``.

        A request sent before the server has matched this client is lost: right after the server
        (re)starts, or while discovery is slow on a loaded machine (a respawned tuner beside the
        1 kHz graph and a recorder answered 2.7–4.5 s after it was ready). So the request is sent
        again after 0.5, 1, 2 and 4 s, then every ``attempt_s``, the earlier ones still pending: a
        slow server's answer to the first counts too. Every call this client makes is idempotent.
        """
        deadline = time.monotonic() + timeout_s
        if not self.spin_until(client.service_is_ready, timeout_s):
            raise TwinError(f"service {client.srv_name} not available")
        pending: list[Any] = []
        try:
            gaps = itertools.chain(RESEND_AFTER_S, itertools.repeat(attempt_s))
            while True:
                pending.append(client.call_async(request))
                wait = min(next(gaps), max(0.0, deadline - time.monotonic()))
                if self.spin_until(lambda: any(f.done() for f in pending), wait):
                    return next(f for f in pending if f.done()).result()
                if time.monotonic() >= deadline:
                    raise TwinError(f"service {client.srv_name} did not answer within {timeout_s} s")
        finally:
            for future in pending:
                if not future.done():
                    client.remove_pending_request(future)

    def _trigger(self, client: Any, timeout_s: float, attempt_s: float = 5.0) -> dict[str, Any]:
        response = self._call(client, Trigger.Request(), timeout_s, attempt_s)
        if not response.success:
            raise TwinError(f"{client.srv_name}: {response.message}")
        data = yaml.safe_load(response.message)
        return data if isinstance(data, dict) else {"message": response.message}

    def tune(self, timeout_s: float = 30.0) -> dict[str, Any]:
        """Call ``stiffness_tuner/tune``; the parsed YAML report."""
        return self._trigger(self._tune, timeout_s)

    def apply(self, timeout_s: float = 30.0) -> dict[str, Any]:
        """Call ``stiffness_tuner/apply``; the parsed YAML report (incl. ``applied_aes_stiffness``)."""
        return self._trigger(self._apply, timeout_s)

    def set_parameters(self, node: str, values: dict[str, Any], timeout_s: float = 10.0) -> list[tuple[bool, str]]:
        """Set parameters of ``node`` (relative to the namespace); (successful, reason) per value."""
        client: Any = self.node.create_client(SetParameters, f"{self.namespace}/{node}/set_parameters")
        try:
            req = SetParameters.Request(parameters=[ParameterMsg(name=k, value=_value(v))
                                                    for k, v in values.items()])
            result = self._call(client, req, timeout_s)
            return [(r.successful, r.reason) for r in result.results]
        finally:
            self.node.destroy_client(client)

    def get_parameters(self, node: str, names: list[str], timeout_s: float = 10.0) -> list[Any]:
        """Values of parameters ``names`` of ``node`` (relative to the namespace)."""
        client: Any = self.node.create_client(GetParameters, f"{self.namespace}/{node}/get_parameters")
        try:
            result = self._call(client, GetParameters.Request(names=names), timeout_s)
            out = []
            for v in result.values:
                out.append({ParameterType.PARAMETER_DOUBLE: v.double_value,
                            ParameterType.PARAMETER_INTEGER: v.integer_value,
                            ParameterType.PARAMETER_STRING: v.string_value,
                            ParameterType.PARAMETER_BOOL: v.bool_value}.get(v.type))
            return out
        finally:
            self.node.destroy_client(client)
