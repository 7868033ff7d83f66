"""Embedded launcher: the twin's nodes as separate processes, without ros2 launch.

Each node runs as ``python -m <module> --ros-args ...`` with the parameter files, in its
namespace, with a private ``ROS_DOMAIN_ID`` and localhost-only discovery unless told otherwise.
Output is forwarded line by line with a ``[node]`` prefix. Ctrl-C or SIGTERM stops every node
(SIGINT, then SIGKILL after a grace period) and waits for it: no process is left behind.
No shell is involved: arguments are passed as lists.
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO

from fish_twin.bag.errors import BagError
from fish_twin.bag.reader import bag_paths
from fish_twin.interfaces import (
    AES_STIFFNESS,
    MOTOR_POWER_STATS,
    MOTOR_STATE,
    PLAY_DONE,
    RECORDED_INPUTS,
    REEL_COMMAND,
    SIM_DONE,
    TAIL_JOINT_STATES,
    TUNER_AES_COMMAND,
    TUNER_AES_SETPOINT,
    Topic,
    joint_pair,
    recorder_takes,
)
from fish_twin.paths import config_file
from fish_twin.runtime.discovery import describe_discovery, use_fast_discovery, without_shared_memory
from fish_twin.runtime.domains import DomainClaim, claim_domain
from fish_twin.runtime.node_list import NODES, NodeEntry, NodeRole
from fish_twin.runtime.shm_clean import clean_stuck_port_mutexes, clean_zombie_shm
from fish_twin.runtime.teardown import TEARDOWN_DEADLINE_S, TEARDOWN_EXIT

__all__ = ["Launcher", "main"]

READY = "[fish_twin] ready:"
GRACE_S = TEARDOWN_DEADLINE_S + 1.0
"""Seconds a node has to exit after SIGINT before SIGKILL: longer than its own teardown deadline
(:mod:`fish_twin.runtime.teardown`), so a node hung in the middleware's teardown ends itself and
leaves its threads' tracebacks in the log."""
RECORDER_GRACE_S = 30.0
"""The same for the bag recorder: it writes what its queues still hold and closes the bag (the
metadata.yaml readers need). At 1.5 s a loaded run killed it after it had closed its bag, and a
clean CI run under Kilted left two bags without metadata.yaml (the launcher exited 0)."""
PLAY_DRAIN_S = 1.0
"""``--play``: seconds the graph runs on after the player's last message, for the states and power of
the last commands to reach motor_power and the recorder before the stop (a chain takes ~1–5 ms)."""


@dataclass
class Child:
    entry: NodeEntry
    argv: list[str]
    process: subprocess.Popen[str] | None = None
    restarts: int = 0
    ready: threading.Event = field(default_factory=threading.Event)
    started_at: float = 0.0
    pump: threading.Thread | None = None      # forwards the process's output


