"""Calibration data from a bag: each signal's harmonics over the motor angle (model/observations).

Reads ``<ns>/tail/joint_states`` (θ1, θs), ``<ns>/motor/state`` (φm, ω, T_m → P_m = T_m ω) and,
where present, ``<ns>/tail/wrench`` (force x = thrust), on their common stamps, after the first
``skip_s`` seconds (the start-up transient). A real fish's bag holds its commands and measured
power instead (``motor/state_measured`` or ``motor/power_measured``, :mod:`fish_twin.bag.measured`):
its one signal is P_meas over the motor angle the commands give. The condition (f, κ1, κ2) comes
from ω and the recorded ``motor/power_stats`` (or the bag's metadata, or the caller). A bag whose
frequency or installed stiffness changes is refused: a calibration observation is one steady condition.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import yaml

from fish_twin.bag.analyze import _series, bag_params, custom_data, decoded, namespace, open_reader, power_stats
from fish_twin.bag.errors import BagError
from fish_twin.bag.measured import (
    MeasuredBag,
    Stamps,
    has_measured_power,
    installed_stiffness,
    measured_motion,
    pairing_error,
    read_measured_bag,
)
from fish_twin.calibration.observations import SIGNALS, HarmonicObservation, harmonic_fit
from fish_twin.interfaces import (
    COMMAND_JOINTS,
    MOTOR_POWER_STATS,
    MOTOR_STATE,
    TAIL_JOINT_STATES,
    TAIL_WRENCH,
    stamp_ns,
)
from fish_twin.live.power_window import PowerStats
from fish_twin.model.params import params_from_mapping

__all__ = ["bag_observation", "bag_observations"]

_STEADY_FREQUENCY = 1e-3


Series = tuple[np.ndarray, np.ndarray, np.ndarray, dict[str, np.ndarray], list[PowerStats], dict[str, str]]
"""t [s], φm [rad], ω [rad/s], the signals, the recorded windows and the bag's metadata."""


def _twin_series(path: Path) -> Series:
    """The twin's θ1, θs, P_m = T_m ω and (if recorded) thrust on the tail and motor states' common stamps."""
    reader, paths = open_reader(path)
    custom = custom_data(paths)
    try:
        topics = {c.topic: c.msgtype for c in reader.connections}
        ns = namespace(topics, path)
        t_ns, tail = _series(reader, TAIL_JOINT_STATES.resolve(ns), 2)
        m_ns, motor = _series(reader, MOTOR_STATE.resolve(ns), 1)
        thrust: dict[int, float] = {}
        wrench = TAIL_WRENCH.resolve(ns)
        if wrench in topics:
            for _, msg in decoded(reader, wrench):
                thrust[stamp_ns(msg.header.stamp)] = msg.wrench.force.x
        stats_topic = MOTOR_POWER_STATS.resolve(ns)
        stats = power_stats(reader, stats_topic) if stats_topic in topics else []
    finally:
        reader.close()
    common, it, im = np.intersect1d(t_ns, m_ns, return_indices=True)
    t = (common - common[0]) * 1e-9 if common.size else np.zeros(0)
    values = {"theta1": tail[it, 0], "theta_s": tail[it, 1], "power": motor[im, 2] * motor[im, 1]}
    if thrust:
        fx = np.array([thrust.get(int(s), math.nan) for s in common])
        if np.all(np.isfinite(fx)):
            values["thrust"] = fx
    return t, motor[im, 0], motor[im, 1], values, stats, custom


def _measured_series(bag: MeasuredBag) -> Series:
    """A real fish's measured P at its samples, over the drive its commands give (bag/measured.py)."""
    t, phase, omega, power, run = measured_motion(bag.commands, bag.measured, bag_params(bag.custom, bag.path))
    if run.used == 0:
        raise pairing_error(bag.path, "no measured sample inside the commands' span", run, len(bag.measured))
    return t, phase, omega, {"power": power}, bag.recorded, bag.custom


def bag_observation(path: Path, *, skip_s: float = 2.0, harmonics: int = 8,
                    aes_stiffness: float | None = None, pes_stiffness: float | None = None) -> HarmonicObservation:
    """The harmonic observation of the bag at ``path``; raises :class:`BagError` saying why not."""
    return bag_observations(path, skip_s=skip_s, harmonics=harmonics, aes_stiffness=aes_stiffness,
                            pes_stiffness=pes_stiffness)[0]


