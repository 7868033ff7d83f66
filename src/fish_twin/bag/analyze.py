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
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from rosbags.highlevel import AnyReader

from fish_twin.bag.errors import BagError
from fish_twin.live.power_window import POWER_STATS_FIELDS, PowerStats, PowerWindow
from fish_twin.model.analysis import tune_from_quadratic
from fish_twin.model.params import FishParams, load_params, params_from_mapping
from fish_twin.model.stiffness import VarianceQuadratic, aes_stiffness_bounds

__all__ = ["BagAnalysis", "analyze_bag", "bag_paths", "custom_data", "open_reader", "power_stats"]

JOINT_STATE = "sensor_msgs/msg/JointState"


@dataclass(frozen=True)
class BagAnalysis:
    summary: dict[str, Any]
    windows: list[PowerStats]
    series: dict[str, np.ndarray]


def bag_paths(path: Path) -> list[Path]:
    """A bag directory, or a directory of split parts (``part_*``)."""
    path = Path(path)
    if not path.exists():
        raise BagError(f"{path} does not exist")
    if not path.is_dir():
        raise BagError(f"{path} is not a bag directory")
    if (path / "metadata.yaml").is_file():
        return [path]
    parts = sorted(p for p in path.iterdir() if p.is_dir() and (p / "metadata.yaml").is_file())
    if not parts:
        raise BagError(f"{path}: no metadata.yaml (a foreign or crashed bag? try 'fish-twin bag recover')")
    return parts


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


def _series(reader: AnyReader, topic: str, fields: int) -> tuple[np.ndarray, np.ndarray]:
    conns = [c for c in reader.connections if c.topic == topic]
    stamps, rows = [], []
    for conn, _, raw in reader.messages(connections=conns):
        msg = reader.deserialize(raw, conn.msgtype)
        st = msg.header.stamp
        stamps.append(st.sec * 1_000_000_000 + st.nanosec)
        rows.append([*msg.position[:fields], *msg.velocity[:fields], *msg.effort[:fields]])
    if not rows:
        raise BagError(f"{topic} holds no messages")
    return np.asarray(stamps, dtype=np.int64), np.asarray(rows, dtype=float)


def open_reader(path: Path) -> tuple[AnyReader, list[Path]]:
    """An opened reader over the bag (or split parts) at ``path``, and the parts' paths."""
    paths = bag_paths(path)
    try:
        reader = AnyReader(paths)
        reader.open()
    except Exception as exc:
        raise BagError(f"{path}: cannot read the bag ({exc})") from None
    return reader, paths


def power_stats(reader: AnyReader, topic: str) -> list[PowerStats]:
    """Every well-formed ``motor/power_stats`` window recorded on ``topic``, in order."""
    out = []
    conns = [c for c in reader.connections if c.topic == topic]
    for conn, _, raw in reader.messages(connections=conns):
        data = list(reader.deserialize(raw, conn.msgtype).data)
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