class Launcher:
    """Start, watch (optionally respawn) and stop the node processes."""

    def __init__(self, children: list[Child], env: dict[str, str], respawn: bool = False,
                 out: IO[str] = sys.stdout) -> None:
        self.children = children
        self.env = env
        self.respawn = respawn
        self.out = out
        self._lock = threading.Lock()
        self._stopping = threading.Event()
        self.sim_done = threading.Event()          # the commander's sim run is complete
        self.play_done = threading.Event()         # the player has published its whole bag
        self._scratch: tempfile.TemporaryDirectory[str] | None = None   # a replacement's DDS profile

    def _say(self, text: str) -> None:
        with self._lock:
            self.out.write(text + "\n")
            self.out.flush()

    def _pump(self, child: Child, proc: subprocess.Popen[str]) -> None:
        assert proc.stdout is not None
        for line in proc.stdout:
            if line.startswith(READY):
                child.ready.set()
            elif line.startswith(SIM_DONE):
                self.sim_done.set()
            elif line.startswith(PLAY_DONE):
                self.play_done.set()
            self._say(f"[{child.entry.name}] {line.rstrip()}")

    def start(self, child: Child, *, shared_memory: bool = True) -> None:
        """Start (or restart) one node's process and forward its output.

        ``shared_memory=False``: the process talks over UDP on 127.0.0.1 only
        (:func:`~fish_twin.runtime.discovery.without_shared_memory`), for a replacement of a killed one.
        """
        child.ready.clear()
        env = self.env
        if not shared_memory:
            if self._scratch is None:
                self._scratch = tempfile.TemporaryDirectory(prefix="fish_twin_dds_")
            env = without_shared_memory(self.env, Path(self._scratch.name))
        child.process = subprocess.Popen(
            child.argv, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
            bufsize=1, start_new_session=True)
        child.started_at = time.monotonic()
        child.pump = threading.Thread(target=self._pump, args=(child, child.process), daemon=True)
        child.pump.start()
        self._say(f"[run_twin] started {child.entry.name} (pid {child.process.pid})"
                  + ("" if shared_memory else ", without shared memory"))

    def start_all(self, last: Sequence[NodeRole] = (), ready_timeout_s: float = 30.0) -> None:
        """Start every node (after removing shared-memory files of killed processes).

        Held port mutexes are looked for here too, before the graph runs (a participant would
        hang on one left held by a killed process). The nodes of a role in ``last`` start once
        the others are ready (at most ``ready_timeout_s`` [s] later), unless a stop came meanwhile.
        """
        clean_zombie_shm()
        clean_stuck_port_mutexes()
        first = [c for c in self.children if c.entry.role not in last]
        for child in first:
            self.start(child)
        deadline = time.monotonic() + ready_timeout_s
        for child in first:
            while not child.ready.is_set() and not self._stopping.is_set() and time.monotonic() < deadline:
                child.ready.wait(0.05)
        for child in self.children:
            if child.entry.role in last and not self._stopping.is_set():
                self.start(child)

    def wait_ready(self, timeout_s: float) -> bool:
        """Wait until every node printed its ready line; False after ``timeout_s`` [s]."""
        deadline = time.monotonic() + timeout_s
        for child in self.children:
            if not child.ready.wait(max(0.0, deadline - time.monotonic())):
                return False
        return True

    def watch(self, until: float | None, done: threading.Event | None = None) -> int:
        """Watch the children until ``until`` (monotonic), ``done`` or a stop request; returns an exit code."""
        code = 0
        while not self._stopping.is_set():
            if (until is not None and time.monotonic() >= until) or (done is not None and done.is_set()):
                break
            for child in self.children:
                proc = child.process
                if proc is None or proc.poll() is None:
                    continue
                self._say(f"[run_twin] {child.entry.name} exited with code {proc.returncode}")
                if self.respawn:
                    child.restarts += 1
                    killed = proc.returncode is not None and proc.returncode < 0
                    if killed:
                        # Killed by a signal: its Fast DDS shared-memory files stay behind, and the
                        # replacement could fail to open its port. Remove what no living process holds.
                        cleaned = clean_zombie_shm()
                        if cleaned:
                            self._say(f"[run_twin] removed {cleaned} shared-memory files of dead processes")
                    # A replacement for a killed node keeps off shared memory: the dead one's files
                    # left a respawned recorder unable to open its port ("open_and_lock_file failed").
                    self.start(child, shared_memory=not killed)
                else:
                    code = proc.returncode or 1
                    self._stopping.set()
            self._stopping.wait(0.05)
        return code

    def request_stop(self) -> None:
        """Ask the watch loop to stop the graph (from a signal handler)."""
        self._stopping.set()

    def stop_all(self) -> list[int | None]:
        """SIGINT every child, SIGKILL what is still alive after the grace period; reap all."""
        alive = [c.process for c in self.children if c.process is not None and c.process.poll() is None]
        for proc in alive:
            try:
                proc.send_signal(signal.SIGINT)
            except ProcessLookupError:
                pass
        started = time.monotonic()
        graces = {c.process.pid: RECORDER_GRACE_S if c.entry.role is NodeRole.RECORDER else GRACE_S
                  for c in self.children if c.process is not None}
        for proc in sorted(alive, key=lambda p: graces.get(p.pid, GRACE_S)):
            grace = graces.get(proc.pid, GRACE_S)
            try:
                proc.wait(max(0.0, started + grace - time.monotonic()))
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
                self._say(f"[run_twin] pid {proc.pid} killed after {grace} s")
        # Forward each node's last lines (final counters, "bag closed") before reporting the stop.
        deadline = time.monotonic() + 1.0
        for child in self.children:
            if child.pump is not None:
                child.pump.join(max(0.0, deadline - time.monotonic()))
        for child in self.children:
            if child.process is not None and child.process.returncode == TEARDOWN_EXIT:
                self._say(f"[run_twin] {child.entry.name} (pid {child.process.pid}) stopped, then hung "
                          f"in the middleware's teardown: it ended itself after {TEARDOWN_DEADLINE_S:g} s "
                          "(SIGALRM; its threads' tracebacks are above; docs/robustness.md)")
        if self._scratch is not None:
            self._scratch.cleanup()
            self._scratch = None
        return [c.process.returncode if c.process else None for c in self.children]


