"""run_node's stop contract: SIGINT/SIGTERM end the spin between callbacks, never inside one.

A node whose callback sends itself the signal and then goes on working must finish that
callback, run ``on_shutdown`` and exit 0 — the property the bag recorder needs so that a stop
never leaves a half-written record in the bag. A node whose entities' teardown then hangs
(Fast DDS#6502) ends itself at the teardown deadline, after its final report.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from fish_twin.runtime.discovery import use_fast_discovery
from fish_twin.runtime.teardown import TEARDOWN_DEADLINE_S, TEARDOWN_EXIT

from ..ros_helpers import private_domain

pytestmark = [pytest.mark.ros, pytest.mark.timeout(60)]

NODE = textwrap.dedent("""
    import os, signal, sys
    from rclpy.node import Node
    from fish_twin.nodes.run import run_node

    SIG = getattr(signal, sys.argv[1])

    class Worker(Node):
        def __init__(self):
            super().__init__("stop_worker")
            self.started = self.finished = 0
            self.create_timer(0.01, self.work)

        def work(self):
            self.started += 1
            if self.started == 3:
                os.kill(os.getpid(), SIG)          # the stop arrives in the middle of this callback
            total = 0
            for i in range(200_000):               # ~10 ms of Python after the signal
                total += i
            self.finished += 1

        def on_shutdown(self):
            print(f"started={self.started} finished={self.finished}", flush=True)

    raise SystemExit(run_node(Worker, sys.argv[2:]))
""")


# As NODE, but destroying it hangs in C with the GIL held, as rcl_publisher_fini does in Fast DDS#6502.
HUNG_TEARDOWN = NODE.replace("raise SystemExit", textwrap.dedent("""
    class HungWorker(Worker):
        def destroy_node(self):
            import ctypes
            ctypes.PyDLL(None).sleep(30)

    Worker = HungWorker
    raise SystemExit"""))
assert HUNG_TEARDOWN != NODE


def run_worker(tmp_path: Path, source: str, sig: str) -> tuple[subprocess.Popen[str], str]:
    script = tmp_path / "worker.py"
    script.write_text(source, encoding="utf-8")
    env = dict(os.environ, ROS_DOMAIN_ID=str(private_domain()), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    use_fast_discovery(env)
    proc = subprocess.Popen([sys.executable, str(script), sig], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    try:
        out, _ = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGKILL)
            proc.wait()
    return proc, out


@pytest.mark.parametrize("sig", ["SIGINT", "SIGTERM"])
def test_a_stop_signal_never_interrupts_a_callback(tmp_path: Path, sig: str) -> None:
    proc, out = run_worker(tmp_path, NODE, sig)
    assert proc.returncode == 0, out
    counts = dict(item.split("=") for item in out.split("\n")[-2].split())
    assert counts["started"] == counts["finished"] == "3", out


def test_a_node_hung_in_its_teardown_ends_itself_after_its_final_report(tmp_path: Path) -> None:
    start = time.monotonic()
    proc, out = run_worker(tmp_path, HUNG_TEARDOWN, "SIGINT")
    assert proc.returncode == TEARDOWN_EXIT, out
    assert "started=3 finished=3" in out, out                  # on_shutdown ran before the teardown
    assert "Timeout" in out and "destroy_node" in out, out      # every thread's traceback, the hung step named
    assert time.monotonic() - start < TEARDOWN_DEADLINE_S + 25, out
