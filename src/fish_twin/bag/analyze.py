"""``fish-twin analyze``: power statistics and κ1* recomputed from a recorded bag.

Needs ``<ns>/tail/joint_states`` (θ1, θ̇1) and ``<ns>/motor/state`` (φm, ω, T_m) — from our
recorder, ``simulate --bag`` or ``ros2 bag record``. Per sample P = T_m ω, B = β β̇ = 4 θ1 θ̇1,
and A = P − κ1,inst·B, with the installed κ1 taken from the recorded ``motor/power_stats``
windows (or the bag's metadata, or given). Windows of whole motor cycles as in the live graph;
κ1* = −cov(A,B)/var B (M14) per window and pooled, bounded and rounded to stock with the model.
"""

from __future__ import annotations

import csv
import math
from collections import Counter
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from rosbags.highlevel import AnyReader

from fish_twin.bag.errors import BagError
from fish_twin.bag.reader import bag_paths, open_reader
from fish_twin.interfaces import MOTOR_POWER_STATS, MOTOR_STATE, TAIL_JOINT_STATES, TAIL_WRENCH, stamp_ns
from fish_twin.live.power_window import POWER_STATS_FIELDS, PowerStats, PowerWindow
from fish_twin.model.analysis import TuneResult, tune_from_quadratic
from fish_twin.model.params import FishParams, load_params, params_from_mapping
from fish_twin.model.stiffness import VarianceQuadratic, aes_stiffness_bounds

__all__ = ["BagAnalysis", "analyze_bag", "bag_params", "bag_paths", "custom_data", "decoded", "namespace",
           "open_reader", "pooled_tune", "power_stats"]

JOINT_STATE = "sensor_msgs/msg/JointState"


@dataclass(frozen=True)
class BagAnalysis:
    """A bag's analysis: the summary (κ1*, variances, amplitudes, thrust), its windows and series."""

    summary: dict[str, Any]
    windows: list[PowerStats]
    series: dict[str, np.ndarray]


def custom_data(paths: list[Path]) -> dict[str, str]:
    """The ``custom_data`` of the bags' metadata.yaml (later parts win)."""
    out: dict[str, str] = {}
    for p in paths:
        try:
            info = yaml.safe_load((p / "metadata.yaml").read_text(encoding="utf-8"))
            out.update(info["rosbag2_bagfile_information"].get("custom_data") or {})
        except (OSError, KeyError, TypeError, yaml.YAMLError):
            continue
    return out


def decoded(reader: AnyReader, topic: str, skipped: Counter[str] | None = None) -> Iterator[tuple[int, Any]]:
    """(receive time [ns], message) of every message on ``topic``, in the bag's order.

    One that does not deserialize (truncated, another definition under the same type name) is
    left out and counted in ``skipped`` under ``undecodable``: a bad message never ends an analysis.
    Messages the bag's index lists that could not be read at all (rosbags passes over a damaged
    chunk) are counted under ``unreadable`` once the topic is read to its end.
    """
    conns = [c for c in reader.connections if c.topic == topic]
    seen = 0
    for conn, log_ns, raw in reader.messages(connections=conns):
        seen += 1
        try:
            msg = reader.deserialize(raw, conn.msgtype)
        except Exception:
            if skipped is not None:
                skipped["undecodable"] += 1
            continue
        yield log_ns, msg
    listed = sum(int(getattr(c, "msgcount", 0) or 0) for c in conns)
    if skipped is not None and listed > seen:
        skipped["unreadable"] += listed - seen


def _series(reader: AnyReader, topic: str, fields: int, skipped: Counter[str] | None = None
            ) -> tuple[np.ndarray, np.ndarray]:
    """(stamps [ns], rows of the first ``fields`` positions, velocities, efforts).

    Short messages are left out and counted in ``skipped`` under ``short``, with :func:`decoded`'s counts.
    """
    stamps, rows = [], []
    for _, msg in decoded(reader, topic, skipped):
        row = [*msg.position[:fields], *msg.velocity[:fields], *msg.effort[:fields]]
        if len(row) != 3 * fields:
            if skipped is not None:
                skipped["short"] += 1
            continue
        stamps.append(stamp_ns(msg.header.stamp))
        rows.append(row)
    if not rows:
        raise BagError(f"{topic} holds no messages")
    return np.asarray(stamps, dtype=np.int64), np.asarray(rows, dtype=float)