_HELD: list[DomainClaim] = []
"""Domain ids this process claimed (held for its life: the graph runs in them)."""


def ros_env(domain_id: int | None, isolate: bool) -> dict[str, str]:
    """The children's environment: private domain + localhost-only discovery unless opted out.

    The private domain is one no other graph on this host uses (:func:`~fish_twin.runtime.domains.claim_domain`).
    """
    env = dict(os.environ)
    env["PYTHONUNBUFFERED"] = "1"
    if isolate:
        if domain_id is None:
            _HELD.append(claim_domain(10, 101))
            domain_id = _HELD[-1].domain
        env["ROS_DOMAIN_ID"] = str(domain_id)
        env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    elif domain_id is not None:
        env["ROS_DOMAIN_ID"] = str(domain_id)
    use_fast_discovery(env)     # LOCALHOST becomes the localhost profile (fish_twin.runtime.discovery)
    return env


def node_argv(entry: NodeEntry, *, namespace: str, params_file: Path, fish_params: Path | None,
              sim: bool, overrides: Sequence[str]) -> list[str]:
    argv = [sys.executable, "-m", entry.module, "--ros-args", "-r", f"__ns:={namespace}",
            "--params-file", str(params_file)]
    if fish_params is not None:
        argv += ["-p", f"params_file:={fish_params}"]
    if sim and entry.role is not NodeRole.COMMANDER:
        argv += ["-p", "use_sim_time:=true"]
    for item in overrides:
        node, _, assignment = item.partition(":")
        if node == entry.name:
            argv += ["-p", assignment]
    return argv


