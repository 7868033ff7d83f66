"""The stream monitor: losses counted from the stamps, the stamp jitter as the publisher made it."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fish_twin.nodes.telemetry.stream import StreamMonitor


def feed(stamps: np.ndarray) -> StreamMonitor:
    monitor = StreamMonitor()
    for t in stamps:
        monitor.add(float(t))
    return monitor


@pytest.mark.parametrize("sigma", [1e-5, 1e-4])
def test_gaussian_stamp_jitter_is_reported_with_lost_messages_and_stalls(sigma: float) -> None:
    rng = np.random.default_rng(3)
    ticks = np.arange(4000) * 1e-3
    stamps = ticks + rng.normal(0.0, sigma, ticks.size)
    keep = rng.random(ticks.size) > 0.05                    # 5 % lost
    stamps[1000:1010] = stamps[1010]                       # a stalled loop sends its backlog at once ...
    stamps[1000:1010] -= np.arange(10, 0, -1) * 1e-7        # ... microseconds apart
    monitor = feed(np.sort(stamps[keep]))
    assert monitor.jitter_s == pytest.approx(sigma, rel=0.15)
    assert monitor.rate_hz == pytest.approx(1000.0, rel=0.01)


def test_a_clean_stream_has_no_jitter_and_uniform_jitter_its_rms() -> None:
    ticks = np.arange(2000) * 2e-3
    assert feed(ticks).jitter_s < 1e-12
    half_width = 3e-4
    stamps = ticks + np.random.default_rng(4).uniform(-half_width, half_width, ticks.size)
    # steps are triangular: their MAD-based spread is 6 % above the rms √2·h/√3 (see the docstring)
    assert feed(stamps).jitter_s == pytest.approx(half_width / math.sqrt(3.0), rel=0.12)
