"""The teardown deadline: a process hung in C with the GIL held still ends, with its tracebacks."""

from __future__ import annotations

import subprocess
import sys
import textwrap
import time

import pytest

from fish_twin.runtime.teardown import TEARDOWN_EXIT, teardown_deadline

pytestmark = pytest.mark.timeout(60)

# ctypes.PyDLL keeps the GIL during the foreign call, as rcl_publisher_fini does in Fast DDS#6502.
HUNG = textwrap.dedent("""
    import ctypes, sys, time
    from fish_twin.runtime.teardown import teardown_deadline

    def destroy_entities():
        ctypes.PyDLL(None).sleep(int(sys.argv[1]))

    with teardown_deadline(1.0):
        destroy_entities()
    time.sleep(2.0)                 # past the deadline: it must be disarmed by now
    print("done", flush=True)
""")


def run(seconds: int) -> tuple[subprocess.CompletedProcess[str], float]:
    start = time.monotonic()
    done = subprocess.run([sys.executable, "-c", HUNG, str(seconds)], capture_output=True, text=True, timeout=30)
    return done, time.monotonic() - start


def test_a_teardown_hung_holding_the_gil_ends_at_the_deadline_with_its_traceback() -> None:
    done, elapsed = run(20)
    assert done.returncode == TEARDOWN_EXIT, (done.returncode, done.stderr)
    assert 1.0 <= elapsed < 5.0, elapsed
    assert "Timeout" in done.stderr and "destroy_entities" in done.stderr, done.stderr
    assert "done" not in done.stdout


def test_a_teardown_within_the_deadline_leaves_it_disarmed() -> None:
    done, elapsed = run(0)
    assert done.returncode == 0, done.stderr
    assert done.stdout == "done\n" and "Timeout" not in done.stderr, done.stderr
    assert elapsed >= 2.0


def test_a_deadline_must_be_positive() -> None:
    with pytest.raises(ValueError, match="deadline"), teardown_deadline(0.0):
        pass