def _factor(text: str) -> float:
    """``--real-time-factor``: a number > 0, or max (0 for the commander)."""
    if text.strip().lower() == "max":
        return 0.0
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number or max, got {text!r}") from None
    if not (value > 0 and value < 1e3):
        raise argparse.ArgumentTypeError(f"expected 0 < X < 1000 or max, got {text!r}")
    return value


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="run_twin", description="Start the fish_twin node graph.")
    ap.add_argument("--duration", type=float, default=None, metavar="S", help="stop after S seconds")
    ap.add_argument("--namespace", default="/fish", help="namespace of every node (default /fish)")
    ap.add_argument("--frequency", type=float, default=None, metavar="HZ", help="reel_commander frequency_hz")
    ap.add_argument("--params-file", type=Path, default=config_file("twin.params.yaml"),
                    help="ROS parameter file (default config/twin.params.yaml)")
    ap.add_argument("--fish-params", type=Path, default=None,
                    help="physical parameter file (default config/fish.yaml)")
    ap.add_argument("--profile", default=None, metavar="T:F,...",
                    help="reel_commander frequency_profile: Hz against seconds, e.g. 0:2,4:2,6:8 (ramps; "
                         "a repeated time is a step)")
    ap.add_argument("--schedule", action="store_true",
                    help="variable-stiffness AES: run stiffness_scheduler and let motor_power follow it")
    ap.add_argument("--sim", action="store_true", help="simulated time: the commander publishes /clock")
    ap.add_argument("--real-time-factor", type=_factor, default=None, metavar="X|max",
                    help="with --sim: simulated seconds per wall second at most, or max (as fast as the "
                         "graph allows); the graph runs in lockstep and loses nothing")
    ap.add_argument("--sim-duration", type=float, default=None, metavar="S",
                    help="with --sim: command S seconds of simulated time, then stop once every consumer has it")
    ap.add_argument("--no-commander", action="store_true",
                    help="leave out reel_commander: follow an external reel/command publisher")
    ap.add_argument("--play", type=Path, default=None, metavar="BAG",
                    help="replay a recorded controller in the commander's place: the bag's reel/command and "
                         "measured power on their recorded timing (bag_player; its parameters by --param "
                         "bag_player:NAME:=VALUE: rate, topics, start_offset_s, duration_s, restamp); stop "
                         "once it is played")
    ap.add_argument("--record", type=Path, default=None, metavar="DIR",
                    help="also run bag_recorder into the new bag directory DIR (must not exist)")
    ap.add_argument("--respawn", action="store_true", help="restart a node that dies")
    ap.add_argument("--domain-id", type=int, default=None,
                    help="ROS_DOMAIN_ID (default: one in 10..101 that no other graph on this host uses)")
    ap.add_argument("--no-isolation", action="store_true",
                    help="use the environment's domain and discovery range (e.g. to reach a real fish)")
    ap.add_argument("--command-joints", default=None, metavar="MOTOR,REEL",
                    help="the external controller's names of the motor and reel joints in reel/command "
                         "(tail_dynamics' and stiffness_scheduler's command_joints; default motor,reel)")
    ap.add_argument("--command-stamps", choices=("header", "receive"), default=None,
                    help="time commands by their header stamps, or by their receive time for a controller "
                         "that leaves them unset (their command_stamps; wall-time mode only)")
    ap.add_argument("--param", action="append", default=[], metavar="NODE:NAME:=VALUE",
                    help="override a node parameter, e.g. motor_power:window_cycles:=3")
    ap.add_argument("--ready-timeout", type=float, default=30.0, metavar="S")
    return ap


def controller_overrides(command_joints: str | None, command_stamps: str | None) -> list[str]:
    """``--param`` overrides for how the controller's commands look, for both nodes that read them.

    tail_dynamics and stiffness_scheduler get the same ``command_joints`` and ``command_stamps``
    (nodes/command_input.py); None leaves a parameter at its default. Explicit ``--param`` items
    come after these, so they win.
    """
    return [f"{node}:{name}:={value}" for node in ("tail_dynamics", "stiffness_scheduler")
            for name, value in (("command_joints", command_joints), ("command_stamps", command_stamps))
            if value is not None]


def _given(overrides: Sequence[str], node: str, name: str) -> str | None:
    """The last value ``--param node:name:=value`` gave (quotes stripped), or None."""
    found = None
    for item in overrides:
        if item.startswith(f"{node}:{name}:="):
            found = item.split(":=", 1)[1].strip("'\"")
    return found


def records_topic(overrides: Sequence[str], namespace: str, topic: Topic) -> bool:
    """Whether bag_recorder, with these ``--param`` overrides, records the twin's ``topic``.

    The recorder's own rule (:func:`fish_twin.interfaces.recorder_takes`); what a params file sets
    is not seen here.
    """
    return recorder_takes(topic.resolve(namespace.rstrip("/")), namespace,
                          twin_topics=(_given(overrides, "bag_recorder", "twin_topics") or "").lower() != "false",
                          topics=_given(overrides, "bag_recorder", "topics") or "",
                          topic_regex=_given(overrides, "bag_recorder", "topic_regex") or "")


