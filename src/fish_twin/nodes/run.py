"""The standard ``main()`` of a node: init, build, spin single-threaded, stop between callbacks."""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Sequence
from typing import Any

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.utilities import ok, try_shutdown

from fish_twin.runtime.stop_signals import record_stop_signals
from fish_twin.runtime.teardown import teardown_deadline

__all__ = ["run_node"]


def _await_discovery(node: Node, executor: SingleThreadedExecutor, stopped: Callable[[], bool]) -> None:
    """Spin until ``node.awaiting()`` (a TwinNode's) is empty, a stop, or ``await_timeout_s``.

    Its callbacks run meanwhile; a timeout is logged and the node starts all the same.
    """
    awaiting = getattr(node, "awaiting", None)
    if awaiting is None:
        return
    deadline = time.monotonic() + float(node.get_parameter("await_timeout_s").value)
    while (left := awaiting()) and not stopped() and ok() and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)
    if left and not stopped() and ok():
        node.get_logger().warning(f"still waiting for {', '.join(left)} after "  # type: ignore[no-untyped-call,unused-ignore]
                                  f"{node.get_parameter('await_timeout_s').value:g} s: starting all the same")


def run_node(factory: Callable[[], Node], args: Sequence[str] | None = None) -> int:
    """Standard main(): init, build the node, print a ready line, spin single-threaded, shut down.

    Ctrl-C/SIGINT and SIGTERM end the spin between callbacks, never inside one: the handlers
    installed here before ``rclpy.init`` only record the signal, and rclpy's own handler (SIGINT
    and SIGTERM) shuts the context down and wakes the executor. Then ``on_shutdown`` runs (bags
    close, …), then the node's entities are destroyed within a deadline
    (:func:`~fish_twin.runtime.teardown.teardown_deadline`). Exit code 0 after a stop signal, even
    if rclpy raises while the context is going down; 1 only for an error while running; 2 if the
    node cannot start; ended by ``SIGALRM`` if the middleware's teardown hung past the deadline.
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
            if stop.requested or not ok():
                return 0
            print(f"[fish_twin] cannot start: {exc}", file=sys.stderr, flush=True)
            return 2
        executor.add_node(node)
        _await_discovery(node, executor, lambda: stop.requested)
        print(f"[fish_twin] ready: {node.get_fully_qualified_name()}", flush=True)
        if not stop.requested:
            executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception as exc:
        # The context is shut down from rclpy's signal thread, so a callback in flight can see an
        # rclpy error just before the signal is recorded: give it a moment before calling it a failure.
        deadline = time.monotonic() + 0.5
        while not stop.requested and ok() and time.monotonic() < deadline:
            time.sleep(0.01)
        if not stop.requested and ok():
            print(f"[fish_twin] stopped by an error: {type(exc).__name__}: {exc}", file=sys.stderr, flush=True)
            code = 1
    finally:
        if node is not None:
            _shut_down_step(getattr(node, "on_shutdown", lambda: None))
        # The node has saved its state and reported; what is left is the middleware's teardown,
        # which can deadlock in Fast DDS: bounded (fish_twin.runtime.teardown).
        with teardown_deadline():
            steps: list[Callable[[], Any]] = []
            if node is not None:
                steps += [lambda: executor.remove_node(node), node.destroy_node]
            for step in [*steps, executor.shutdown, try_shutdown]:
                _shut_down_step(step)
    return code


def _shut_down_step(step: Callable[[], Any]) -> None:
    """Run one step of the shut-down; an error is printed and the next step runs all the same."""
    try:
        step()
    except Exception as exc:
        print(f"[fish_twin] while shutting down: {type(exc).__name__}: {exc}", file=sys.stderr, flush=True)
