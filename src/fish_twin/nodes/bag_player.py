"""bag_player: publishes a recorded bag's messages again, on the recording's own timing.

What ``ros2 bag play`` does, for environments without rosbag2 (the PyPI wheels): a real fish's
recorded commands (and its measured power) replayed into the twin, so the live graph runs on
them (``run_twin.py --play BAG``). Which topics, the timing and ``restamp``:
:mod:`fish_twin.bag.playback`. Messages go out as recorded (raw CDR, no re-serialization) from
a thread of their own that sleeps to each message's due time (an rclpy timer per message
would cost an executor wake-up each); the executor serves parameters, services and
diagnostics. Each topic is published reliably (a reliable publisher matches best-effort and
reliable subscriptions alike), transient-local if its recorded publishers all were.

Services ``~/pause`` and ``~/resume`` (std_srvs/Trigger) hold and continue the playback;
``rate`` may change while it plays. A topic runs at most ``max_lead`` messages ahead of what the
namespace's twin has taken of it (its nodes' /diagnostics counters, :mod:`fish_twin.live.lead`): a
rate faster than the graph holds the playback instead of overflowing the twin's queues. When the
bag is played, the twin has handled its commands and every reliable subscription has acknowledged
every message, the node prints :data:`~fish_twin.interfaces.PLAY_DONE` and stops
(``exit_when_done``) or stays up.
"""

from __future__ import annotations

import gc
import queue
import threading
import time
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.duration import Duration
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_srvs.srv import Trigger

from fish_twin.bag.errors import BagError
from fish_twin.bag.playback import Pacer, PlayPlan, PlayTopic, shift_stamp
from fish_twin.interfaces import DIAGNOSTICS, MOTOR_STATE, NS_PER_S, PLAY_DONE, REEL_COMMAND
from fish_twin.live.lead import LeadGate
from fish_twin.nodes.diagnostics import OK, WARN
from fish_twin.nodes.messages import message_class
from fish_twin.nodes.parameters import ParamSpec
from fish_twin.nodes.qos import qos_profile
from fish_twin.nodes.run import run_node
from fish_twin.nodes.twin_node import TwinNode, guarded

SPECS = (
    ParamSpec("bag", "", "the bag directory to play (or a directory of split parts)", read_only=True),
    ParamSpec("topics", "", "SRC[:=DST],… to play (DST relative to the namespace; default: the bag's "
              "*/reel/command and that namespace's measured power, to reel/command, …)", read_only=True),
    ParamSpec("rate", 1.0, "playback speed: recorded seconds per wall second", "-", 0.01, 100.0),
    ParamSpec("start_offset_s", 0.0, "recorded seconds skipped at the start", "s", 0.0, 1e7, read_only=True),
    ParamSpec("duration_s", 0.0, "recorded seconds played from there; 0 = to the end", "s", 0.0, 1e7,
              read_only=True),
    ParamSpec("restamp", False, "move every header stamp by one constant so the first reads as the wall time it "
              "is published at (jitter and offsets between streams kept)", read_only=True),
    ParamSpec("loop", False, "play the bag again from its start once played, until stopped (stamps jump back "
              "each pass, a controller restart to the twin; with restamp each pass follows the last)", read_only=True),
    ParamSpec("start_paused", False, "wait for ~/resume before the first message", read_only=True),
    ParamSpec("await_subscribers", 0, "subscriptions matched on the first topic played before the first message "
              "(the launcher sets its graph's count), waiting at most await_timeout_s", "subscriptions", 0, 1000,
              read_only=True),
    ParamSpec("await_topic_subscribers", "", "TOPIC=N,…: subscriptions matched on each of these played topics "
              "(relative to the namespace; the launcher sets its graph's measured-power consumers) before the "
              "first message, within the same await_timeout_s", read_only=True,
              validate=lambda v: _subscriber_counts_error(str(v))),
    ParamSpec("drain_timeout_s", 60.0, "after the last message, the longest wait for tail_dynamics and motor_power "
              "in the namespace (seen on /diagnostics) to have handled every command played, its bag_recorder to "
              "have written them, and every reliable subscription to have acknowledged them", "s", 0.0, 3600.0,
              read_only=True),
    ParamSpec("max_lead", 4000, "most messages of a topic published ahead of what tail_dynamics, motor_power and "
              "bag_recorder in the namespace have taken of it (their /diagnostics counters, once a second); under "
              "the twin's queue depth (5000), so a rate faster than the graph holds the playback instead of "
              "overflowing a queue; 0 = no limit", "messages", 0, 1_000_000, read_only=True),
    ParamSpec("exit_when_done", True, "stop the node once the bag is played (false: stay up, e.g. for a "
              "transient-local topic's late joiners)", read_only=True),
)

