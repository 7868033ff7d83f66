"""Stopping the graph: SIGINT every child, SIGKILL after the grace; the recorder's is longer."""

from __future__ import annotations

import io
import subprocess
import sys

import pytest

from fish_twin.runtime import launcher
from fish_twin.runtime.launcher import Child, Launcher
from fish_twin.runtime.node_list import NODES, NodeRole

pytestmark = pytest.mark.ros

# A child that takes 2.5 s to exit after SIGINT (a recorder writing its queues and closing its bag).
SLOW_EXIT = ("import signal, sys, time\n"
             "signal.signal(signal.SIGINT, lambda *_: (time.sleep(2.5), sys.exit(0)))\n"
             "print('up', flush=True)\n"
             "time.sleep(60)\n")


def slow_child(role: NodeRole) -> Child:
    entry = next(e for e in NODES if e.role is role)
    proc = subprocess.Popen([sys.executable, "-c", SLOW_EXIT], stdout=subprocess.PIPE, text=True)
    assert proc.stdout is not None and proc.stdout.readline() == "up\n"    # its handler is installed
    return Child(entry, [], process=proc)


@pytest.mark.timeout(60)
def test_the_recorder_gets_time_to_close_its_bag_and_a_node_does_not() -> None:
    assert launcher.GRACE_S < 2.5 < launcher.RECORDER_GRACE_S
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
