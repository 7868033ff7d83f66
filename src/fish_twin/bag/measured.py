"""``fish-twin analyze --power measured``: κ1* of a real fish from its recorded commands and measured power.

MODEL.md §5, live use: with the motor power P_meas measured on the fish and the installed κ1,
A = P_meas − κ1,inst·B, and B = g β φ̇D = β β̇ (M2) needs only the reel kinematics. Here they come
from the recorded command stream ``<ns>/reel/command``, through the estimator tail_dynamics uses
(:class:`~fish_twin.live.command.DriveTrack`: jittery, dropped, repeated and out-of-order commands,
motor-only or reel-only joints, controller restarts). P_meas is ``<ns>/motor/state_measured``
(effort T_m × velocity ω of the ``measured_joint``, M12) or ``<ns>/motor/power_measured`` (Float64 [W]).
Each sample is paired with B at its time and the windows of whole motor cycles are formed by
:class:`~fish_twin.live.measured.MeasuredPower`, as motor_power does with ``power_source: measured``.

Times: the commands' and measured states' header stamps (``stamps="header"``; a measured state
left unstamped, and every Float64, by the bag's receive time), or the bag's receive time for
everything (``stamps="receive"``: a controller and a motor driver whose clocks are not synchronised
with each other, or commands without stamps). No tail dynamics is simulated: the fish is measured.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np

from fish_twin.bag.analyze import (
    JOINT_STATE,
    BagAnalysis,
    bag_params,
    custom_data,
    decoded,
    open_reader,
    pooled_tune,
    power_stats,
)
from fish_twin.bag.errors import BagError
from fish_twin.interfaces import (
    COMMAND_JOINTS,
    MOTOR_POWER_MEASURED,
    MOTOR_POWER_STATS,
    MOTOR_STATE_MEASURED,
    REEL_COMMAND,
    stamp_ns,
)
from fish_twin.live.command import Command, CommandRejected, DriveTrack, StreamEvent, joint_map
from fish_twin.live.measured import MeasuredPower, checked_power, measured_power_of
from fish_twin.live.power_window import PowerStats
from fish_twin.model.kinematics import drive_from_motor
from fish_twin.model.params import FishParams

__all__ = ["MeasuredBag", "MeasuredRun", "Stamps", "analyze_measured_bag", "has_measured_power", "installed_stiffness",
           "measured_motion", "measured_windows", "pairing_error", "read_measured_bag"]

Stamps = Literal["header", "receive"]
TWO_PI = 2.0 * math.pi


@dataclass
class MeasuredRun:
    """What the measured analysis of one stream gave: windows, the paired samples and the counts."""

    windows: list[PowerStats]
    t: np.ndarray                      # measured samples' times [s]
    power: np.ndarray                  # their P_meas [W]
    commands: int = 0                  # commands the drive estimate took
    refused: Counter[str] = field(default_factory=Counter)   # commands refused, by reason
    restarts: int = 0                  # command streams started again (a gap, a controller restart)
    used: int = 0                      # measured samples paired with the drive
    unpaired: int = 0                  # measured samples outside every stream's span


def _streams(commands: list[Command], params: FishParams, run: MeasuredRun) -> list[np.ndarray]:
    """Per stream (the commands between restarts), rows (t [s], φm [rad], ω [rad/s], α [rad/s²]) at the stamps."""
    track = DriveTrack(params)
    streams: list[list[tuple[float, float, float, float]]] = [[]]
    for cmd in commands:
        try:
            event = track.push(cmd)
        except CommandRejected as exc:
            run.refused[exc.reason] += 1
            continue
        if event is StreamEvent.PENDING:
            continue
        if event is StreamEvent.STARTED and streams[-1]:
            streams.append([])
        run.commands += 1
        streams[-1].append((cmd.stamp_s, *track.motion_at(cmd.stamp_s)))
    run.restarts = len(streams) - 1
    return [np.asarray(rows, dtype=float).reshape(-1, 4) for rows in streams]


def _sorted(measured: list[tuple[float, float]]) -> tuple[np.ndarray, np.ndarray]:
    data = np.asarray(measured, dtype=float).reshape(-1, 2)
    order = np.argsort(data[:, 0], kind="stable")
    return data[order, 0], data[order, 1]


def measured_windows(commands: list[Command], measured: list[tuple[float, float]], params: FishParams, *,
                     aes_stiffness: float, pes_stiffness: float, cycles: int) -> MeasuredRun:
    """Windows of whole cycles of measured power (t [s], P [W]) driven by ``commands`` (in arrival order).

    Per accepted command the drive at its stamp (M1–M2, the stream's estimate) gives φm, ω and
    B = β β̇; a measured sample is paired with B interpolated at its time (MODEL.md §5). Each
    stream (the commands between restarts) is windowed on its own.
    """
    run = MeasuredRun(windows=[], t=np.empty(0), power=np.empty(0))
    m_t, m_p = _sorted(measured)
    taken = np.zeros(m_t.size, dtype=bool)
    for rows in _streams(commands, params, run):
        if len(rows) < 2:
            continue
        t, phi, omega, alpha = rows.T
        drive = drive_from_motor(phi, omega, params, alpha)
        b = np.asarray(drive.beta, dtype=float) * np.asarray(drive.beta_rate, dtype=float)
        inside = np.flatnonzero((m_t >= t[0]) & (m_t <= t[-1]) & ~taken)
        taken[inside] = True
        # Fed in time order, a measurement is paired as soon as the commands pass it: the live
        # node's history of 5000 rows is ample, and bounds the memory of a long recording.
        power = MeasuredPower(cycles, aes_stiffness=aes_stiffness, pes_stiffness=pes_stiffness)
        j = 0
        for i in range(t.size):
            run.windows += power.add_tail(float(t[i]), float(phi[i] % TWO_PI), float(omega[i]), float(b[i]))
            while j < inside.size and m_t[inside[j]] <= t[i]:
                run.windows += power.add_measured(float(m_t[inside[j]]), float(m_p[inside[j]]))
                j += 1
        run.used += power.used
    run.unpaired = int(np.count_nonzero(~taken))
    run.t, run.power = m_t[taken], m_p[taken]
    return run


def measured_motion(commands: list[Command], measured: list[tuple[float, float]], params: FishParams
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, MeasuredRun]:
    """(t [s], φm [rad], ω [rad/s], P [W]) at each measured sample inside a command stream, and the counts.

    φm and ω are the stream's drive estimate, linear between the commands' stamps (φm unwrapped
    within a stream, so a harmonic fit over φm sees one continuous motion).
    """
    run = MeasuredRun(windows=[], t=np.empty(0), power=np.empty(0))
    m_t, m_p = _sorted(measured)
    taken = np.zeros(m_t.size, dtype=bool)
    out: list[tuple[np.ndarray, ...]] = []
    for rows in _streams(commands, params, run):
        if len(rows) < 2:
            continue
        t, phi, omega = rows[:, 0], np.unwrap(np.mod(rows[:, 1], TWO_PI)), rows[:, 2]
        inside = np.flatnonzero((m_t >= t[0]) & (m_t <= t[-1]) & ~taken)
        taken[inside] = True
        out.append((m_t[inside], np.interp(m_t[inside], t, phi), np.interp(m_t[inside], t, omega), m_p[inside]))
    run.used = int(np.count_nonzero(taken))
    run.unpaired = int(m_t.size - run.used)
    if not out:
        return np.empty(0), np.empty(0), np.empty(0), np.empty(0), run
    t_o, phase, w, p = (np.concatenate(c) for c in zip(*out, strict=True))
    run.t, run.power = t_o, p
    return t_o, phase, w, p, run


def has_measured_power(path: Path) -> bool:
    """Whether the bag at ``path`` records a measured motor power (either form) in any namespace."""
    reader, _ = open_reader(path)
    try:
        topics = [c.topic for c in reader.connections if c.msgcount]
    finally:
        reader.close()
    return any(name.endswith("/" + t.name) for name in topics for t in (MOTOR_STATE_MEASURED, MOTOR_POWER_MEASURED))


def _topics(topics: dict[str, str], counts: Counter[str], path: Path, command_topic: str | None,
            measured_topic: str | None) -> tuple[str, str, str]:
    """(namespace, commands topic, measured topic) of the bag; raises :class:`BagError` saying why not.

    By default the namespace holding both ``reel/command`` and a measured power. Of the two measured
    topics, one that holds messages (the stamped state if both do): our recorder subscribes both,
    and a run records on one. ``command_topic``/``measured_topic`` name other topics (a controller's
    own names); the measured one is a JointState or a Float64, told by its type.
    """
    suffix = "/" + REEL_COMMAND.name
    have = ", ".join(f"{t} ({topics[t]})" for t in sorted(topics)) or "none"
    found: tuple[str, str, str] | None = None
    for name in sorted(t for t in topics if t.endswith(suffix)):
        ns = name[: -len(suffix)]
        present = [t.resolve(ns) for t in (MOTOR_STATE_MEASURED, MOTOR_POWER_MEASURED) if t.resolve(ns) in topics]
        if present:
            found = ns, name, sorted(present, key=lambda t: counts[t] == 0)[0]
            break
    if command_topic is None and measured_topic is None:
        if found is None:
            raise BagError(f"{path}: measured analysis needs */{REEL_COMMAND.name} and, in the same namespace, "
                           f"*/{MOTOR_STATE_MEASURED.name} or */{MOTOR_POWER_MEASURED.name} (topics: {have}; "
                           "other names: --command-topic, --measured-topic)")
        ns, commands, measured = found
    else:
        candidates = sorted(t for t in topics if t.endswith(suffix))
        commands = command_topic or (found[1] if found else candidates[0] if len(candidates) == 1 else "")
        measured = measured_topic or (found[2] if found else "")
        if not commands or not measured:
            raise BagError(f"{path}: give both --command-topic and --measured-topic (topics: {have})")
        ns = commands[: -len(suffix)] if commands.endswith(suffix) else (found[0] if found else "")
    for topic, kinds in ((commands, (JOINT_STATE,)), (measured, (JOINT_STATE, MOTOR_POWER_MEASURED.type_name))):
        if topic not in topics:
            raise BagError(f"{path}: no topic {topic} (topics: {have})")
        if topics[topic] not in kinds:
            raise BagError(f"{path}: {topic} is {topics[topic]} (expected {' or '.join(kinds)})")
    return ns, commands, measured


def _commands(reader: Any, topic: str, stamps: Stamps, joints: tuple[str, str], refused: Counter[str]
              ) -> tuple[list[tuple[int, Command]], int | None]:
    """(time [ns], command with a placeholder stamp) in arrival order; refusals counted by reason."""
    out: list[tuple[int, Command]] = []
    for log_ns, msg in decoded(reader, topic, refused):
        try:
            values = joint_map(msg, joints)
        except CommandRejected as exc:
            refused[exc.reason] += 1
            continue
        ns = log_ns if stamps == "receive" else stamp_ns(msg.header.stamp)
        if ns == 0:
            refused["zero_stamp"] += 1
            continue
        out.append((ns, Command.of_joints(0.0, values, joints)))
    return out, (out[0][0] if out else None)


def _measured(reader: Any, topic: str, state: bool, stamps: Stamps, joint: str, refused: Counter[str]
              ) -> list[tuple[int, float]]:
    """(time [ns], P_meas [W]) of each well-formed measured sample (``state``: a JointState, else Float64)."""
    out = []
    for log_ns, msg in decoded(reader, topic, refused):
        try:
            power = measured_power_of(msg, joint) if state else checked_power(float(msg.data))
        except CommandRejected as exc:
            refused[exc.reason] += 1
            continue
        ns = stamp_ns(msg.header.stamp) if state and stamps == "header" else 0
        out.append((ns or log_ns, power))
    return out


def installed_stiffness(given: float | None, recorded: list[PowerStats], custom: dict[str, str], path: Path,
                        option: str = "--aes-stiffness") -> tuple[float, str]:
    """The installed κ1 [N m], one for the whole recording, and where it came from.

    ``given``, else the recorded ``motor/power_stats`` windows' (refused if they differ), else the
    bag's metadata; else :class:`BagError` naming ``option``, the command-line way to give it.
    """
    if given is not None:
        return given, "given"
    values = sorted({round(w.aes_stiffness, 12) for w in recorded})
    if len(values) > 1:
        raise BagError(f"{path}: the installed AES stiffness changed during the recording ({values} N m in "
                       f"{MOTOR_POWER_STATS.name}): pass {option} for the span you analyse")
    if recorded:
        return recorded[-1].aes_stiffness, MOTOR_POWER_STATS.name
    default = float(custom.get("fish_twin.aes_stiffness", "nan"))
    if math.isfinite(default):
        return default, "bag metadata"
    raise BagError(f"{path}: installed AES stiffness unknown (no {MOTOR_POWER_STATS.name}, no metadata): "
                   f"pass {option}")


@dataclass
class MeasuredBag:
    """A bag's commands and measured power on one time axis: t [s] from the first usable command."""

    path: Path
    namespace: str
    command_topic: str
    measured_topic: str
    custom: dict[str, str]
    recorded: list[PowerStats]          # motor/power_stats, if the twin ran beside the fish
    commands: list[Command]             # in arrival order
    measured: list[tuple[float, float]]  # (t [s], P_meas [W]), the delay taken off
    refused: Counter[str]               # commands refused on reading, by reason
    measured_refused: Counter[str]

    def installed(self, given: float | None) -> tuple[float, str]:
        """The installed κ1 [N m] for the whole recording, and where it came from."""
        return installed_stiffness(given, self.recorded, self.custom, self.path)


def read_measured_bag(path: Path, *, stamps: Stamps = "header", measured_joint: str = "motor",
                      command_joints: tuple[str, str] = COMMAND_JOINTS, measured_delay_s: float = 0.0,
                      command_topic: str | None = None, measured_topic: str | None = None) -> MeasuredBag:
    """The commands and the measured power of the bag at ``path``; raises :class:`BagError` saying why not.

    The topics: ``<ns>/reel/command`` and ``<ns>/motor/state_measured`` or ``…/power_measured``,
    or the ones named (absolute names).

    ``measured_delay_s`` [s]: how much later than the motor's instant a measured sample is timed
    (transport, a driver's filter), taken off its time. Left uncorrected, a delay between the
    commands' and the measurements' times biases κ1*: about −5 % per ms at 6 Hz (docs/robustness.md).
    """
    if not math.isfinite(measured_delay_s):
        raise BagError(f"measured delay must be a finite number of seconds, got {measured_delay_s!r}")
    reader, paths = open_reader(path)
    try:
        topics = {c.topic: c.msgtype for c in reader.connections}
        counts: Counter[str] = Counter()
        for c in reader.connections:
            counts[c.topic] += c.msgcount
        ns, commands_topic, measured_topic = _topics(topics, counts, path, command_topic, measured_topic)
        stats_topic = MOTOR_POWER_STATS.resolve(ns)
        recorded = power_stats(reader, stats_topic) if stats_topic in topics else []
        refused: Counter[str] = Counter()
        commands, t0_ns = _commands(reader, commands_topic, stamps, command_joints, refused)
        measured_refused: Counter[str] = Counter()
        samples = _measured(reader, measured_topic, topics[measured_topic] == JOINT_STATE, stamps, measured_joint,
                            measured_refused)
    finally:
        reader.close()
    if t0_ns is None:
        why = f" ({dict(refused)})" if refused else ""
        raise BagError(f"{path}: no usable command on {commands_topic}{why}"
                       + ("; unstamped commands: try --stamps receive" if refused.get("zero_stamp") else ""))
    if not samples:
        raise BagError(f"{path}: no usable measured power on {measured_topic} ({dict(measured_refused)})")
    return MeasuredBag(
        path=Path(path), namespace=ns, command_topic=commands_topic, measured_topic=measured_topic,
        custom=custom_data(paths), recorded=recorded,
        commands=[Command(stamp_s=(ns_ - t0_ns) * 1e-9, motor_angle=c.motor_angle, motor_speed=c.motor_speed,
                          reel_angle=c.reel_angle, reel_rate=c.reel_rate) for ns_, c in commands],
        measured=[((ns_ - t0_ns) * 1e-9 - measured_delay_s, p) for ns_, p in samples],
        refused=refused, measured_refused=measured_refused)


def pairing_error(path: Path, what: str, run: MeasuredRun, samples: int) -> BagError:
    """The error for a bag whose measured samples gave too little: how many paired, and what to try."""
    return BagError(f"{path}: {what} ({run.used} of {samples} samples paired with {run.commands} commands; "
                    f"{run.unpaired} outside the commands' span"
                    + ("; do the commands and the measurements share a clock? try --stamps receive)"
                       if run.used == 0 else ")"))


def analyze_measured_bag(path: Path, *, params: FishParams | None = None, aes_stiffness: float | None = None,
                         skip_s: float = 1.0, stamps: Stamps = "header", measured_joint: str = "motor",
                         command_joints: tuple[str, str] = COMMAND_JOINTS, cycles: int | None = None,
                         measured_delay_s: float = 0.0, command_topic: str | None = None,
                         measured_topic: str | None = None) -> BagAnalysis:
    """Analyse the measured motor power of the bag at ``path``; raises :class:`BagError` with the reason.

    ``skip_s`` [s]: windows starting sooner after the first command are left out. ``cycles``:
    motor cycles per window (default: the recorded ``motor/power_stats``' own, else 6). The rest
    as :func:`read_measured_bag`.
    """
    bag = read_measured_bag(path, stamps=stamps, measured_joint=measured_joint, command_joints=command_joints,
                            measured_delay_s=measured_delay_s, command_topic=command_topic,
                            measured_topic=measured_topic)
    params = params if params is not None else bag_params(bag.custom, path)
    kappa, source = bag.installed(aes_stiffness)
    recorded, ns, measured_topic = bag.recorded, bag.namespace, bag.measured_topic
    measured_refused = bag.measured_refused
    k2 = recorded[-1].pes_stiffness if recorded else params.pes_stiffness
    n_cycles = cycles if cycles is not None else (int(recorded[0].cycles) if recorded else 6)
    run = measured_windows(bag.commands, bag.measured, params, aes_stiffness=kappa, pes_stiffness=k2, cycles=n_cycles)
    run.refused.update(bag.refused)
    samples = bag.measured
    windows = [w for w in run.windows if w.window_start_s >= skip_s]
    if not windows:
        raise pairing_error(path, f"no whole window of {n_cycles} cycles of measured power after the first "
                                  f"{skip_s:g} s", run, len(samples))
    result = pooled_tune(params, windows, k2)
    last = windows[-1]
    summary: dict[str, Any] = {
        "bag": str(path), "namespace": ns or "/", "power_source": "measured", "command_topic": bag.command_topic,
        "measured_topic": measured_topic,
        "stamps": stamps, "measured_delay_s": measured_delay_s, "commands": run.commands,
        "commands_refused": dict(run.refused), "stream_restarts": run.restarts, "samples": run.used,
        "samples_unpaired": run.unpaired, "samples_refused": dict(measured_refused), "windows": len(windows),
        "aes_stiffness_source": source, "installed_aes_stiffness": kappa,
        "kappa1_star_last_window": float(-last.ab_cov / last.b_var),
        **result.as_dict(),
        "aes_thickness_optimal_mm": result.aes_thickness_optimal * 1e3,
        "stock_thickness_mm": result.stock_thickness * 1e3,
        "power_mean_last_window": last.power_mean, "power_var_last_window": last.power_var,
    }
    return BagAnalysis(summary=summary, windows=windows, series={"t": run.t, "power": run.power})
