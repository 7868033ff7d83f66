"""Run the embedded launcher as a subprocess (tests, benchmarks, scripts) and leave nothing behind."""

from __future__ import annotations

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