def power_stats(reader: AnyReader, topic: str) -> list[PowerStats]:
    """Every well-formed ``motor/power_stats`` window recorded on ``topic``, in order."""
    out = []
    for _, msg in decoded(reader, topic):
        data = list(msg.data)
        if len(data) == len(POWER_STATS_FIELDS):
            out.append(PowerStats.from_list(data))
    return out


def analyze_bag(path: Path, *, params: FishParams | None = None, aes_stiffness: float | None = None,
                skip_s: float = 1.0) -> BagAnalysis:
    """Analyse the bag at ``path``; raises :class:`BagError` with a clear reason."""
    reader, paths = open_reader(path)
    try:
        return _analyze(reader, path, custom_data(paths), params, aes_stiffness, skip_s)
    finally:
        reader.close()


@dataclass(frozen=True)
class _Joined:
    """Tail and motor states at their common stamps; ``t`` [s] from the first one."""

    stamps_ns: np.ndarray
    t: np.ndarray
    theta1: np.ndarray
    theta_s: np.ndarray
    rate1: np.ndarray
    phase: np.ndarray
    omega: np.ndarray
    torque: np.ndarray


def namespace(topics: dict[str, str], path: Path) -> str:
    """The twin's namespace in the bag, after checking the two topics analysis needs."""
    suffix = "/" + TAIL_JOINT_STATES.name
    tails = [t for t in topics if t.endswith(suffix)]
    if not tails:
        raise BagError(f"{path}: missing topic */{TAIL_JOINT_STATES.name} "
                       f"(topics: {', '.join(sorted(topics)) or 'none'})")
    ns = tails[0][: -len(suffix)]
    need = [TAIL_JOINT_STATES.resolve(ns), MOTOR_STATE.resolve(ns)]
    missing = [t for t in need if t not in topics]
    if missing:
        raise BagError(f"{path}: missing topic(s) {', '.join(missing)}")
    wrong = [f"{t} is {topics[t]}" for t in need if topics[t] != JOINT_STATE]
    if wrong:
        raise BagError(f"{path}: unexpected type(s): {'; '.join(wrong)} (expected {JOINT_STATE})")
    return ns


def bag_params(custom: dict[str, str], path: Path) -> FishParams:
    """The parameter set stored in the bag's metadata, else config/fish.yaml."""
    if "fish_twin.fish_params" in custom:
        return params_from_mapping(yaml.safe_load(custom["fish_twin.fish_params"]), source=f"{path} metadata")
    return load_params()


def _joined(reader: AnyReader, ns: str, path: Path, skipped: Counter[str] | None = None) -> _Joined:
    t_ns, tail = _series(reader, TAIL_JOINT_STATES.resolve(ns), 2, skipped)
    m_ns, motor = _series(reader, MOTOR_STATE.resolve(ns), 1, skipped)
    common, it, im = np.intersect1d(t_ns, m_ns, assume_unique=False, return_indices=True)
    if common.size < 10:
        raise BagError(f"{path}: tail and motor states share only {common.size} stamps")
    return _Joined(stamps_ns=common, t=(common - common[0]) * 1e-9, theta1=tail[it, 0], theta_s=tail[it, 1],
                   rate1=tail[it, 2], phase=motor[im, 0], omega=motor[im, 1], torque=motor[im, 2])


