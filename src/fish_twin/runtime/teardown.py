"""A deadline on a node's middleware teardown: a node that hangs in it still ends, and says where.

After a stop a node saves its state and prints its final report (``on_shutdown``); then it
destroys its ROS entities. Fast DDS can deadlock there: a receive thread that removes a departed
peer's writer holds the discovery mutex and waits for the event thread, which waits for that
mutex (eProsima/Fast-DDS#6502, open; ``docs/robustness.md``). The main thread then waits in
``rcl_publisher_fini`` for ever, holding the GIL, so no Python thread, timer or signal handler
can run again (gdb showed this in a test process). A CI run under Kilted saw a node hang after
its report: motor_power printed its final counters and was SIGKILLed by the launcher 1.5 s
later (no traceback, so where it hung is inferred).

:func:`teardown_deadline` therefore arms two things that need no GIL:

- faulthandler's watchdog (a C thread) writes every Python thread's traceback to stderr,
  ``TRACEBACK_LEAD_S`` before the deadline, so the log shows which step hung;
- an ``ITIMER_REAL`` timer whose ``SIGALRM`` keeps its default action: the kernel ends the
  process at the deadline. Its exit status is ``-SIGALRM`` (``TEARDOWN_EXIT``), which the
  launcher names; it only ever means "stopped and reported, then the middleware's teardown hung".
"""

from __future__ import annotations

import faulthandler
import signal
import sys
import threading
from collections.abc import Iterator
from contextlib import contextmanager

__all__ = ["TEARDOWN_DEADLINE_S", "TEARDOWN_EXIT", "TRACEBACK_LEAD_S", "teardown_deadline"]

TEARDOWN_DEADLINE_S = 2.0
"""Seconds a node's middleware teardown may take [s]. Measured: each of the four core nodes had
finished 0.01-0.07 s after the launcher's SIGINT (10 stops under Kilted, alone and beside two CPU
hogs). The launcher's grace is longer."""
TRACEBACK_LEAD_S = 0.5
"""Seconds before the deadline at which every thread's traceback is written [s]."""
TEARDOWN_EXIT = -signal.SIGALRM
"""The exit status (as ``subprocess`` reports it) of a node ended by its teardown deadline."""


@contextmanager
def teardown_deadline(seconds: float = TEARDOWN_DEADLINE_S) -> Iterator[None]:
    """Within the block, the process ends by ``SIGALRM`` after ``seconds`` [s] (tracebacks first).

    Leaving the block disarms both. Outside the main thread (no signals there) it does nothing.
    """
    if seconds <= 0:
        raise ValueError(f"teardown deadline must be > 0 s, got {seconds!r}")
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGALRM, signal.SIG_DFL)
    faulthandler.dump_traceback_later(max(seconds - TRACEBACK_LEAD_S, 0.5 * seconds), file=sys.stderr)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0.0)
        faulthandler.cancel_dump_traceback_later()
        signal.signal(signal.SIGALRM, previous)