def discovery_waits(*, commander: bool, schedule: bool, record: bool, recorder_on_commands: bool = True,
                    player: bool = False, recorder_on_measured: Sequence[Topic] = RECORDED_INPUTS) -> list[str]:
    """Wall-time ``--param`` overrides by which the graph waits on DDS discovery, not on time.

    Each node's ready line waits for the publishers it takes from the others (motor_power the
    tail states and, with ``schedule``, the scheduler's setpoints; the recorder the chain), and
    the commander's (or the player's) first command for every subscriber the graph has on reel/command
    (the recorder only if ``recorder_on_commands``: :func:`records_topic`). The player also waits for
    motor_power (and the recorder, on the topics of ``recorder_on_measured``) on the measured power it plays: a CI
    recording of a replay lacked 1 of 5995 measured states. A CI run
    whose motor_power (most likely) matched the scheduler ~4.4 s late installed its first κ1 at 4.378 s.
    """
    setpoints = [TUNER_AES_COMMAND, TUNER_AES_SETPOINT] if schedule else []
    motor = [TAIL_JOINT_STATES, *setpoints]
    waits = [f"motor_power:await_publishers:='{','.join(t.name for t in motor)}'"]
    if record:
        recorded = [TAIL_JOINT_STATES, MOTOR_STATE, MOTOR_POWER_STATS] + (
            [AES_STIFFNESS, TUNER_AES_SETPOINT] if schedule else [])
        waits.append(f"bag_recorder:await_publishers:='{','.join(t.name for t in recorded)}'")
    subscribers = 1 + int(schedule) + int(record and recorder_on_commands)
    if commander:
        waits.append(f"reel_commander:await_subscribers:={subscribers}")
    if player:
        waits.append(f"bag_player:await_subscribers:={subscribers}")
        waits.append("bag_player:await_topic_subscribers:='" + ",".join(
            f"{t.name}={1 + int(record and t in recorder_on_measured)}" for t in RECORDED_INPUTS) + "'")
    return waits


