"""What every fish_twin node shares: QoS profiles, validated parameters, diagnostics, main().

Parameters are declared from :class:`ParamSpec` with descriptors (range, unit in the
description); a set that fails validation is refused with a reason, logged, counted in
``/diagnostics``, and the old value stays.
"""

from __future__ import annotations

import math
import sys
import time
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    ParameterType,
    SetParametersResult,
)
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from fish_twin.model.params import FishParams, load_params
from fish_twin.runtime.stop_signals import record_stop_signals

__all__ = [
    "ERROR",
    "OK",
    "WARN",
    "Diagnostics",
    "ParamSpec",
    "TwinNode",
    "latched_qos",
    "reliable_qos",
    "run_node",
    "s_to_stamp",
]

OK, WARN, ERROR = 0, 1, 2
"""diagnostic_msgs/DiagnosticStatus levels as ints (the message field takes a byte)."""


def reliable_qos(depth: int = 5000) -> QoSProfile:
    """Reliable, volatile, keep-last ``depth``: a 1 kHz stream survives a 5 s stall of its reader
    (1 s at 5x real time)."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


def latched_qos(depth: int = 1) -> QoSProfile:
    """Reliable, transient-local: late joiners get the last ``depth`` messages."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)


def create_draining_subscription(node: Node, msg_type: Any, topic: str, callback: Callable[[Any], None],
                                 qos: QoSProfile, max_batch: int = 50, raw: bool = False) -> Any:
    """A subscription whose callback also takes every message already queued behind the first.

    Each executor wake-up costs far more than handling a message here (~0.5 ms on a busy
    2-core machine); when messages queue up, one wake-up serves up to ``max_batch`` of them, so
    a node keeps up at 1 kHz instead of falling behind, and a node with two busy subscriptions
    still alternates between them. Order within a topic is preserved.
    """
    holder: list[Any] = []
    guarded_callback = guarded(node, callback)

    def on_message(msg: Any) -> None:
        guarded_callback(msg)
        sub = holder[0]
        for _ in range(max_batch):
            try:
                with sub.handle:
                    taken = sub.handle.take_message(sub.msg_type, sub.raw)
            except Exception:
                return
            if taken is None:
                return
            guarded_callback(taken[0])

    holder.append(node.create_subscription(msg_type, topic, on_message, qos, raw=raw))
    return holder[0]


def guarded(node: Node, callback: Callable[..., Any]) -> Callable[..., Any]:
    """``callback`` that never takes the node down: an unexpected exception is logged and
    counted as a refused input (``internal_error``), and the node goes on."""
    def run(*args: Any) -> Any:
        try:
            return callback(*args)
        except Exception as exc:
            if not node.context.ok():
                return None    # the node is stopping: rclpy calls fail, nothing to report
            diagnostics = getattr(node, "diagnostics", None)
            if diagnostics is not None:
                diagnostics.refuse("internal_error", f"{type(exc).__name__}: {exc}")
            else:
                node.get_logger().error(f"callback failed: {type(exc).__name__}: {exc}")
            return None
    return run


class StampOrigin:
    """Seconds since a node's first stamp, from integer nanoseconds.

    Epoch stamps as float seconds (~1.8e9 s) resolve only ~0.24 µs, a 2.4e-4 error on a 1 ms
    step; the model therefore sees times relative to the first stamp it was given.
    """

    def __init__(self) -> None:
        self.origin_ns: int | None = None

    def seconds(self, stamp: Any) -> float:
        ns = int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)
        if self.origin_ns is None:
            self.origin_ns = ns - ns % 1_000_000_000
        return (ns - self.origin_ns) * 1e-9

    def absolute(self, t: float) -> float:
        """Back to seconds since the clock's epoch (for reports)."""
        return t + (self.origin_ns or 0) * 1e-9

    def text(self, t: float | None) -> str:
        """``t`` (relative s, or None) as absolute seconds for a log line."""
        return "none" if t is None else f"{self.absolute(t):.6f} s"


