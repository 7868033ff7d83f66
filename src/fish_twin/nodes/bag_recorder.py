"""bag_recorder: records topics into a rosbag2 bag (MCAP by default, sqlite3 as an option).

The twin's topics, a real fish's measured power (``motor/state_measured``, ``motor/power_measured``)
and ``/diagnostics`` are subscribed at start-up with their known types, so
nothing published after the recorder is up is missed; further topics matching ``topic_regex``
(or listed in ``topics``) are discovered from the graph every ``discovery_period_s`` with the
QoS their publishers offer. Messages are stored as received (raw CDR, no re-serialization),
with the receive time as the log time. The bag carries the twin's parameters in its metadata
(``custom_data``: both parameter files and the installed κ1). SIGINT/SIGTERM close the bag;
after a SIGKILL at most ``flush_period_s`` of data is lost and ``fish-twin bag recover``
rebuilds the bag. In sim mode the recorder is a lockstep consumer: it acks ``motor/state``, or
the last of reel/command → tail/joint_states → motor/state it records (none: no consumer). A
message on a stamped topic of the chain (reel/command, tail/joint_states, tail/wrench,
motor/state) not stamped after the last one recorded there is a respawned node repeating its
predecessor's output: it is dropped (``sim_repeats_dropped`` in /diagnostics).
"""

from __future__ import annotations

import functools
import re
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.clock import Clock
from rclpy.clock_type import ClockType
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from std_msgs.msg import Float64MultiArray

from fish_twin.bag.deaf import DeafWatch
from fish_twin.bag.repeats import RepeatFilter
from fish_twin.bag.writer import BagWriter
from fish_twin.interfaces import (
    MOTOR_POWER_STATS,
    MOTOR_STATE,
    RECORDED_ABSOLUTE,
    RECORDED_INPUTS,
    REEL_COMMAND,
    TAIL_JOINT_STATES,
    TAIL_WRENCH,
    TWIN_TOPICS,
    QosKind,
    recorder_takes,
    topic_by_name,
)
from fish_twin.model.params import FishParams, default_params_path
from fish_twin.nodes.diagnostics import OK, WARN
from fish_twin.nodes.lockstep import LockstepAck
from fish_twin.nodes.messages import message_class
from fish_twin.nodes.parameters import ParamSpec
from fish_twin.nodes.run import run_node
from fish_twin.nodes.stamps import BurstClock
from fish_twin.nodes.twin_node import TwinNode, create_draining_subscription, guarded, take_queued
from fish_twin.paths import config_file


def specs(fish: FishParams) -> tuple[ParamSpec, ...]:
    """The node's parameters; defaults come from the fish parameter file."""
    return (
        ParamSpec("output_dir", "", "bag directory to create (must not exist)", read_only=True),
        ParamSpec("storage", "mcap", "rosbag2 storage", choices=("mcap", "sqlite3"), read_only=True),
        ParamSpec("topics", "", "extra topics, comma separated (relative names resolve in the namespace)",
                  read_only=True),
        ParamSpec("topic_regex", "", "also record discovered topics matching this regex", read_only=True),
        ParamSpec("twin_topics", True, "record the twin's topics and /diagnostics", read_only=True),
        ParamSpec("split_duration_s", 0.0, "start a new bag part after this long; 0 = never", "s", 0.0, 1e6,
                  read_only=True),
        ParamSpec("split_size_mb", 0.0, "start a new bag part after this much data; 0 = never", "MB", 0.0, 1e6,
                  read_only=True),
        ParamSpec("flush_period_s", 1.0, "data time between flushes to disk (bounds the loss on a crash)", "s",
                  0.05, 60.0, read_only=True),
        ParamSpec("discovery_period_s", 1.0, "how often the graph is searched for topics", "s", 0.1, 60.0),
        ParamSpec("deaf_timeout_s", 10.0, "stop (for --respawn to restart it) if nothing has arrived this long "
                  "while reel/command has publishers (a transport left broken by a killed process); 0 = never",
                  "s", 0.0, 3600.0, read_only=True),
        ParamSpec("twin_params_file", str(config_file("twin.params.yaml")), "node parameter file stored in the "
                  "bag's metadata", read_only=True),
    )