def main(argv: Sequence[str] | None = None) -> int:
    """Run the graph (``run_twin.py``'s options) until its duration, a stop signal or a node's death; the exit code."""
    args = build_parser().parse_args(argv)
    if args.domain_id is not None and not 0 <= args.domain_id <= 232:
        print("run_twin: error: --domain-id must be within 0..232", file=sys.stderr)
        return 2
    for path in (args.params_file, args.fish_params):
        if path is not None and not path.is_file():
            print(f"run_twin: error: {path} is not a file", file=sys.stderr)
            return 2
    if args.command_joints is not None:
        try:
            joint_pair(args.command_joints)
        except ValueError as exc:
            print(f"run_twin: error: --command-joints: {exc}", file=sys.stderr)
            return 2
    if args.play is not None:
        clash = [name for name, given in (("--sim", args.sim), ("--frequency", args.frequency is not None),
                                          ("--profile", args.profile is not None)) if given]
        if clash:
            print(f"run_twin: error: --play replaces the commander: {', '.join(clash)} does not apply",
                  file=sys.stderr)
            return 2
        try:
            bag_paths(args.play)
        except BagError as exc:
            print(f"run_twin: error: --play: {exc}", file=sys.stderr)
            return 2
        args.no_commander = True
        # the launcher stops the graph once the player is done (PLAY_DONE); --param items still win
        play = [f"bag_player:bag:={args.play.resolve()}", "bag_player:exit_when_done:=false"]
    else:
        play = []
    if args.command_stamps == "receive" and args.sim:
        print("run_twin: error: --command-stamps receive is for wall-time mode (--sim stamps on its own clock)",
              file=sys.stderr)
        return 2
    overrides = controller_overrides(args.command_joints, args.command_stamps) + play + list(args.param)
    if args.frequency is not None:
        overrides.append(f"reel_commander:frequency_hz:={float(args.frequency)}")
    if args.profile is not None:
        overrides.append(f"reel_commander:frequency_profile:='{args.profile}'")
    if args.schedule:
        overrides.append("motor_power:follow_aes_stiffness_command:=true")
    ns = args.namespace.rstrip("/")
    if args.sim or not args.no_commander or args.play is not None:
        # Our own commander (and player) publishes reliably: its consumers subscribe reliably too (the default,
        # best effort, matches any real controller), so a consumer that falls behind gets its
        # commands late instead of never (CI lost some: 244 of 2000 motor/state stamps once, a
        # command on a frequency step another time); lockstep needs it to be lossless.
        for node in ("tail_dynamics", "stiffness_scheduler"):
            overrides.append(f"{node}:qos_overrides.{ns}/reel/command.subscription.reliability:=reliable")
    if not args.sim:
        overrides += discovery_waits(commander=not args.no_commander, player=args.play is not None,
                                     schedule=args.schedule,
                                     record=args.record is not None,
                                     recorder_on_commands=records_topic(overrides, ns, REEL_COMMAND),
                                     recorder_on_measured=[t for t in RECORDED_INPUTS
                                                           if records_topic(overrides, ns, t)])
    if args.sim:
        overrides.append("reel_commander:clock_mode:=sim")
        if args.real_time_factor is not None:
            overrides.append(f"reel_commander:real_time_factor:={float(args.real_time_factor)}")
        if args.sim_duration is not None:
            overrides.append(f"reel_commander:sim_duration_s:={float(args.sim_duration)}")
        # The recorder acks the last topic of the chain it records: recording none, it is no consumer
        # the commander could wait for (it would hold the graph at its first command).
        acks = any(records_topic(overrides, ns, t) for t in (REEL_COMMAND, TAIL_JOINT_STATES, MOTOR_STATE))
        consumers = ["tail_dynamics", "motor_power"] + (["bag_recorder"] if args.record is not None and acks else [])
        overrides.append(f"reel_commander:lockstep_consumers:={','.join(consumers)}")
        # the tail states are kept (transient-local) for a motor_power respawned after a kill
        overrides += [f"tail_dynamics:qos_overrides.{ns}/tail/joint_states.publisher.durability:=transient_local",
                      f"motor_power:qos_overrides.{ns}/tail/joint_states.subscription.durability:=transient_local"]
    if args.record is not None:
        if args.record.exists():
            print(f"run_twin: error: {args.record} already exists (a bag is never overwritten)", file=sys.stderr)
            return 2
        overrides.append(f"bag_recorder:output_dir:={args.record.resolve()}")
    entries = [e for e in NODES if not (args.no_commander and e.role is NodeRole.COMMANDER)
               and (e.role is not NodeRole.RECORDER or args.record is not None)
               and (e.role is not NodeRole.SCHEDULER or args.schedule)
               and (e.role is not NodeRole.PLAYER or args.play is not None)]
    children = [Child(e, node_argv(e, namespace=args.namespace, params_file=args.params_file,
                                   fish_params=args.fish_params, sim=args.sim, overrides=overrides))
                for e in entries]
    env = ros_env(args.domain_id, not args.no_isolation)
    launcher = Launcher(children, env, respawn=args.respawn)
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: launcher.request_stop())
    launcher._say(f"[run_twin] ROS_DOMAIN_ID={env.get('ROS_DOMAIN_ID', '(unset)')} "
                  f"discovery={describe_discovery(env)} namespace={args.namespace}")
    code = 0
    try:
        # wall time: the commander starts once the rest of the graph is connected (its first command
        # then waits for its own subscribers); in sim mode lockstep holds it until its consumers ack
        launcher.start_all(last=() if args.sim else (NodeRole.COMMANDER, NodeRole.PLAYER),
                           ready_timeout_s=args.ready_timeout)
        if launcher.wait_ready(args.ready_timeout):
            launcher._say("[run_twin] all nodes ready")
        else:
            launcher._say(f"[run_twin] not every node was ready within {args.ready_timeout} s")
        until = None if args.duration is None else time.monotonic() + args.duration
        done = launcher.play_done if args.play is not None else \
            launcher.sim_done if args.sim_duration is not None else None
        code = launcher.watch(until, done=done)
        if args.play is not None and launcher.play_done.is_set() and code == 0:
            launcher._say(f"[run_twin] played {args.play}: stopping in {PLAY_DRAIN_S:g} s")
            code = launcher.watch(time.monotonic() + PLAY_DRAIN_S)
    finally:
        codes = launcher.stop_all()
        names = (c.entry.name for c in children)
        launcher._say(f"[run_twin] stopped; exit codes {dict(zip(names, codes, strict=True))}")
    return code


if __name__ == "__main__":
    raise SystemExit(main())
