"""A recorded mission-profile run: the live graph's power series and windows on the profile's clock.

The commander reports the stamp at which its profile started (``profile_origin_ns`` in its
``/diagnostics`` values), so a bag that began recording late still lines up with the offline
run. P_m = T_m·ω from ``motor/state`` (M12), the windows from ``motor/power_stats``, and the
setpoints of a variable-stiffness AES, timed by the recorder's receive time, from
``tuner/aes_stiffness_command``.

When each setpoint took effect: motor_power publishes the κ1 it computes with on
``aes/stiffness``, stamped with the first tail state it applies to (:attr:`RecordedProfile.applied`).
It installs a stamped setpoint (``tuner/aes_stiffness_setpoint``) before the first state stamped
after it that it handles once the setpoint has arrived, so a scheduler that lagged (a run on a
loaded machine: 115 ms) has its setpoints act later than offline, which moves the power of a fast
ramp by up to 20 W for a tenth of a second (:attr:`RecordedProfile.lateness_s`). The offline run
replayed with these times (``run_profile(replay=...)``) compares the power chain alone.
"""

from __future__ import annotations

import bisect
import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from fish_twin.bag.analyze import _series, decoded, namespace, open_reader, power_stats
from fish_twin.bag.errors import BagError
from fish_twin.interfaces import (
    AES_STIFFNESS,
    DIAGNOSTICS,
    MOTOR_POWER_STATS,
    MOTOR_STATE,
    TUNER_AES_COMMAND,
    TUNER_AES_SETPOINT,
    stamp_ns,
)
from fish_twin.live.power_window import PowerStats

__all__ = ["RecordedProfile", "read_profile_run"]


@dataclass(frozen=True)
class RecordedProfile:
    """t [s] since the profile's start, P_m [W], the windows (starts on the same clock), setpoints."""

    t: np.ndarray
    power: np.ndarray
    windows: list[PowerStats]
    setpoints: list[tuple[float, float]]     # (receive time [s] on the same clock, κ1 [N m])
    origin_ns: int
    stamped: list[tuple[float, float]] = dataclasses.field(default_factory=list)
    """(stamp [s], κ1 [N m]) of each setpoint on ``tuner/aes_stiffness_setpoint``."""
    applied: list[tuple[float, float]] = dataclasses.field(default_factory=list)
    """(stamp [s] of the first sample it applied to, κ1 [N m]) from ``aes/stiffness``; empty if not recorded."""
    lateness_s: list[float] = dataclasses.field(default_factory=list)
    """Per stamped setpoint that took effect: how much later [s] than the sample after its stamp."""


def _profile_origin(reader: Any, path: Path) -> int:
    for _, msg in decoded(reader, DIAGNOSTICS.name):
        for status in msg.status:
            if status.name.endswith("/reel_commander"):
                for kv in status.values:
                    if kv.key == "profile_origin_ns" and kv.value not in ("", "0"):
                        return int(float(kv.value))
    raise BagError(f"{path}: no reel_commander diagnostics with profile_origin_ns "
                   "(was the run started with --profile and /diagnostics recorded?)")


def read_profile_run(path: Path) -> RecordedProfile:
    """The profile run recorded at ``path``; raises :class:`BagError` with the reason."""
    reader, _ = open_reader(path)
    try:
        topics = {c.topic: c.msgtype for c in reader.connections}
        ns = namespace(topics, path)
        origin = _profile_origin(reader, path)
        stamps, motor = _series(reader, MOTOR_STATE.resolve(ns), 1)
        windows = [dataclasses.replace(w, window_start_s=w.window_start_s - origin * 1e-9)
                   for w in power_stats(reader, MOTOR_POWER_STATS.resolve(ns))]
        setpoints = []
        for t_ns, msg in decoded(reader, TUNER_AES_COMMAND.resolve(ns)):
            setpoints.append(((t_ns - origin) * 1e-9, float(msg.data)))
        stamped = _stamped_aes(reader, TUNER_AES_SETPOINT.resolve(ns))
        applied_ns = [(stamp, value) for stamp, _, value in _stamped_aes(reader, AES_STIFFNESS.resolve(ns))]
    finally:
        reader.close()
    return RecordedProfile(t=(stamps - origin) * 1e-9, power=motor[:, 1] * motor[:, 2], windows=windows,
                           setpoints=setpoints, origin_ns=origin,
                           stamped=[((stamp - origin) * 1e-9, value) for stamp, _, value in stamped],
                           applied=[((stamp - origin) * 1e-9, value) for stamp, value in applied_ns],
                           lateness_s=_lateness(stamped, applied_ns, np.sort(stamps)))


def _stamped_aes(reader: Any, topic: str) -> list[tuple[int, int, float]]:
    """(stamp [ns], receive time [ns], κ1 [N m]) of each well-formed JointState ``aes`` on ``topic``."""
    out = []
    for t_ns, msg in decoded(reader, topic):
        if "aes" in msg.name and len(msg.position) == len(msg.name):
            out.append((stamp_ns(msg.header.stamp), t_ns, float(msg.position[list(msg.name).index("aes")])))
    return out


def _lateness(stamped: list[tuple[int, int, float]], applied: list[tuple[int, float]],
              samples: np.ndarray) -> list[float]:
    """Per stamped setpoint, the stamp [s] it was applied at less that of the first sample after its stamp.

    Its application: the first ``aes/stiffness`` change to its value stamped after it (none: a
    newer setpoint was due with it and won, and it is left out).
    """
    by_value: dict[float, list[int]] = {}
    for a, v in applied:
        by_value.setdefault(v, []).append(a)
    for times in by_value.values():
        times.sort()
    out = []
    for stamp, _, value in stamped:
        first = int(np.searchsorted(samples, stamp, side="right"))
        times = by_value.get(value, [])
        i = bisect.bisect_right(times, stamp)
        if i < len(times) and first < samples.size:
            out.append(max(0, times[i] - int(samples[first])) * 1e-9)
    return out