def bag_qos(profile: QoSProfile) -> Qos:
    """rclpy QoS → the rosbags metadata form (offered_qos_profiles)."""
    zero = QosTime(0, 0)
    return Qos(history=QosHistory.KEEP_LAST, depth=profile.depth,
               reliability=QosReliability.RELIABLE if profile.reliability == ReliabilityPolicy.RELIABLE
               else QosReliability.BEST_EFFORT,
               durability=QosDurability.TRANSIENT_LOCAL if profile.durability == DurabilityPolicy.TRANSIENT_LOCAL
               else QosDurability.VOLATILE,
               deadline=zero, lifespan=zero, liveliness=QosLiveliness.AUTOMATIC,
               liveliness_lease_duration=zero, avoid_ros_namespace_conventions=False)


class BagRecorder(TwinNode):
    """The ``bag_recorder`` node (see the module docstring)."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("bag_recorder", specs, **kwargs)
        out = self.param("output_dir")
        if not out:
            raise ValueError("output_dir is required (the bag directory to create)")
        fish_file = Path(self.get_parameter("params_file").value or default_params_path())
        custom = {"fish_twin.fish_params": fish_file.read_text(encoding="utf-8"),
                  "fish_twin.fish_params_file": str(fish_file),
                  "fish_twin.aes_stiffness": repr(self.fish.aes_stiffness),
                  "fish_twin.namespace": self.get_namespace()}
        twin_file = Path(self.param("twin_params_file"))
        if twin_file.is_file():
            custom["fish_twin.twin_params"] = twin_file.read_text(encoding="utf-8")
        path = Path(out)
        if path.exists():
            # A respawned recorder never touches the bag it was writing (recover that one with
            # `fish-twin bag recover`): it continues in DIR.1, DIR.2, ...
            n = 1
            while path.with_name(f"{path.name}.{n}").exists():
                n += 1
            path = path.with_name(f"{path.name}.{n}")
            self.get_logger().warning(f"{out} exists: recording into {path}")
        self.writer = BagWriter(path, storage=self.param("storage"), flush_period_s=self.param("flush_period_s"),
                                split_duration_s=self.param("split_duration_s"),
                                split_size_bytes=int(self.param("split_size_mb") * 1e6), custom_data=custom)
        self.bad_types: dict[str, str] = {}
        self._subs: dict[str, Any] = {}
        self._stopping = False
        self._received = BurstClock(self)          # log time: the receive time of the burst being drained
        ns = self.get_namespace().rstrip("/")
        self._regex = re.compile(self.param("topic_regex")) if self.param("topic_regex") else None
        self._wanted = {self._resolve(t.strip()) for t in self.param("topics").split(",") if t.strip()}
        for topic in (*TWIN_TOPICS, *RECORDED_INPUTS, *RECORDED_ABSOLUTE):
            # A twin topic named in ``topics`` or matched by ``topic_regex`` is subscribed at once too
            # (its type is known): found by discovery ~1 s later, a sim-mode run at `max` had
            # recorded 286 of its 2000 commands.
            if recorder_takes(topic.resolve(ns), ns, twin_topics=self.param("twin_topics"),
                              topics=self.param("topics"), topic_regex=self.param("topic_regex")):
                self._subscribe(topic.resolve(ns), topic.type_name, None)
        self._stats_topic = MOTOR_POWER_STATS.resolve(ns)
        chain = [t.resolve(ns) for t in (REEL_COMMAND, TAIL_JOINT_STATES, MOTOR_STATE)]
        # Sim mode acks the last topic of the chain it records (motor/state with the twin's topics).
        recorded = [t for t in chain if t in self._subs]
        self._ack_topic = recorded[-1] if recorded else None
        self.lockstep = LockstepAck(self, ready=lambda: self._matched(recorded))
        self._commands_topic = chain[0]
        # Sim mode: stamps on these topics rise by construction (the lockstep grid); one not after
        # the last recorded is a respawned node repeating what its predecessor published.
        self._repeats = RepeatFilter(t.resolve(ns) for t in (REEL_COMMAND, TAIL_JOINT_STATES, TAIL_WRENCH,
                                                              MOTOR_STATE))
        self._chain = chain
        self._deaf = DeafWatch(self.param("deaf_timeout_s"))
        self._tail_accepted = self._tail_accepted_at_start = -1   # tail_dynamics' count in /diagnostics
        # Its own /diagnostics reaches it in-process even when it hears no other process.
        self._own_status = f"{self.get_namespace().rstrip('/')}/{self.get_name()}"
        self._own_diagnostics = 0
        if self.param("deaf_timeout_s") > 0:
            self.create_timer(1.0, self._watchdog, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.create_timer(self.param("discovery_period_s"), self._discover)

    def _watchdog(self) -> None:
        """Stop if this process hears nothing of a graph that runs (:class:`~fish_twin.bag.deaf.DeafWatch`).

        Not in sim mode (lockstep holds the graph there, and a deaf recorder holds it too).
        """
        counts = self.writer.counts()
        if self.lockstep.enabled:
            self._deaf.reset()
            return
        # Only what it records can tell: a topic it does not record (``twin_topics`` off, ``topics``
        # without it) counts as unpublished, and so does /diagnostics (then neither the commands
        # tail_dynamics accepted nor "nothing from other processes" is known).
        recorded = [t in self._subs for t in self._chain]
        diagnostics = "/diagnostics" in self._subs
        deaf = self._deaf.tick(
            time.monotonic(), chain_counts=[counts.get(t, 0) for t in self._chain],
            chain_published=[r and self.count_publishers(t) > 0 for t, r in zip(self._chain, recorded, strict=True)],
            total=sum(counts.values()) - self._own_diagnostics,     # its own status arrives in-process
            diagnostics_published=diagnostics and self.count_publishers("/diagnostics") > 1,
            tail_accepting=recorded[0] and diagnostics and self._tail_accepted > self._tail_accepted_at_start)
        if deaf:
            self.get_logger().error(f"heard nothing of {self._commands_topic} or the chain after it for "
                                    f"{self.param('deaf_timeout_s'):g} s while the graph runs: stopping "
                                    "(a respawn starts afresh)")
            print("[fish_twin] bag_recorder deaf: stopping", flush=True)
            self.context.try_shutdown()

    def _note_tail(self, msg: DiagnosticArray) -> None:
        if all(status.name == self._own_status for status in msg.status):
            self._own_diagnostics += 1
        for status in msg.status:
            if status.name.endswith("/tail_dynamics"):
                for kv in status.values:
                    if kv.key == "commands_accepted" and kv.value.isdigit():
                        self._tail_accepted = int(kv.value)
                        if self._tail_accepted_at_start < 0:
                            self._tail_accepted_at_start = self._tail_accepted

    def awaiting(self) -> list[str]:
        """The ``await_publishers`` topics it records (subscribed, or named in ``topics``) not matched yet.

        The launcher awaits the chain; with ``twin_topics`` off the recorder may not record it,
        and would wait ``await_timeout_s`` for publishers it never subscribes to.
        """
        return [t for t in super().awaiting() if t in self._subs or t in self._wanted]

    def _matched(self, chain: list[str]) -> bool:
        """Every subscription has matched the publishers the graph shows, and the chain has some."""
        subs = self._subs
        return all(t in subs and subs[t].get_publisher_count() > 0 for t in chain) and all(
            s.get_publisher_count() >= self.count_publishers(t) for t, s in subs.items())

    def _resolve(self, name: str) -> str:
        return name if name.startswith("/") else f"{self.get_namespace().rstrip('/')}/{name}"

    def _qos_for(self, topic: str, known: str | None) -> QoSProfile:
        """Reliable unless a publisher is best effort; transient-local only if every publisher is."""
        infos = self.get_publishers_info_by_topic(topic)
        if infos:
            reliable = all(i.qos_profile.reliability == ReliabilityPolicy.RELIABLE for i in infos)
            latched = all(i.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for i in infos)
        else:   # not published yet: what the twin offers on it (or reliable, volatile)
            known_topic = topic_by_name(topic, self.get_namespace())
            latched = known_topic is not None and known_topic.qos is QosKind.LATCHED
            reliable = topic != "/clock"
        # A deep queue for streams, even transient-local ones (sim mode keeps the tail states); only
        # the table's latched topics are slow enough for 10.
        known_latched = (known_topic := topic_by_name(topic, self.get_namespace())) is not None and \
            known_topic.qos is QosKind.LATCHED
        return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10 if latched and known_latched else 5000,
                          reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
                          durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)

    def _subscribe(self, topic: str, type_name: str, qos: QoSProfile | None) -> None:
        if topic in self._subs or topic in self.bad_types:
            return
        try:
            cls = message_class(type_name)
            profile = qos or self._qos_for(topic, type_name)
            self.writer.add_topic(topic, type_name, [bag_qos(profile)])
        except Exception as exc:
            self.bad_types[topic] = type_name
            self.diagnostics.refuse("unknown_type", f"{topic} ({type_name}): {exc}")
            return

        def on_message(data: bytes) -> None:
            self._on_message(topic, data)
        self._subs[topic] = create_draining_subscription(self, cls, topic, on_message, profile, raw=True,
                                                         on_drained=self._received.end_burst)

    def _discover(self) -> None:
        for topic, types in self.get_topic_names_and_types():
            if topic in self._subs or not types:
                continue
            if topic in self._wanted or (self._regex is not None and self._regex.search(topic)):
                self._subscribe(topic, types[0], self._qos_for(topic, types[0]))

    def _on_message(self, topic: str, data: bytes) -> None:
        if self.lockstep.enabled:
            keep, stamp = self._repeats.keep(topic, data)
            if not keep:
                return
            if topic == self._ack_topic and stamp is not None and not self._stopping:
                self.lockstep.handled(stamp)
        self.writer.write(topic, self._received.now_ns(), data)
        if topic == "/diagnostics" and self.param("deaf_timeout_s") > 0:
            self._note_tail(deserialize_message(data, DiagnosticArray))
        if topic == self._stats_topic:
            stats = deserialize_message(data, Float64MultiArray)
            if len(stats.data) > 8:
                self.writer.set_custom_data("fish_twin.aes_stiffness", repr(float(stats.data[8])))

    def diagnostic_report(self) -> tuple[int, str, dict[str, Any]]:
        """The node's status for ``/diagnostics``: (level, message, values)."""
        values: dict[str, Any] = {"written": self.writer.written, "topics": len(self._subs),
                                  "sim_repeats_dropped": self._repeats.dropped,
                                  "parts": len(self.writer.parts), "unknown_types": len(self.bad_types)}
        values.update({f"count {t}": n for t, n in self.writer.counts().items()})
        level = WARN if self.bad_types else OK
        return level, f"recording to {self.writer.path}", values

    def _take_the_rest(self) -> int:
        """Write what the subscriptions still hold; how many messages.

        A stop signal ends the spin between callbacks, not once every queue is empty: in sim mode
        the graph stops as soon as the recorder has acked the last motor/state, while the same
        burst's motor/power and aes/energy may still wait in their queues.
        """
        self._stopping = True                      # no acks now: the graph is going down
        return sum(take_queued(sub, guarded(self, functools.partial(self._on_message, topic)), 1_000_000)
                   for topic, sub in self._subs.items())

    def on_shutdown(self) -> None:
        """Write what is still queued, close the bag, print the final counters (the launcher and tests read them)."""
        try:
            taken = self._take_the_rest()
        finally:
            parts = self.writer.close()
        counts = ", ".join(f"{t}={n}" for t, n in sorted(self.writer.counts().items()))
        print(f"[fish_twin] bag_recorder closed {', '.join(map(str, parts))}: {self.writer.written} messages "
              f"({counts}); {taken} of them taken from the queues at the stop", flush=True)


def main(args: Sequence[str] | None = None) -> int:
    """Run the node until a stop signal; the exit code (see :func:`~fish_twin.nodes.run.run_node`)."""
    return run_node(BagRecorder, args)


if __name__ == "__main__":
    raise SystemExit(main())