def _installed_stiffness(j: _Joined, recorded: list[PowerStats], custom: dict[str, str],
                         given: float | None, path: Path) -> tuple[np.ndarray, str]:
    """κ1,inst [N m] at every sample (NaN where unknown), and where it came from.

    Inside a recorded ``motor/power_stats`` window, that window's κ1. Outside, κ1 is known only
    where it cannot have changed unseen: before the first window (the first window's), and
    between two windows that agree. Between windows that differ, and after the last window
    (κ1 may have been changed after the last report), it is unknown: those samples are left out.
    """
    kappa = np.full(j.t.shape, np.nan)
    if given is not None:
        kappa[:] = given
        return kappa, "given"
    if recorded:
        t_abs = j.t + j.stamps_ns[0] * 1e-9
        starts = np.array([s.window_start_s for s in recorded])
        ends = starts + np.array([s.window_duration_s for s in recorded])
        values = np.array([s.aes_stiffness for s in recorded])
        for s0, s1, k in zip(starts, ends, values, strict=True):
            kappa[(t_abs >= s0 - 1e-9) & (t_abs <= s1 + 1e-9)] = k
        outside = np.isnan(kappa)
        after = np.searchsorted(starts, t_abs, side="right")     # index of the next window
        before_first = outside & (after == 0)
        kappa[before_first] = values[0]
        between = outside & (after > 0) & (after < len(recorded))
        prev_k, next_k = values[np.maximum(after - 1, 0)], values[np.minimum(after, len(recorded) - 1)]
        agree = between & (prev_k == next_k)
        kappa[agree] = prev_k[agree]
        return kappa, MOTOR_POWER_STATS.name
    default = float(custom.get("fish_twin.aes_stiffness", "nan"))
    if math.isfinite(default):
        kappa[:] = default
        return kappa, "bag metadata"
    raise BagError(f"{path}: installed AES stiffness unknown (no motor/power_stats, no metadata): "
                   "pass --aes-stiffness")


def _windows(j: _Joined, a: np.ndarray, b: np.ndarray, power: np.ndarray, kappa: np.ndarray, cycles: int,
             pes_stiffness: float, skip_s: float) -> list[PowerStats]:
    """The live graph's windows of whole cycles, recomputed; those starting after ``skip_s`` [s].

    A change of κ1,inst restarts the window (as motor_power does); samples of unknown κ1 (NaN)
    are left out, and the window restarts after them.
    """
    known = np.isfinite(kappa)
    if not np.any(known):
        return []
    window = PowerWindow(cycles, aes_stiffness=float(kappa[known][0]), pes_stiffness=pes_stiffness)
    windows: list[PowerStats] = []
    restart = False
    for i in range(j.t.size):
        if not known[i]:
            restart = True
            continue
        if restart or (i and kappa[i] != kappa[i - 1]):
            window.reset(aes_stiffness=float(kappa[i]))
            restart = False
        out = window.add(float(j.t[i]), float(j.phase[i]), float(a[i]), float(b[i]), float(power[i]),
                         float(j.omega[i]))
        if out is not None and out.window_start_s >= skip_s:
            windows.append(out)
    return windows


def pooled_tune(params: FishParams, windows: list[PowerStats], pes_stiffness: float) -> TuneResult:
    """κ1* from the windows' moments pooled by duration (M13–M14), bounded by the model (M17–M18)."""
    dur = np.array([w.window_duration_s for w in windows])

    def pooled(field: str) -> float:
        return float(np.sum(dur * np.array([getattr(w, field) for w in windows])) / dur.sum())
    f_mean = pooled("frequency_hz")
    lower, upper = aes_stiffness_bounds(params, f_mean, pes_stiffness)
    return tune_from_quadratic(params, VarianceQuadratic(pooled("a_var"), pooled("ab_cov"), pooled("b_var")),
                               frequency_hz=f_mean, pes_stiffness=pes_stiffness, lower=lower, upper=upper,
                               power_mean=float(np.mean([w.a_mean for w in windows])))


def _mean_thrust(reader: AnyReader, topic: str, t0_ns: int, start_s: float, end_s: float) -> float:
    """Mean force.x [N] of ``tail/wrench`` over [start_s, end_s) (whole cycles, like the model's)."""
    fx, fx_t = [], []
    for _, msg in decoded(reader, topic):
        fx.append(msg.wrench.force.x)
        fx_t.append((stamp_ns(msg.header.stamp) - t0_ns) * 1e-9)
    t_fx, f_x = np.asarray(fx_t), np.asarray(fx)
    inside = (t_fx >= start_s) & (t_fx < end_s)
    return float(np.mean(f_x[inside])) if np.any(inside) else math.nan