def s_to_stamp(t: float, msg_stamp: Any) -> Any:
    """Write seconds ``t`` into a builtin_interfaces/Time (in place) and return it."""
    ns = round(t * 1e9)
    msg_stamp.sec, msg_stamp.nanosec = divmod(ns, 1_000_000_000)
    return msg_stamp


@dataclass(frozen=True)
class ParamSpec:
    """One node parameter: default, unit, range or choices, and whether it may change at runtime."""

    name: str
    default: Any
    description: str
    unit: str = ""
    low: float | None = None
    high: float | None = None
    choices: tuple[str, ...] = ()
    read_only: bool = False

    def descriptor(self) -> ParameterDescriptor:
        unit = f" [{self.unit}]" if self.unit else ""
        extra = f" (one of: {', '.join(self.choices)})" if self.choices else ""
        d = ParameterDescriptor(name=self.name, description=f"{self.description}{unit}{extra}",
                                read_only=self.read_only)
        if isinstance(self.default, bool):
            d.type = ParameterType.PARAMETER_BOOL
        elif isinstance(self.default, int):
            d.type = ParameterType.PARAMETER_INTEGER
            if self.low is not None and self.high is not None:
                d.integer_range = [IntegerRange(from_value=int(self.low), to_value=int(self.high), step=1)]
        elif isinstance(self.default, float):
            d.type = ParameterType.PARAMETER_DOUBLE
            if self.low is not None and self.high is not None:
                d.floating_point_range = [FloatingPointRange(from_value=float(self.low),
                                                             to_value=float(self.high), step=0.0)]
        elif isinstance(self.default, str):
            d.type = ParameterType.PARAMETER_STRING
        return d

    def check(self, value: Any) -> str | None:
        """The reason ``value`` is refused, or None."""
        if isinstance(self.default, bool):
            return None if isinstance(value, bool) else f"{self.name} must be a bool"
        if isinstance(self.default, (int, float)):
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                return f"{self.name} must be a number{self._unit()}"
            if isinstance(self.default, int) and not isinstance(value, int):
                return f"{self.name} must be an integer"
            if not math.isfinite(value):
                return f"{self.name} = {value}: must be finite"
            if (self.low is not None and value < self.low) or (self.high is not None and value > self.high):
                return f"{self.name} = {value}: outside [{self.low:g}, {self.high:g}]{self._unit()}"
            return None
        if isinstance(self.default, str) and self.choices and value not in self.choices:
            return f"{self.name} = {value!r}: must be one of {', '.join(self.choices)}"
        return None

    def _unit(self) -> str:
        return f" {self.unit}" if self.unit else ""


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
        self._reported_refusals = 0
        self._pub = node.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self._timer = node.create_timer(1.0 / rate_hz, self.publish)

    def refuse(self, reason: str, detail: str) -> None:
        """Count a refused input and log why (throttled)."""
        self.refused[reason] += 1
        self._node.get_logger().warning(f"refused ({reason}): {detail}", throttle_duration_sec=1.0)

    def publish(self) -> None:
        now = self._node.get_clock().now()
        if now.nanoseconds == 0:
            return
        level, message, values = self._report()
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