def bag_observations(path: Path, *, skip_s: float = 2.0, harmonics: int = 8, block_s: float | None = None,
                     aes_stiffness: float | None = None, pes_stiffness: float | None = None,
                     power: str = "auto", stamps: Stamps = "header", measured_delay_s: float = 0.0,
                     command_topic: str | None = None, measured_topic: str | None = None,
                     command_joints: tuple[str, str] = COMMAND_JOINTS, measured_joint: str = "motor",
                     ) -> list[HarmonicObservation]:
    """The bag's harmonic observations: the whole steady part, or one per ``block_s`` [s] block.

    ``power``: ``twin`` (the twin's signals), ``measured`` (a real fish's measured power alone,
    over the motor angle its commands give), ``auto`` (measured if the bag records it);
    ``stamps``, ``measured_delay_s``, the topics and joints as in :func:`fish_twin.bag.measured.read_measured_bag`.
    Blocks are named ``<bag>#<k>`` with group ``<bag>`` (cross-validation units); raises
    :class:`BagError` saying why not.
    """
    if block_s is not None and not (math.isfinite(block_s) and block_s > 0):
        raise BagError(f"block length must be a number of seconds > 0, got {block_s!r}")
    if harmonics < 1:
        raise BagError(f"harmonics must be >= 1, got {harmonics}")
    if power not in ("auto", "twin", "measured"):
        raise BagError(f"power must be auto, twin or measured, got {power!r}")
    named = command_topic is not None or measured_topic is not None
    if power == "measured" or (power == "auto" and (named or has_measured_power(path))):
        bag = read_measured_bag(path, stamps=stamps, measured_delay_s=measured_delay_s, command_topic=command_topic,
                                measured_topic=measured_topic, command_joints=command_joints,
                                measured_joint=measured_joint)
        t, phase, omega, values, stats, custom = _measured_series(bag)
    else:
        t, phase, omega, values, stats, custom = _twin_series(path)
    keep = t >= skip_s
    if np.count_nonzero(keep) < 4 * harmonics + 2:
        raise BagError(f"{path}: only {np.count_nonzero(keep)} samples after the first {skip_s:g} s")
    phase, omega, t = phase[keep], omega[keep], t[keep]
    values = {k: v[keep] for k, v in values.items()}
    f = float(np.mean(omega)) / (2.0 * math.pi)
    if not f > 0 or float(np.std(omega)) > _STEADY_FREQUENCY * float(np.mean(omega)):
        raise BagError(f"{path}: the motor speed is not steady after {skip_s:g} s "
                       f"(mean {np.mean(omega):.4g}, std {np.std(omega):.3g} rad/s): use a bag at one frequency")
    k1, _ = installed_stiffness(aes_stiffness, stats, custom, path, option="calibrate --bag-aes-stiffness")
    k2 = pes_stiffness
    if k2 is None:
        if stats:
            k2 = stats[-1].pes_stiffness
        elif "fish_twin.fish_params" in custom:
            k2 = params_from_mapping(yaml.safe_load(custom["fish_twin.fish_params"])).pes_stiffness
        else:
            raise BagError(f"{path}: PES stiffness unknown (no motor/power_stats, no metadata): "
                           "give it (calibrate --bag-pes-stiffness)")
    name = Path(path).name
    tk = t
    if block_s is None:
        blocks = [np.ones(tk.size, dtype=bool)]
    else:
        if block_s < 2.0 / f:
            raise BagError(f"{path}: a {block_s:g} s block holds less than two cycles at {f:.3g} Hz")
        span = float(tk[-1] - tk[0]) + float(np.median(np.diff(tk)))      # the samples cover [t0, t_end + dt)
        count = int(span / block_s + 1e-9)
        if count < 1:
            raise BagError(f"{path}: {tk[-1] - tk[0]:.3g} s of steady data holds no whole {block_s:g} s block")
        index = np.minimum(((tk - tk[0]) // block_s).astype(int), count - 1)
        blocks = [index == k for k in range(count)]
    out = []
    for k, sel in enumerate(blocks):
        if np.count_nonzero(sel) < 4 * harmonics + 2:
            raise BagError(f"{path}: block {k} has only {np.count_nonzero(sel)} samples")
        coefficients = {s: harmonic_fit(phase[sel], values[s][sel], harmonics) for s in SIGNALS if s in values}
        rms = {s: float(np.sqrt(np.mean(values[s][sel] ** 2))) for s in coefficients}
        out.append(HarmonicObservation(frequency_hz=f, aes_stiffness=float(k1), pes_stiffness=float(k2),
                                       harmonics=harmonics, coefficients=coefficients, rms=rms,
                                       samples=int(np.count_nonzero(sel)),
                                       source=name if block_s is None else f"{name}#{k}", group=name))
    return out