def _analyze(reader: AnyReader, path: Path, custom: dict[str, str], params: FishParams | None,
             aes_stiffness: float | None, skip_s: float) -> BagAnalysis:
    topics = {c.topic: c.msgtype for c in reader.connections}
    ns = namespace(topics, path)
    params = params if params is not None else bag_params(custom, path)
    skipped: Counter[str] = Counter()
    j = _joined(reader, ns, path, skipped)
    recorded = power_stats(reader, MOTOR_POWER_STATS.resolve(ns)) if MOTOR_POWER_STATS.resolve(ns) in topics else []
    kappa, source = _installed_stiffness(j, recorded, custom, aes_stiffness, path)
    power = j.torque * j.omega
    b = 4.0 * j.theta1 * j.rate1
    a = power - kappa * b
    k2 = recorded[-1].pes_stiffness if recorded else params.pes_stiffness
    windows = _windows(j, a, b, power, kappa, int(recorded[0].cycles) if recorded else 6, k2, skip_s)
    if not windows:
        raise BagError(f"{path}: no whole window of cycles after the first {skip_s:g} s")
    result = pooled_tune(params, windows, k2)
    first, last = windows[0], windows[-1]
    end_s = last.window_start_s + last.window_duration_s
    span = (j.t >= first.window_start_s) & (j.t <= end_s)
    wrench = TAIL_WRENCH.resolve(ns)
    thrust = (_mean_thrust(reader, wrench, int(j.stamps_ns[0]), first.window_start_s, end_s)
              if wrench in topics else math.nan)
    theta2 = 2.0 * j.theta1 + j.theta_s
    summary: dict[str, Any] = {
        "bag": str(path), "namespace": ns or "/", "power_source": "twin", "samples": int(j.t.size),
        "windows": len(windows),
        "aes_stiffness_source": source, "installed_aes_stiffness": float(last.aes_stiffness),
        "samples_unknown_stiffness": int(np.count_nonzero(np.isnan(kappa))),
        "kappa1_star_last_window": float(-last.ab_cov / last.b_var),
        **result.as_dict(),
        "aes_thickness_optimal_mm": result.aes_thickness_optimal * 1e3,
        "stock_thickness_mm": result.stock_thickness * 1e3,
        "power_mean_last_window": last.power_mean, "power_var_last_window": last.power_var,
        "thrust_mean": thrust,
        "amp_theta1": float(0.5 * np.ptp(j.theta1[span])), "amp_theta2": float(0.5 * np.ptp(theta2[span])),
        "amp_theta_s": float(0.5 * np.ptp(j.theta_s[span])),
        # tail and motor states left out: undecodable, too short, or unreadable (a damaged chunk)
        "states_left_out": dict(sorted(skipped.items())),
    }
    return BagAnalysis(summary=summary, windows=windows, series={
        "t": j.t, "power": power, "a": a, "b": b, "theta1": j.theta1, "theta2": theta2, "theta_s": j.theta_s,
        "kappa": kappa})


def write_outputs(analysis: BagAnalysis, out: Path) -> list[str]:
    """summary.yaml and windows.csv into the new directory ``out``; the file names written."""
    if out.exists():
        raise BagError(f"{out} already exists: not overwriting")
    out.mkdir(parents=True)
    clean = {k: (None if isinstance(v, float) and math.isnan(v) else v) for k, v in analysis.summary.items()}
    (out / "summary.yaml").write_text(yaml.safe_dump(clean, sort_keys=False, allow_unicode=True), encoding="utf-8")
    with (out / "windows.csv").open("w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow([*POWER_STATS_FIELDS, "kappa1_star"])
        for s in analysis.windows:
            w.writerow([f"{x:.10g}" for x in s.to_list()] + [f"{-s.ab_cov / s.b_var:.10g}"])
    return ["summary.yaml", "windows.csv"]