class TwinNode(Node):
    """A Node with validated parameters, the fish parameter set and diagnostics."""

    def __init__(self, name: str, specs: Sequence[ParamSpec] | Callable[[FishParams], Sequence[ParamSpec]],
                 **kwargs: Any) -> None:
        super().__init__(name, **kwargs)
        self.declare_parameter("params_file", "", ParameterDescriptor(
            description="fish parameter file (default config/fish.yaml)", read_only=True))
        path = self.get_parameter("params_file").value or None
        self.fish: FishParams = load_params(path)
        resolved = specs(self.fish) if callable(specs) else specs
        self._specs = {s.name: s for s in resolved}
        for spec in resolved:
            self.declare_parameter(spec.name, spec.default, spec.descriptor())
        bad = [r for s in resolved if (r := s.check(self.get_parameter(s.name).value))]
        if bad:
            raise ValueError("; ".join(bad))
        self.diagnostics = Diagnostics(self, self.diagnostic_report)
        self.add_pre_set_parameters_callback(self._count_refusals)
        self.add_on_set_parameters_callback(self._validate_parameters)

    def p(self, name: str) -> Any:
        return self.get_parameter(name).value

    def create_timer(self, timer_period_sec: float, callback: Any, *args: Any, **kwargs: Any) -> Any:
        """Timers whose callbacks cannot take the node down either (see :func:`guarded`)."""
        return super().create_timer(timer_period_sec, guarded(self, callback), *args, **kwargs)

    def _reason(self, param: Parameter) -> str | None:
        spec = self._specs.get(param.name)
        if spec is None:
            return None
        if spec.read_only:
            return f"{param.name} is read-only"
        return spec.check(param.value) or self.validate_parameter(param.name, param.value)

    def _count_refusals(self, params: list[Parameter]) -> list[Parameter]:
        # Runs before rclpy's own descriptor checks, so every refusal is logged and counted once.
        for param in params:
            reason = self._reason(param)
            if reason is not None:
                self.diagnostics.refuse("parameter", reason)
        return params

    def _validate_parameters(self, params: list[Parameter]) -> SetParametersResult:
        for param in params:
            reason = self._reason(param)
            if reason is not None:
                return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    def validate_parameter(self, name: str, value: Any) -> str | None:
        """Node-specific check of a new value (after type and range); None accepts it."""
        return None

    def diagnostic_report(self) -> tuple[int, str, dict[str, Any]]:
        return OK, "running", {}


def run_node(factory: Callable[[], Node], args: Sequence[str] | None = None) -> int:
    """Standard main(): init, build the node, print a ready line, spin single-threaded, shut down.

    Ctrl-C/SIGINT and SIGTERM end the spin between callbacks, never inside one: the handlers
    installed here before ``rclpy.init`` only record the signal, and rclpy's own handler (SIGINT
    and SIGTERM) shuts the context down and wakes the executor. Then ``on_shutdown`` runs (bags
    close, …). Exit code 0 after a stop signal, even if rclpy raises while the context is going
    down; 1 only for an error while running; 2 if the node cannot start.
    """
    stop = record_stop_signals()
    rclpy.init(args=list(args) if args is not None else None)
    node = None
    executor = SingleThreadedExecutor()
    code = 0
    try:
        try:
            node = factory()
        except Exception as exc:
            if stop.requested or not rclpy.ok():
                return 0
            print(f"[fish_twin] cannot start: {exc}", file=sys.stderr, flush=True)
            return 2
        executor.add_node(node)
        print(f"[fish_twin] ready: {node.get_fully_qualified_name()}", flush=True)
        if not stop.requested:
            executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception as exc:
        # The context is shut down from rclpy's signal thread, so a callback in flight can see an
        # rclpy error just before the signal is recorded: give it a moment before calling it a failure.
        deadline = time.monotonic() + 0.5
        while not stop.requested and rclpy.ok() and time.monotonic() < deadline:
            time.sleep(0.01)
        if not stop.requested and rclpy.ok():
            print(f"[fish_twin] stopped by an error: {type(exc).__name__}: {exc}", file=sys.stderr, flush=True)
            code = 1
    finally:
        steps: list[Callable[[], Any]] = []
        if node is not None:
            steps += [getattr(node, "on_shutdown", lambda: None), lambda: executor.remove_node(node),
                      node.destroy_node]
        steps += [executor.shutdown, rclpy.try_shutdown]
        for step in steps:
            try:
                step()
            except Exception as exc:
                print(f"[fish_twin] while shutting down: {type(exc).__name__}: {exc}", file=sys.stderr,
                      flush=True)
    return code