LAG_WARN_S = 0.05
"""A message published this much later than due makes the status WARN (the host cannot keep the pace)."""
PREFETCH = 4096
"""Messages read ahead of the playback by a reader thread (0: read in the publishing thread). Reading
a bag goes chunk by chunk, and a chunk of a bag with many other topics took 10-20 ms to get through."""


def subscriber_counts(text: str) -> dict[str, int]:
    """``TOPIC=N,…`` as {topic: N}; ValueError on a malformed item or a count below 0."""
    counts: dict[str, int] = {}
    for item in (i.strip() for i in text.split(",")):
        if not item:
            continue
        topic, sep, count = item.rpartition("=")
        if not sep or not topic.strip() or not count.strip().isdigit():
            raise ValueError(f"{item!r} is not TOPIC=N (N a count of subscriptions)")
        counts[topic.strip()] = int(count)
    return counts


def _subscriber_counts_error(text: str) -> str | None:
    try:
        subscriber_counts(text)
    except ValueError as exc:
        return f"await_topic_subscribers: {exc}"
    return None


def _behind(last: tuple[Any, ...] | None, sent: int) -> str:
    """The drain's last progress ((handled, accepted, samples), not recorded) in words."""
    if last is None:
        return "tail_dynamics has not reported"
    (handled, accepted, samples), behind = last
    return (f"{handled} of {sent} commands handled, {accepted} accepted, {samples} samples published"
            + (f"; not recorded yet: {', '.join(behind)}" if behind else ""))


def _qos(topic: PlayTopic) -> QoSProfile:
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=5000, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if topic.transient_local
                      else DurabilityPolicy.VOLATILE)


