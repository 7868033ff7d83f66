"""The base of every fish_twin node.

Validated parameters, the fish parameter set, diagnostics, callbacks that cannot take the node
down, and publishers/subscriptions from the topic table.

Parameters are declared from :class:`~fish_twin.nodes.parameters.ParamSpec` with descriptors
(range, unit in the description); a set that fails validation is refused with a reason, logged,
counted in ``/diagnostics``, and the old value stays.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable, Sequence
from typing import Any

from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.impl.rcutils_logger import RcutilsLogger
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSPolicyKind, QoSProfile, qos_policy_name_from_kind
from rclpy.qos_overriding_options import QoSOverridingOptions

from fish_twin.interfaces import Topic
from fish_twin.model.params import FishParams, load_params
from fish_twin.nodes.diagnostics import OK, Diagnostics, Report
from fish_twin.nodes.parameters import ParamSpec
from fish_twin.nodes.qos import qos_profile

__all__ = ["TwinNode", "create_draining_subscription", "guarded", "take_queued"]


def _overridable() -> QoSOverridingOptions:
    """The policies every table topic takes from ``qos_overrides`` (rclpy's defaults lack durability)."""
    return QoSOverridingOptions([QoSPolicyKind.HISTORY, QoSPolicyKind.DEPTH, QoSPolicyKind.RELIABILITY,
                                 QoSPolicyKind.DURABILITY])


def _report_failure(node: Node, exc: Exception) -> None:
    diagnostics = getattr(node, "diagnostics", None)
    if diagnostics is not None:
        diagnostics.refuse("internal_error", f"{type(exc).__name__}: {exc}")
    else:
        node.get_logger().error(f"callback failed: {type(exc).__name__}: {exc}")


def guarded(node: Node, callback: Callable[..., Any]) -> Callable[..., Any]:
    """``callback`` that never takes the node down.

    An unexpected exception is logged and counted as a refused input (``internal_error`` in
    ``/diagnostics``), and the node goes on. Coroutine callbacks (async services) are guarded
    the same way. While the node is stopping, rclpy calls fail and nothing is reported.
    """
    if inspect.iscoroutinefunction(callback):
        async def run_async(*args: Any) -> Any:
            try:
                return await callback(*args)
            except Exception as exc:
                if node.context.ok():
                    _report_failure(node, exc)
                return _failed_response(args, exc)
        return run_async

    def run(*args: Any) -> Any:
        try:
            return callback(*args)
        except Exception as exc:
            if node.context.ok():
                _report_failure(node, exc)
            return _failed_response(args, exc)
    return run


def _failed_response(args: tuple[Any, ...], exc: Exception) -> Any:
    """For a service callback (request, response): the response, answering failure with the reason."""
    if len(args) != 2:
        return None
    response = args[1]
    if hasattr(response, "success"):
        response.success = False
    if hasattr(response, "message"):
        response.message = f"internal error: {type(exc).__name__}: {exc}"
    return response


def take_queued(sub: Any, callback: Callable[[Any], None], limit: int) -> int:
    """Take up to ``limit`` messages already queued on subscription ``sub``, oldest first, into ``callback``.

    No executor wake-up; stops at an empty queue (or when the node is shutting down). How many were taken.
    """
    for n in range(limit):
        try:
            with sub.handle:
                taken = sub.handle.take_message(sub.msg_type, sub.raw)
        except Exception:          # the node is shutting down
            return n
        if taken is None:
            return n
        callback(taken[0])
    return limit


def create_draining_subscription(node: Node, msg_type: Any, topic: str, callback: Callable[[Any], None],
                                 qos: QoSProfile, max_batch: int = 50, raw: bool = False,
                                 on_drained: Callable[[], None] | None = None, **kwargs: Any) -> Any:
    """A guarded subscription whose callback also takes every message already queued behind the first.

    Each executor wake-up costs far more than handling a message here (~0.5 ms on a busy
    2-core machine); when messages queue up, one wake-up serves up to ``max_batch`` of them, so
    a node keeps up at 1 kHz instead of falling behind, and a node with two busy subscriptions
    still alternates between them. Order within a topic is preserved. Each message is handled
    through :func:`guarded`; ``on_drained`` (guarded too) runs once after each burst.
    """
    holder: list[Any] = []
    guarded_callback = guarded(node, callback)
    drained = guarded(node, on_drained) if on_drained is not None else None

    def on_message(msg: Any) -> None:
        guarded_callback(msg)
        drain()
        if drained is not None:
            drained()

    def drain() -> None:
        take_queued(holder[0], guarded_callback, max_batch)

    # Node's own create_subscription: on_message guards each message itself.
    if isinstance(node, TwinNode):
        kwargs.setdefault("event_callbacks", node._subscription_events(topic))
    holder.append(Node.create_subscription(node, msg_type, topic, on_message, qos, raw=raw, **kwargs))
    return holder[0]


class TwinNode(Node):
    """A Node with validated parameters, the fish parameter set and diagnostics.

    Every callback it runs (timers, subscriptions, services) goes through :func:`guarded`: an
    exception is refused and counted, never fatal. Topics of the table
    (:mod:`fish_twin.interfaces`) are opened with :meth:`publisher` and :meth:`subscribe`.

    Parameters
    ----------
    name : str
        The node's name.
    specs : sequence of ParamSpec, or a function of the fish parameters returning one
        The node's parameters (besides ``params_file``, the fish parameter file).
    **kwargs
        Passed to :class:`rclpy.node.Node`.
    """

    def __init__(self, name: str, specs: Sequence[ParamSpec] | Callable[[FishParams], Sequence[ParamSpec]],
                 **kwargs: Any) -> None:
        super().__init__(name, **kwargs)
        self.declare_parameter("params_file", "", ParameterDescriptor(
            description="fish parameter file (default config/fish.yaml)", read_only=True))
        self.declare_parameter("await_publishers", "", ParameterDescriptor(
            description="topics (comma-separated) whose publishers this node waits to have matched before "
                        "its ready line (the launcher sets them for the graph it starts)", read_only=True))
        self.declare_parameter("await_timeout_s", 15.0, ParameterDescriptor(
            description="the longest wait for await_publishers [s]; then the node starts all the same, warning",
            read_only=True))
        path = self.get_parameter("params_file").value or None
        self.fish: FishParams = load_params(path)
        resolved = specs(self.fish) if callable(specs) else specs
        self._specs = {s.name: s for s in resolved}
        overrides: dict[str, Any] = getattr(self, "_parameter_overrides", {})
        for spec in resolved:
            given = overrides.get(spec.name)
            if isinstance(spec.default, float) and given is not None and given.type_ == Parameter.Type.INTEGER:
                # `-p rate_hz:=500` arrives as an integer: a double parameter takes it as 500.0
                overrides[spec.name] = Parameter(spec.name, Parameter.Type.DOUBLE, float(given.value))
            self.declare_parameter(spec.name, spec.default, spec.descriptor())
        bad = [r for s in resolved if (r := s.check(self.get_parameter(s.name).value))]
        if bad:
            raise ValueError("; ".join(bad))
        self.diagnostics = Diagnostics(self, self.diagnostic_report)
        self.add_pre_set_parameters_callback(self._count_refusals)
        self.add_on_set_parameters_callback(self._validate_parameters)

    def get_logger(self) -> RcutilsLogger:
        """The node's logger (typed here: Jazzy's rclpy leaves it untyped)."""
        return super().get_logger()  # type: ignore[no-untyped-call,no-any-return,unused-ignore]

    def destroy_node(self) -> None:
        """Destroy the node (typed here: Jazzy's rclpy leaves it untyped)."""
        super().destroy_node()  # type: ignore[no-untyped-call,unused-ignore]

    def param(self, name: str) -> Any:
        """The current value of parameter ``name``."""
        return self.get_parameter(name).value

    def awaiting(self) -> list[str]:
        """What the node still waits for before it is ready (DDS discovery takes ~3 s at times).

        The topics of ``await_publishers`` on which none of its subscriptions has matched a publisher yet.
        """
        wanted = [self.resolve_topic_name(t.strip()) for t in str(self.param("await_publishers")).split(",")
                  if t.strip()]
        matched = {s.topic_name for s in self.subscriptions if s.get_publisher_count() > 0}
        return [t for t in wanted if t not in matched]

    def publisher(self, msg_type: Any, topic: Topic) -> Any:
        """A publisher on a topic of the table, with the table's QoS, overridable by ``qos_overrides``."""
        return self.create_publisher(msg_type, topic.name, qos_profile(topic),
                                     qos_overriding_options=_overridable())

    def subscribe(self, msg_type: Any, topic: Topic, callback: Callable[[Any], None],
                  on_drained: Callable[[], None] | None = None, raw: bool = False) -> Any:
        """A draining, guarded subscription to a topic of the table (:func:`create_draining_subscription`).

        The table's QoS applies, overridable by ``qos_overrides``. ``raw``: ``callback`` gets the
        serialized bytes (a :class:`~fish_twin.nodes.raw_layout.JointStateDecoder` decodes them).
        """
        return create_draining_subscription(
            self, msg_type, topic.name, callback, qos_profile(topic), on_drained=on_drained, raw=raw,
            qos_overriding_options=_overridable(),
            event_callbacks=self._subscription_events(topic.name))

    def _subscription_events(self, topic: str) -> SubscriptionEventCallbacks:
        def incompatible(event: Any) -> None:
            self.diagnostics.incompatible_qos(self.resolve_topic_name(topic), "subscription",
                                              qos_policy_name_from_kind(event.last_policy_kind), event.total_count)
        return SubscriptionEventCallbacks(incompatible_qos=guarded(self, incompatible))

    def _publisher_events(self, topic: str) -> PublisherEventCallbacks:
        def incompatible(event: Any) -> None:
            self.diagnostics.incompatible_qos(self.resolve_topic_name(topic), "publisher",
                                              qos_policy_name_from_kind(event.last_policy_kind), event.total_count)
        return PublisherEventCallbacks(incompatible_qos=guarded(self, incompatible))

    def create_publisher(self, msg_type: Any, topic: str, *args: Any, **kwargs: Any) -> Any:  # type: ignore[override]
        """A publisher whose incompatible-QoS events are ERRORs in ``/diagnostics``."""
        kwargs.setdefault("event_callbacks", self._publisher_events(topic))
        return super().create_publisher(msg_type, topic, *args, **kwargs)

    def create_timer(self, timer_period_sec: float, callback: Any, *args: Any, **kwargs: Any) -> Any:
        """A timer whose callback cannot take the node down (see :func:`guarded`)."""
        return super().create_timer(timer_period_sec, guarded(self, callback), *args, **kwargs)

    def create_subscription(self, msg_type: Any, topic: str, callback: Callable[[Any], None], *args: Any,  # type: ignore[override]
                            **kwargs: Any) -> Any:
        """A subscription whose callback cannot take the node down (see :func:`guarded`).

        Its incompatible-QoS events are ERRORs in ``/diagnostics``.
        """
        kwargs.setdefault("event_callbacks", self._subscription_events(topic))
        return super().create_subscription(msg_type, topic, guarded(self, callback), *args, **kwargs)

    def create_service(self, srv_type: Any, srv_name: str, callback: Callable[..., Any], *args: Any,
                       **kwargs: Any) -> Any:
        """A service whose callback cannot take the node down: an exception answers failure."""
        return super().create_service(srv_type, srv_name, guarded(self, callback), *args, **kwargs)

    def _reason(self, param: Any) -> str | None:
        spec = self._specs.get(param.name)
        if spec is None:
            return None
        if spec.read_only:
            return f"{param.name} is read-only"
        return spec.check(param.value) or self.validate_parameter(param.name, param.value)

    def _count_refusals(self, params: list[Any]) -> list[Any]:
        # Runs before rclpy's own descriptor checks, so every refusal is logged and counted once.
        for param in params:
            reason = self._reason(param)
            if reason is not None:
                self.diagnostics.refuse("parameter", reason)
        return params

    def _validate_parameters(self, params: list[Any]) -> SetParametersResult:
        for param in params:
            reason = self._reason(param)
            if reason is not None:
                return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    def validate_parameter(self, name: str, value: Any) -> str | None:
        """Node-specific check of a new value (after type and range); None accepts it."""
        return None

    def diagnostic_report(self) -> Report:
        """The node's (level, message, values) for ``/diagnostics``; nodes override it."""
        return OK, "running", {}
