"""A recorded mission-profile run: the live graph's power series and windows on the profile's clock.

The commander reports the stamp at which its profile started (``profile_origin_ns`` in its
``/diagnostics`` values), so a bag that began recording late still lines up with the offline
run. P_m = T_m·ω from ``motor/state`` (M12), the windows from ``motor/power_stats``, and the
setpoints of a variable-stiffness AES, timed by the recorder's receive time, from
``tuner/aes_stiffness_command``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from fish_twin.bag.analyze import _series, namespace, open_reader, power_stats
from fish_twin.bag.errors import BagError
from fish_twin.interfaces import DIAGNOSTICS, MOTOR_POWER_STATS, MOTOR_STATE, TUNER_AES_COMMAND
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


def _profile_origin(reader: Any, path: Path) -> int:
    conns = [c for c in reader.connections if c.topic == DIAGNOSTICS.name]
    for conn, _, raw in reader.messages(connections=conns):
        msg: Any = reader.deserialize(raw, conn.msgtype)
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
        conns = [c for c in reader.connections if c.topic == TUNER_AES_COMMAND.resolve(ns)]
        for conn, t_ns, raw in reader.messages(connections=conns):
            msg: Any = reader.deserialize(raw, conn.msgtype)
            setpoints.append(((t_ns - origin) * 1e-9, float(msg.data)))
    finally:
        reader.close()
    return RecordedProfile(t=(stamps - origin) * 1e-9, power=motor[:, 1] * motor[:, 2], windows=windows,
                           setpoints=setpoints, origin_ns=origin)
