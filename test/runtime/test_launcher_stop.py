"""Stopping the graph: SIGINT every child, SIGKILL after the grace; the recorder's is longer.

A node that ended itself at its teardown deadline (SIGALRM) is named as such.
"""

from __future__ import annotations

import io
import subprocess
import sys

import pytest

from fish_twin.runtime import launcher
from fish_twin.runtime.launcher import Child, Launcher
from fish_twin.runtime.node_list import NODES, NodeRole
from fish_twin.runtime.teardown import TEARDOWN_EXIT

pytestmark = pytest.mark.ros

SLOW_S = launcher.GRACE_S + 0.5
# A child that takes SLOW_S to exit after SIGINT (a recorder writing its queues and closing its bag).
SLOW_EXIT = ("import signal, sys, time\n"
             f"signal.signal(signal.SIGINT, lambda *_: (time.sleep({SLOW_S}), sys.exit(0)))\n"
             "print('up', flush=True)\n"
             "time.sleep(60)\n")
# A child that ends by SIGALRM after SIGINT, as run_node's teardown deadline ends a node.
ALARM_EXIT = SLOW_EXIT.replace(f"(time.sleep({SLOW_S}), sys.exit(0))", "signal.raise_signal(signal.SIGALRM)")


def slow_child(role: NodeRole, source: str = SLOW_EXIT) -> Child:
    entry = next(e for e in NODES if e.role is role)
    proc = subprocess.Popen([sys.executable, "-c", source], stdout=subprocess.PIPE, text=True)
    assert proc.stdout is not None and proc.stdout.readline() == "up\n"    # its handler is installed
    return Child(entry, [], process=proc)


@pytest.mark.timeout(60)
def test_the_recorder_gets_time_to_close_its_bag_and_a_node_does_not() -> None:
    assert launcher.TEARDOWN_DEADLINE_S < launcher.GRACE_S < SLOW_S < launcher.RECORDER_GRACE_S
    recorder, node = slow_child(NodeRole.RECORDER), slow_child(NodeRole.CORE)
    out = io.StringIO()
    try:
        codes = Launcher([recorder, node], env={}, out=out).stop_all()
    finally:
        for c in (recorder, node):
            if c.process is not None and c.process.poll() is None:
                c.process.kill()
                c.process.wait()
    assert codes == [0, -9], (codes, out.getvalue())
    assert f"pid {node.process.pid if node.process else 0} killed after {launcher.GRACE_S} s" in out.getvalue()


@pytest.mark.timeout(60)
def test_a_node_ended_by_its_teardown_deadline_is_named() -> None:
    node = slow_child(NodeRole.CORE, ALARM_EXIT)
    assert ALARM_EXIT != SLOW_EXIT
    out = io.StringIO()
    try:
        codes = Launcher([node], env={}, out=out).stop_all()
    finally:
        if node.process is not None and node.process.poll() is None:
            node.process.kill()
            node.process.wait()
    assert codes == [TEARDOWN_EXIT], (codes, out.getvalue())
    assert f"{node.entry.name} (pid {node.process.pid if node.process else 0}) stopped, then hung " \
           "in the middleware's teardown" in out.getvalue(), out.getvalue()
