"""Stamps recorded from test_real_controller's 500 Hz controller beside its CPU hog (nothing lost).

Each run is stored as its stamp steps [ns] (uint32) under ``data/``: four runs in
``hog_controller_stamps.npz`` and one per file for those that showed something new.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

DATA = Path(__file__).parent / "data"
RATE_HZ = 500.0
"""The controller's schedule [Hz]; its k-th command's values belong to the tick k / RATE_HZ."""

SINGLE_RUNS = {
    "behind_a_window": "hog_controller_behind_a_window.npz",      # ~320 Hz for 125 sends, 0.75 s to catch up
    "ends_behind": "hog_controller_ends_behind.npz",              # ~315 Hz for 3 s, 1.1 s behind at its end
    "late_after_start": "hog_controller_late_after_start.npz",    # its 2nd stamp 2.8 ms late; 20 ms at most
    "caught_up_fast": "hog_controller_caught_up_fast.npz",        # 0.63 s behind, caught up at ~730 Hz
    "short_after_catch_up": "hog_controller_short_period_after_catch_up.npz",   # read 541.9 Hz on time
}


def hog_runs() -> dict[str, np.ndarray]:
    """Each run's stamps [s], from 0."""
    runs = dict(np.load(DATA / "hog_controller_stamps.npz"))
    for name, file in SINGLE_RUNS.items():
        runs[name] = np.load(DATA / file)["run"]
    return {name: np.concatenate([[0.0], np.cumsum(steps.astype(np.float64) * 1e-9)])
            for name, steps in runs.items()}
