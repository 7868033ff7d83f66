"""Mission co-design and the κ1*(f) schedule: exact against brute force, consistent with tune."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fish_twin.model.analysis import tune
from fish_twin.model.design import (
    DesignObjective,
    Mission,
    MissionError,
    _pes_batch,
    design,
    mission_quadratic,
    pareto_front,
    schedule,
)
from fish_twin.model.params import FishParams
from fish_twin.model.stiffness import pes_stiffness

MISSION = Mission.of([3.0, 6.0], [0.6, 0.4])
AES = [d * 1e-4 for d in range(1, 21)]          # 0.1 … 2.0 mm
PES = [d * 1e-4 for d in (2, 4, 6, 8)]


def test_the_mission_quadratic_is_the_weighted_variance(params: FishParams) -> None:
    # Σ w var(A + κ1 B) is a quadratic in κ1 (M13): its closed-form minimiser equals a brute-force
    # scan of the weighted variance computed from the samples.
    k2 = float(pes_stiffness(params, 0.8e-3))
    batch = _pes_batch(params, MISSION, k2, None)
    quad = mission_quadratic(batch, MISSION)
    w = np.asarray(MISSION.weights)
    grid = np.linspace(0.0, 10.0, 20_001)
    brute = [float(np.sum(w * (batch.a + k * batch.b).var(-1))) for k in grid]
    assert float(quad.variance(3.7)) == pytest.approx(float(np.sum(w * (batch.a + 3.7 * batch.b).var(-1))),
                                                      rel=1e-12)
    assert float(quad.unconstrained_optimum) == pytest.approx(float(grid[int(np.argmin(brute))]), abs=1e-3)


def test_a_one_frequency_mission_gives_tunes_answer(params: FishParams) -> None:
    d2 = 0.8e-3
    result = design(params, Mission.of([6.0], [1.0]), aes_thicknesses=AES, pes_thicknesses=[d2])
    offline = tune(params, 6.0, float(pes_stiffness(params, d2)))
    assert result.continuous_optimum[d2] == pytest.approx(offline.aes_stiffness_optimal, rel=1e-9)
    assert result.best is not None
    assert result.best.aes_thickness == pytest.approx(offline.stock_thickness, abs=1e-12)
    assert result.best.variance == pytest.approx(offline.stock_variance, rel=1e-9)


@pytest.mark.parametrize("objective", list(DesignObjective))
def test_pareto_front_is_non_dominated_and_holds_the_optima(params: FishParams, objective: DesignObjective) -> None:
    result = design(params, MISSION, aes_thicknesses=AES, pes_thicknesses=PES, objective=objective)
    front = pareto_front(result.points, objective)
    assert front and result.best is not None

    def key(p):  # mean power, the objective's spread, thrust (all: smaller is better)
        return (p.mean_power, p.peak_power if objective is DesignObjective.PEAK_POWER else p.variance, p.mean_thrust)
    for p in front:
        assert not any(all(a <= b for a, b in zip(key(q), key(p), strict=True)) and key(q) != key(p)
                       for q in result.points if q.feasible)
    feasible = [p for p in result.points if p.feasible]
    for metric in (lambda p: p.mean_power, lambda p: key(p)[1], lambda p: p.mean_thrust):
        best_value = min(metric(p) for p in feasible)
        assert any(metric(p) == best_value for p in front)
    assert result.best.objective(objective) == min(p.objective(objective) for p in feasible)


def test_constraints_are_respected(params: FishParams) -> None:
    result = design(params, MISSION, aes_thicknesses=AES, pes_thicknesses=PES, torque_max=2.0, power_max=60.0,
                    thrust_min=0.05)
    assert result.best is not None
    for p in result.points:
        lower = float(np.max(p.per_frequency["aes_stiffness_min"]))
        ok = (lower <= p.aes_stiffness <= 14.9 and p.peak_torque <= 2.0 and p.peak_power <= 60.0
              and p.mean_thrust <= -0.05)
        assert p.feasible == ok, p.reason
    assert any(not p.feasible for p in result.points)


def test_an_impossible_mission_or_bad_weights_are_refused(params: FishParams) -> None:
    with pytest.raises(MissionError, match="sum to a positive"):
        Mission.of([3.0, 6.0], [0.0, 0.0])
    with pytest.raises(MissionError, match="> 0 Hz"):
        Mission.of([0.0, 6.0], [1.0, 1.0])
    result = design(params, MISSION, aes_thicknesses=AES[:3], pes_thicknesses=PES[:1], thrust_min=100.0)
    assert result.best is None and all("thrust" in p.reason for p in result.points)


def test_the_schedule_is_tune_at_each_frequency_and_snaps_within_bounds(params: FishParams) -> None:
    k2 = float(pes_stiffness(params, 0.8e-3))
    frequencies = [2.0, 4.0, 6.0, 8.0]
    options = [0.5, 1.0, 2.0, 3.0, 4.0, 6.0]
    rows = schedule(params, frequencies, k2, available=options)
    for row in rows:
        offline = tune(params, row.frequency_hz, k2)
        # One batch integrates on the finest grid any of its frequencies needs: ~1e-6 from tune's own.
        assert row.aes_stiffness_optimal == pytest.approx(offline.aes_stiffness_optimal, rel=1e-4)
        assert row.aes_stiffness_min <= row.aes_stiffness_optimal <= row.aes_stiffness_max
        inside = [k for k in options if row.aes_stiffness_min <= k <= row.aes_stiffness_max]
        assert row.snapped_stiffness in inside
        assert row.variance_snapped <= min(offline.variance_rigid, row.variance_rigid) + 1e-9
        # The snapped value is the best available one (convex objective: a neighbour of κ1*).
        below = [k for k in inside if k <= row.aes_stiffness_optimal]
        above = [k for k in inside if k >= row.aes_stiffness_optimal]
        assert row.snapped_stiffness in ([max(below)] if below else []) + ([min(above)] if above else [])
    assert not math.isnan(rows[0].variance_snapped)