def _analyze(reader: AnyReader, path: Path, custom: dict[str, str], params: FishParams | None,
             aes_stiffness: float | None, skip_s: float) -> BagAnalysis:
    topics = {c.topic: c.msgtype for c in reader.connections}
    tails = [t for t in topics if t.endswith("/tail/joint_states")]
    if not tails:
        raise BagError(f"{path}: missing topic */tail/joint_states (topics: {', '.join(sorted(topics)) or 'none'})")
    ns = tails[0][: -len("/tail/joint_states")]
    need = {f"{ns}/tail/joint_states": JOINT_STATE, f"{ns}/motor/state": JOINT_STATE}
    missing = [t for t in need if t not in topics]
    if missing:
        raise BagError(f"{path}: missing topic(s) {', '.join(missing)}")
    wrong = [f"{t} is {topics[t]}" for t, kind in need.items() if topics[t] != kind]
    if wrong:
        raise BagError(f"{path}: unexpected type(s): {'; '.join(wrong)} (expected {JOINT_STATE})")
    if params is None:
        params = (params_from_mapping(yaml.safe_load(custom["fish_twin.fish_params"]), source=f"{path} metadata")
                  if "fish_twin.fish_params" in custom else load_params())

    t_ns, tail = _series(reader, f"{ns}/tail/joint_states", 2)
    m_ns, motor = _series(reader, f"{ns}/motor/state", 1)
    common, it, im = np.intersect1d(t_ns, m_ns, assume_unique=False, return_indices=True)
    if common.size < 10:
        raise BagError(f"{path}: tail and motor states share only {common.size} stamps")
    theta1, theta_s, rate1 = tail[it, 0], tail[it, 1], tail[it, 2]
    phase, omega, torque = motor[im, 0], motor[im, 1], motor[im, 2]
    power = torque * omega
    b = 4.0 * theta1 * rate1
    t = (common - common[0]) * 1e-9

    stats_topic = f"{ns}/motor/power_stats"
    recorded = power_stats(reader, stats_topic) if stats_topic in topics else []
    kappa = np.full(t.shape, np.nan)
    source = "given"
    if aes_stiffness is not None:
        kappa[:] = aes_stiffness
    else:
        t0_abs = common[0] * 1e-9
        for s in recorded:
            inside = (t + t0_abs >= s.window_start_s - 1e-9) & (t + t0_abs <= s.window_start_s + s.window_duration_s
                                                                + 1e-9)
            kappa[inside] = s.aes_stiffness
        default = float(custom.get("fish_twin.aes_stiffness", "nan"))
        if recorded:
            source = "motor/power_stats"
            # Outside recorded windows: the stiffness of the nearest window before (or the first).
            last = recorded[0].aes_stiffness
            for i in range(t.size):
                if math.isnan(kappa[i]):
                    kappa[i] = last
                else:
                    last = kappa[i]
        elif math.isfinite(default):
            kappa[:], source = default, "bag metadata"
        else:
            raise BagError(f"{path}: installed AES stiffness unknown (no motor/power_stats, no metadata): "
                           "pass --aes-stiffness")
    a = power - kappa * b

    k2 = recorded[-1].pes_stiffness if recorded else params.pes_stiffness
    window = PowerWindow(int(recorded[0].cycles) if recorded else 6, aes_stiffness=float(kappa[0]),
                         pes_stiffness=k2)
    windows: list[PowerStats] = []
    for i in range(t.size):
        if i and kappa[i] != kappa[i - 1]:
            window.reset(aes_stiffness=float(kappa[i]))
        out = window.add(float(t[i]), float(phase[i]), float(a[i]), float(b[i]), float(power[i]), float(omega[i]))
        if out is not None and out.window_start_s >= skip_s:
            windows.append(out)
    if not windows:
        raise BagError(f"{path}: no whole window of cycles after the first {skip_s:g} s")
    last = windows[-1]
    dur = np.array([w.window_duration_s for w in windows])
    pooled = VarianceQuadratic(*(float(np.sum(dur * np.array([getattr(w, f) for w in windows])) / dur.sum())
                                 for f in ("a_var", "ab_cov", "b_var")))
    f_mean = float(np.sum(dur * np.array([w.frequency_hz for w in windows])) / dur.sum())
    lower, upper = aes_stiffness_bounds(params, f_mean, k2)
    result = tune_from_quadratic(params, pooled, frequency_hz=f_mean, pes_stiffness=k2, lower=lower, upper=upper,
                                 power_mean=float(np.mean([w.a_mean for w in windows])))
    span = (t >= windows[0].window_start_s) & (t <= last.window_start_s + last.window_duration_s)
    thrust = math.nan
    wrench_topic = f"{ns}/tail/wrench"
    if wrench_topic in topics:
        conns = [c for c in reader.connections if c.topic == wrench_topic]
        # The mean over the analysed windows' whole cycles (the start-up transient excluded), as the model's.
        fx, fx_t = [], []
        for c, _, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, c.msgtype)
            fx.append(msg.wrench.force.x)
            fx_t.append((msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec - common[0]) * 1e-9)
        t_fx, f_x = np.asarray(fx_t), np.asarray(fx)
        inside = (t_fx >= windows[0].window_start_s) & (t_fx < last.window_start_s + last.window_duration_s)
        thrust = float(np.mean(f_x[inside])) if np.any(inside) else math.nan
    theta2 = 2.0 * theta1 + theta_s
    summary: dict[str, Any] = {
        "bag": str(path), "namespace": ns or "/", "samples": int(common.size), "windows": len(windows),
        "aes_stiffness_source": source, "installed_aes_stiffness": float(kappa[-1]),
        "kappa1_star_last_window": float(-last.ab_cov / last.b_var),
        **{k: v for k, v in result.as_dict().items()},
        "aes_thickness_optimal_mm": result.aes_thickness_optimal * 1e3,
        "stock_thickness_mm": result.stock_thickness * 1e3,
        "power_mean_last_window": last.power_mean, "power_var_last_window": last.power_var,
        "thrust_mean": thrust,
        "amp_theta1": float(0.5 * np.ptp(theta1[span])), "amp_theta2": float(0.5 * np.ptp(theta2[span])),
        "amp_theta_s": float(0.5 * np.ptp(theta_s[span])),
    }
    return BagAnalysis(summary=summary, windows=windows, series={
        "t": t, "power": power, "a": a, "b": b, "theta1": theta1, "theta2": theta2, "theta_s": theta_s,
        "kappa": kappa})


def write_outputs(analysis: BagAnalysis, out: Path, params: FishParams | None = None) -> list[str]:
    """summary.yaml, windows.csv and three PNGs into the new directory ``out``."""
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
    from fish_twin.cli.plots import plot_bag

    plot_bag(analysis, out, params)
    return ["summary.yaml", "windows.csv", "power.png", "variance.png", "angles.png"]
