"""Run the embedded launcher as a subprocess (tests, benchmarks, scripts) and leave nothing behind."""

from __future__ import annotations

import ast
import ctypes
import os
import re
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path

from fish_twin.runtime.teardown import TEARDOWN_EXIT

ROOT = Path(__file__).resolve().parents[1]


__all__ = ["GraphProcess", "alive", "running_graph"]


def _term_with_parent() -> None:
    """In the launcher's child: SIGTERM when the test process dies (it then stops its nodes).

    A test run ended hard (conftest's faulthandler watchdog, or a kill) leaves no graph behind.
    """
    libc = ctypes.CDLL(None, use_errno=True)
    libc.prctl(1, signal.SIGTERM)            # PR_SET_PDEATHSIG


class GraphProcess:
    """The embedded launcher as a subprocess; its output collected, its children's PIDs known."""

    def __init__(self, domain: int, args: Sequence[str]) -> None:
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        self.proc = subprocess.Popen(
            [sys.executable, str(ROOT / "launch_scripts" / "run_twin.py"), "--domain-id", str(domain), *args],
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env, preexec_fn=_term_with_parent)
        self.lines: list[str] = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self.lines.append(line.rstrip())

    @property
    def pids(self) -> dict[str, list[int]]:
        out: dict[str, list[int]] = {}
        for line in self.lines:
            m = re.match(r"\[run_twin\] started (\w+) \(pid (\d+)\)", line)
            if m:
                out.setdefault(m.group(1), []).append(int(m.group(2)))
        return out

    def wait_for_line(self, pattern: str, timeout_s: float) -> str | None:
        deadline = time.monotonic() + timeout_s
        seen = 0
        while time.monotonic() < deadline:
            for line in self.lines[seen:]:
                if re.search(pattern, line):
                    return line
            seen = len(self.lines)
            time.sleep(0.05)
        return None

    def stop(self, timeout_s: float = 10.0) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
        try:
            return self.proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            return self.proc.wait()

    def output(self) -> str:
        return "\n".join(self.lines)

    def node_exit_codes(self) -> dict[str, int | None]:
        """Each node's exit code from the launcher's stop line, checked: 0 for every node but one that
        ended itself at its teardown deadline (``TEARDOWN_EXIT``, named so by the launcher). That node had
        stopped and printed its final report; then Fast DDS's teardown hung (eProsima/Fast-DDS#6502,
        docs/robustness.md). The launcher's SIGKILL (−9) or any other code fails."""
        out = self.output()
        stop_line = re.search(r"\[run_twin\] stopped; exit codes (\{.*\})", out)
        assert stop_line, out[-2000:]
        codes: dict[str, int | None] = ast.literal_eval(stop_line.group(1))
        hung = [name for name, c in codes.items() if c == TEARDOWN_EXIT]
        assert all(c == 0 for name, c in codes.items() if name not in hung), (codes, out[-3000:])
        for name in hung:
            print(f"{name} ended itself at its teardown deadline")
            assert f"[run_twin] {name} (pid" in out and "hung in the middleware's teardown" in out, out[-3000:]
        return codes


def alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    # A zombie still answers kill(0); it is not running.
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().split()[2] != "Z"
    except OSError:
        return False


@contextmanager
def running_graph(domain: int, *args: str) -> Iterator[GraphProcess]:
    """Start the graph; on exit stop it and kill (by PID) anything it left behind."""
    graph = GraphProcess(domain, args)
    try:
        yield graph
    except BaseException:
        # pytest shortens assertion messages; the captured stdout of a failed test is shown whole.
        graph.stop()
        graph._reader.join(timeout=2.0)
        print(f"--- launcher output (domain {domain}), whole ---\n{graph.output()}", flush=True)
        raise
    finally:
        graph.stop()
        for pids in graph.pids.values():
            for pid in pids:
                if alive(pid):
                    os.kill(pid, signal.SIGKILL)
