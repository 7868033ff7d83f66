"""The latency histogram: quantiles to its resolution, and stamps that are not on this clock told apart."""

from __future__ import annotations

import math

import pytest

from fish_twin.nodes.telemetry.latency import LatencyHistogram


def test_quantiles_to_the_bin() -> None:
    h = LatencyHistogram(resolution_s=1e-4, max_s=1.0)
    for k in range(1000):
        h.add(1e-3 + k * 1e-6)                      # 1.000 ... 1.999 ms
    assert h.quantile(0.5) == pytest.approx(1.5e-3, abs=1e-4)
    assert h.quantile(0.99) == pytest.approx(2.0e-3, abs=1e-4)
    assert h.max_s == pytest.approx(1.999e-3) and h.on_this_clock()
    h.reset()
    assert h.count == 0 and math.isnan(h.quantile(0.5)) and math.isnan(h.last_s)


@pytest.mark.parametrize("offset_s", [-0.05, 37.0, 9.8e7])
def test_stamps_on_another_clock_are_told_apart(offset_s: float) -> None:
    h = LatencyHistogram()
    for k in range(100):
        h.add(offset_s + 1e-3 * (k % 3))
    assert not h.on_this_clock() and h.last_s == pytest.approx(offset_s + 1e-3 * (99 % 3))


def test_a_few_outliers_do_not_hide_the_latency() -> None:
    h = LatencyHistogram()
    for k in range(100):
        h.add(2.0 if k % 10 == 0 else 2e-3)          # 10 % past max_s (a stall), the rest on this clock
    assert h.on_this_clock() and h.quantile(0.5) == pytest.approx(2.1e-3, abs=1e-4)