class BagPlayer(TwinNode):
    """The ``bag_player`` node (see the module docstring)."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("bag_player", SPECS, **kwargs)
        if not self.param("bag"):
            raise ValueError("bag is required (the bag directory to play)")
        try:
            self.plan = PlayPlan(Path(self.param("bag")), self.param("topics"),
                                 start_offset_s=self.param("start_offset_s"), duration_s=self.param("duration_s"))
        except (BagError, ValueError) as exc:
            raise ValueError(str(exc)) from None
        self._pubs: list[Any] = []
        self.skipped_topics: dict[str, str] = {}
        for topic in self.plan.topics:
            try:
                cls = message_class(topic.type_name)
            except (ImportError, AttributeError, ValueError) as exc:
                self.skipped_topics[topic.source] = f"{topic.type_name} not installed ({exc})"
                self._pubs.append(None)
                continue
            self._pubs.append(self.create_publisher(cls, topic.target, _qos(topic)))
        if all(p is None for p in self._pubs):
            self.plan.close()
            raise ValueError(f"no topic of {self.plan.path} can be published: "
                             + "; ".join(f"{k}: {v}" for k, v in self.skipped_topics.items()))
        for source, why in self.skipped_topics.items():
            self.diagnostics.refuse("unknown_type", f"{source} is not played: {why}")
        self._first = next(i for i, p in enumerate(self._pubs) if p is not None)
        wanted = {self.resolve_topic_name(t): n for t, n in
                  subscriber_counts(str(self.param("await_topic_subscribers"))).items()}
        # subscriptions awaited on each topic played (both parameters are read-only: resolved once)
        self._await_counts = [0 if p is None else max(wanted.get(p.topic_name, 0),
                                                      self.param("await_subscribers") if i == self._first else 0)
                              for i, p in enumerate(self._pubs)]
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._wake = threading.Event()
        self._pacer: Pacer | None = None
        self._start_paused = bool(self.param("start_paused"))
        self._restamp = bool(self.param("restamp"))
        self._shift_ns: int | None = None
        self.published = [0] * len(self.plan.topics)
        self.position_ns = 0
        self.lag_max_s = 0.0
        self.late = {1e-3: 0, 1e-2: 0}      # messages published more than 1 ms, 10 ms after due
        self._lag_recent_s = 0.0
        self.passes = 0                         # whole passes played (loop)
        span_ns = self.plan.stop_ns - self.plan.start_ns
        self._pass_ns = span_ns + span_ns // max(1, self.plan.messages_total - 1)
        self.draining = False                   # played; waiting for the twin to handle the last commands
        self.drain_s = (0.0, 0.0)               # how long the drain waited [s]: for the graph, for the acks
        self.done = False
        self._status: dict[str, dict[str, str]] = {}     # node name → its latest /diagnostics values
        self._commands = [i for i, t in enumerate(self.plan.topics)
                          if self.resolve_topic_name(t.target) == self.resolve_topic_name(REEL_COMMAND.name)]
        self._lead = LeadGate(int(self.param("max_lead")), self._takers())
        self._lead_lock = threading.Lock()
        self._progress = threading.Event()       # a node in the namespace reported
        self.holds = 0                           # messages held for the twin (max_lead)
        self.held_s = 0.0                        # how long in all [s]
        self.create_subscription(DiagnosticArray, DIAGNOSTICS.name, self._on_diagnostics, qos_profile(DIAGNOSTICS))
        self.create_service(Trigger, "~/pause", self._on_pause)
        self.create_service(Trigger, "~/resume", self._on_resume)
        self.add_post_set_parameters_callback(self._on_parameters_set)
        self._thread = threading.Thread(target=self._run, name="bag_player", daemon=True)
        self._thread.start()

    def awaiting(self) -> list[str]:
        """Besides the publishers awaited, the subscriptions still missing on the topics played.

        ``await_subscribers`` on the first topic played, ``await_topic_subscribers`` on theirs (a
        topic not played is not waited for).
        """
        short = []
        for pub, count in zip(self._pubs, self._await_counts, strict=True):
            if pub is not None and (need := count - pub.get_subscription_count()) > 0:
                short.append(f"{need} more subscriptions on {pub.topic_name}")
        return super().awaiting() + short

    def _takers(self) -> dict[int, list[str]]:
        """Played topic index → the counters (:meth:`_counters`) that take it."""
        state = self.resolve_topic_name(MOTOR_STATE.name)
        takers = {}
        for i, pub in enumerate(self._pubs):
            if pub is not None:
                takers[i] = [f"bag_recorder count {pub.topic_name}"]
                if i in self._commands:
                    takers[i] += ["tail_dynamics handled", "motor_power samples", f"bag_recorder count {state}"]
        return takers

    @staticmethod
    def _counters(node: str, values: dict[str, str]) -> Iterator[tuple[str, int]]:
        """The counters of one node's /diagnostics values that say how much of the playback it has taken."""
        try:
            if node == "tail_dynamics" and "commands_accepted" in values:
                yield "tail_dynamics handled", (int(values["commands_accepted"])
                                                + int(values.get("refused_total", 0)))
            elif node == "motor_power" and "samples" in values:
                yield "motor_power samples", int(values["samples"])
            elif node == "bag_recorder":
                yield from ((f"bag_recorder {k}", int(v)) for k, v in values.items()
                            if k.startswith("count ") and v.isdigit())
        except ValueError:
            return

    def _on_diagnostics(self, msg: Any) -> None:
        ns = self.get_namespace().rstrip("/")
        now = time.monotonic()
        for status in msg.status:
            for node in ("tail_dynamics", "motor_power", "bag_recorder"):
                if status.name == f"{ns}/{node}":
                    self._status[node] = values = {kv.key: kv.value for kv in status.values}
                    with self._lead_lock:
                        for name, count in self._counters(node, values):
                            self._lead.report(name, count, now)
                    self._progress.set()

    def _hold_for_twin(self, index: int) -> bool:
        """Wait while topic ``index`` is ``max_lead`` messages ahead of a node that takes it (LeadGate).

        Whether it waited: the message is then due again (a pause may have come meanwhile).
        """
        since: float | None = None
        while not self._stop.is_set() and self.context.ok():
            now = time.monotonic()
            with self._lead_lock:
                dropped = len(self._lead.dropped)
                holder = self._lead.holder(index, self.published[index], now, now if since is None else since)
                for name in self._lead.dropped[dropped:]:
                    self.get_logger().warning(f"{name} has not moved for {self._lead.stall_s:g} s while the "
                                              "playback waited on it: no longer waited for")
            if holder is None:
                break
            if since is None:
                since = now
                self.holds += 1
            self._progress.wait(0.1)
            self._progress.clear()
        if since is not None:
            self.held_s += time.monotonic() - since
        return since is not None

    def _graph_progress(self) -> tuple[int, int, int] | None:
        """How far the twin has got: (commands handled, of them accepted, motor_power's samples).

        Handled is accepted or refused by tail_dynamics; samples is −1 without a motor_power; None
        before tail_dynamics reports.
        """
        tail = self._status.get("tail_dynamics")
        if tail is None:
            return None
        motor = self._status.get("motor_power", {})
        try:
            accepted = int(tail.get("commands_accepted", 0))
            return accepted + int(tail.get("refused_total", 0)), accepted, int(motor.get("samples", -1))
        except ValueError:
            return None

    def _not_recorded(self, samples: int) -> tuple[str, ...]:
        """What the namespace's bag_recorder (its /diagnostics) has not written yet, as "topic n of N".

        Every message played, and motor_power's ``samples`` motor states. Topics it does not record
        are not waited for; nothing without a recorder.
        """
        recorder = self._status.get("bag_recorder")
        if recorder is None:
            return ()
        wanted = {p.topic_name: self.published[i] for i, p in enumerate(self._pubs) if p is not None}
        if samples >= 0:
            wanted[self.resolve_topic_name(MOTOR_STATE.name)] = samples
        return tuple(f"{topic} {got} of {n}" for topic, n in wanted.items()
                     if (got := recorder.get(f"count {topic}", "")).isdigit() and int(got) < n)

    def _await_graph(self) -> None:
        """Wait until the twin in this namespace has handled, and its recorder written, every command played.

        tail_dynamics has accepted or refused as many commands as were published, motor_power has a
        sample for each accepted one, and bag_recorder has written every message played and every
        motor state (a rate over 1 leaves them behind, and a message lost on the way comes again only
        at its writer's next heartbeat). No twin on /diagnostics: no wait. Progress
        that stops for 5 s, or ``drain_timeout_s``, ends the wait with a warning.
        """
        sent = sum(self.published[i] for i in self._commands)
        deadline = time.monotonic() + float(self.param("drain_timeout_s"))
        last: tuple[Any, ...] | None = None
        last_change = time.monotonic()
        while not self._stop.is_set() and self.context.ok():
            progress = self._graph_progress()
            if progress is None and time.monotonic() > last_change + 1.5:
                return                                      # no twin reports here
            if progress is not None:
                handled, accepted, samples = progress
                behind = self._not_recorded(samples)
                if handled >= sent and (samples < 0 or samples >= accepted) and not behind:
                    return
                if (progress, behind) != last:
                    last, last_change = (progress, behind), time.monotonic()
            if time.monotonic() > deadline or time.monotonic() > last_change + 5.0:
                self.get_logger().warning(f"the twin has not caught up with the playback: {_behind(last, sent)}; "
                                          "stopping all the same")
                return
            self._stop.wait(0.1)

    def _await_acks(self) -> None:
        """Wait until every reliable subscription has acknowledged every message played.

        A reliable message lost on the way is sent again once its reader reports the gap, at the
        writer's next heartbeat (fish_twin's Fast DDS profile: 100 ms; Fast DDS's default: 3 s), so
        "played" is not "received". The recorder writes what its queues hold at the stop; what it
        never acknowledged it never got. Polled without blocking (a blocking wait would sit in the
        middleware for its whole timeout) every 20 ms, at most ``drain_timeout_s``, then warns.
        """
        deadline = time.monotonic() + float(self.param("drain_timeout_s"))
        waiting = [p for p in self._pubs if p is not None]
        while not self._stop.is_set() and self.context.ok():
            waiting = [p for p in waiting if not p.wait_for_all_acked(Duration(seconds=0))]
            if not waiting:
                return
            if time.monotonic() > deadline:
                self.get_logger().warning("not every subscription acknowledged the last messages on "
                                          f"{', '.join(p.topic_name for p in waiting)}: stopping all the same")
                return
            self._stop.wait(0.02)

    def _on_pause(self, request: Any, response: Any) -> Any:
        with self._lock:
            if self._pacer is None:
                changed = not self._start_paused
                self._start_paused = True
            else:
                changed = self._pacer.pause(time.monotonic())
        response.success = changed
        response.message = "paused" if changed else "already paused"
        return response

    def _on_resume(self, request: Any, response: Any) -> Any:
        with self._lock:
            if self._pacer is None:
                changed = self._start_paused
                self._start_paused = False
            else:
                changed = self._pacer.resume(time.monotonic())
        self._wake.set()
        response.success = changed
        response.message = "playing" if changed else "not paused"
        return response

    def _on_parameters_set(self, params: list[Any]) -> None:
        for p in params:
            if p.name == "rate":
                with self._lock:
                    if self._pacer is not None:
                        self._pacer.set_rate(float(p.value), time.monotonic())
                self._wake.set()

    def _wait_until(self, offset_ns: int) -> bool:
        """Sleep until ``offset_ns`` is due (through pauses and rate changes); False if stopping."""
        while not self._stop.is_set() and self.context.ok():
            with self._lock:
                assert self._pacer is not None
                wait = self._pacer.due_s(offset_ns) - time.monotonic()
            if wait <= 0:
                return True
            self._wake.wait(min(wait, 0.1))
            self._wake.clear()
        return False

    def _read_ahead(self, out: queue.Queue[tuple[int, int, bytes] | BaseException | None]) -> None:
        """Put the bag's messages into ``out`` (then None; an exception if the bag cannot be read on)."""
        try:
            for item in self.plan.messages():
                while not self._stop.is_set():
                    try:
                        out.put(item, timeout=0.1)
                        break
                    except queue.Full:
                        continue
                if self._stop.is_set():
                    return
            out.put(None)
        except Exception as exc:
            out.put(exc)

    def _messages(self) -> Iterator[tuple[int, int, bytes]]:
        """The plan's messages, read ahead from now on by a thread of their own (:data:`PREFETCH`)."""
        if PREFETCH <= 0:
            return self.plan.messages()
        ahead: queue.Queue[tuple[int, int, bytes] | BaseException | None] = queue.Queue(maxsize=PREFETCH)
        threading.Thread(target=self._read_ahead, args=(ahead,), name="bag_player_reader", daemon=True).start()

        def taken() -> Iterator[tuple[int, int, bytes]]:
            while not self._stop.is_set():
                try:
                    item = ahead.get(timeout=0.1)
                except queue.Empty:
                    continue
                if item is None:
                    return
                if isinstance(item, BaseException):
                    raise item
                yield item
        return taken()

    def _run(self) -> None:
        messages = self._messages()          # the reader fills its queue meanwhile
        deadline = time.monotonic() + float(self.param("await_timeout_s"))
        while self.awaiting() and time.monotonic() < deadline and not self._stop.is_set() and self.context.ok():
            self._stop.wait(0.01)
        while self._start_paused and not self._stop.is_set() and self.context.ok():
            self._wake.wait(0.1)
            self._wake.clear()
        # What start-up made (modules, message classes, the bag's index) is never scanned by the
        # collector again: a full collection over it held every thread for 10-30 ms (an 8 s bag read
        # inline: 20-33 messages over 10 ms late without, 0-1 with; side by side in docs/performance.md).
        gc.freeze()
        publish = guarded(self, self._publish)
        with self._lead_lock:
            self._lead.start()
        while True:
            with self._lock:
                rate = self._pacer.rate if self._pacer is not None else self.param("rate")
                self._pacer = Pacer(rate, time.monotonic())
            try:
                for offset_ns, index, raw in messages:
                    # held for the twin: due again (a pause or a rate change may have come meanwhile)
                    while self._wait_until(offset_ns):
                        if not self._hold_for_twin(index):
                            break
                    else:
                        return
                    publish(offset_ns, index, raw)
            except Exception as exc:       # the bag cannot be read on (a damaged chunk): end the playback there
                self.diagnostics.refuse("unreadable_bag", f"{self.plan.path}: cannot read on after "
                                        f"{self.position_ns / NS_PER_S:.3f} s ({type(exc).__name__}: {exc})")
                break
            if not self.param("loop") or self._stop.is_set() or not self.context.ok():
                break
            self.passes += 1
            if self._shift_ns is not None:
                # restamp: the next pass follows this one on the recording's own time (its span and one
                # mean spacing later), whatever the rate, so stamps keep rising across the seam
                self._shift_ns += self._pass_ns
            messages = self._messages()
        self.draining = True
        started = time.monotonic()
        self._await_graph()
        graph_done = time.monotonic()
        self._await_acks()
        self.drain_s = (graph_done - started, time.monotonic() - graph_done)
        self.done = True
        self._finish()

    def _publish(self, offset_ns: int, index: int, raw: bytes) -> None:
        pub = self._pubs[index]
        self.position_ns = offset_ns
        if pub is None:
            return
        if self._restamp and self.plan.topics[index].stamped:
            if self._shift_ns is None:
                self._shift_ns = time.time_ns() - (self.plan.start_ns + offset_ns)
            try:
                raw = shift_stamp(raw, self._shift_ns)
            except ValueError as exc:
                self.diagnostics.refuse("bad_message", f"{self.plan.topics[index].source}: not restamped: {exc}")
                return
        pub.publish(raw)
        self.published[index] += 1
        with self._lock:
            lag = time.monotonic() - self._pacer.due_s(offset_ns) if self._pacer is not None else 0.0
        self._lag_recent_s = max(self._lag_recent_s, lag)
        self.lag_max_s = max(self.lag_max_s, lag)
        for bound in self.late:
            if lag > bound:
                self.late[bound] += 1

    def _finish(self) -> None:
        total = sum(self.published)
        expected = sum(t.messages for t, pub in zip(self.plan.topics, self._pubs, strict=True) if pub is not None)
        if total < expected and "unreadable_bag" not in self.diagnostics.refused:
            # rosbags passes over a chunk it cannot read; the index still counted its messages
            self.diagnostics.refuse("short_bag", f"{self.plan.path} gave {total} of the {expected} messages its "
                                    "index lists (a damaged chunk?)")
        print(f"{PLAY_DONE} {total} messages of {self.plan.messages_total} over "
              f"{self.plan.span_s:.3f} s of {self.plan.path}; {self.late[1e-3]} over 1 ms after due, "
              f"{self.late[1e-2]} over 10 ms, latest {self.lag_max_s * 1e3:.1f} ms; drained in "
              f"{self.drain_s[0]:.2f} s (the graph) + {self.drain_s[1]:.2f} s (acknowledgements); held "
              f"{self.holds} times, {self.held_s:.2f} s in all, for the twin (max_lead)", flush=True)
        if self.param("exit_when_done"):
            self.context.try_shutdown()

    def on_shutdown(self) -> None:
        """Stop the playback thread, close the bag and print the counters."""
        if not hasattr(self, "_thread") or self._stop.is_set():
            # not built to the end (a bad bag: rclpy destroys such a node too), or stopped already
            if hasattr(self, "plan"):
                self.plan.close()
            return
        self._stop.set()
        self._wake.set()
        if self._thread is not threading.current_thread():
            self._thread.join(timeout=2.0)
        self.plan.close()
        if not self.done:
            print(f"[fish_twin] bag_player stopped after {sum(self.published)} of {self.plan.messages_total} "
                  f"messages ({self.position_ns / NS_PER_S:.3f} of {self.plan.span_s:.3f} s)", flush=True)

    def destroy_node(self) -> None:
        """Stop the playback thread, then destroy the node."""
        self.on_shutdown()
        super().destroy_node()

    def diagnostic_report(self) -> tuple[int, str, dict[str, Any]]:
        """The node's status for ``/diagnostics``: (level, message, values)."""
        with self._lock:
            paused = self._start_paused if self._pacer is None else self._pacer.paused
            rate = self._pacer.rate if self._pacer is not None else self.param("rate")
        lag, self._lag_recent_s = self._lag_recent_s, 0.0
        state = "done" if self.done else "draining" if self.draining else "paused" if paused else "playing"
        level, note = OK, ""
        if lag > LAG_WARN_S and not self.done:
            level, note = WARN, f"; {lag * 1e3:.0f} ms behind the recording's timing (host too slow for rate {rate:g})"
        if self.skipped_topics:
            level, note = WARN, note + f"; {len(self.skipped_topics)} topics not played (type not installed)"
        damaged = self.diagnostics.refused["short_bag"] + self.diagnostics.refused["unreadable_bag"]
        if damaged:
            level, note = WARN, note + "; the bag could not be read whole"
        values: dict[str, Any] = {
            "state": state, "rate": rate, "position_s": self.position_ns / NS_PER_S, "span_s": self.plan.span_s,
            "messages_published": sum(self.published), "messages_total": self.plan.messages_total,
            "passes_completed": self.passes,
            "lag_max_s": self.lag_max_s, "late_over_1ms": self.late[1e-3], "late_over_10ms": self.late[1e-2],
            "held_for_twin": self.holds, "held_for_twin_s": self.held_s,
            "bag": str(self.plan.path)}
        values.update({f"published {t.source} -> {t.target}": n for t, n in zip(self.plan.topics, self.published,
                                                                                  strict=True)})
        return level, (f"{state} {self.position_ns / NS_PER_S:.1f} of {self.plan.span_s:.1f} s of "
                       f"{self.plan.path.name}" + note), values


def main(args: Sequence[str] | None = None) -> int:
    """Run the node until the bag is played (``exit_when_done``) or a stop signal; the exit code."""
    return run_node(BagPlayer, args)


if __name__ == "__main__":
    raise SystemExit(main())
