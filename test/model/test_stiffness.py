"""Stiffness: thickness ↔ κ (MODEL.md §8 checks), κ1 bounds (M17, M18), optima against brute force."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fish_twin.model.params import FishParams
from fish_twin.model.steady_state import periodic_steady_state
from fish_twin.model.stiffness import (
    VarianceQuadratic,
    aes_stiffness,
    aes_stiffness_bounds,
    aes_stiffness_max,
    aes_stiffness_min,
    aes_thickness,
    optimal_aes_stiffness,
    peak_to_peak,
    peak_to_peak_optimum,
    pes_stiffness,
    pes_thickness,
    stock_thickness,
    variance_range,
)


@pytest.mark.parametrize(("thickness_mm", "kappa"), [(0.4, 1.31), (0.8, 10.51)])
def test_pes_stiffness_checks(params: FishParams, thickness_mm: float, kappa: float) -> None:
    assert pes_stiffness(params, thickness_mm * 1e-3) == pytest.approx(kappa, abs=0.005)
    assert pes_thickness(params, pes_stiffness(params, thickness_mm * 1e-3)) == pytest.approx(
        thickness_mm * 1e-3, rel=1e-12)


@pytest.mark.parametrize(("thickness_mm", "kappa"), [(0.3, 0.150), (1.2, 9.57)])
def test_aes_stiffness_checks(params: FishParams, thickness_mm: float, kappa: float) -> None:
    assert aes_stiffness(params, thickness_mm * 1e-3) == pytest.approx(kappa, abs=0.005)
    assert aes_thickness(params, aes_stiffness(params, thickness_mm * 1e-3)) == pytest.approx(
        thickness_mm * 1e-3, rel=1e-12)


def test_thickness_must_be_positive(params: FishParams) -> None:
    with pytest.raises(ValueError, match="thickness"):
        aes_stiffness(params, 0.0)


def test_kappa1_max_matches_dense_grid(params: FishParams) -> None:
    # Independent evaluation of M17: β g dφD/dφm straight from M1–M2 on a million points.
    a, g = params.transmission.eccentric_ratio, params.transmission.reel_ratio
    phi = np.linspace(0.0, 2.0 * np.pi, 1_000_001)
    phi_d = np.arcsin(a * np.sin(phi))
    lever = g * phi_d * g * a * np.cos(phi) / np.cos(phi_d)
    expected = params.motor.torque_max / lever.max()
    assert aes_stiffness_max(params) == pytest.approx(expected, rel=1e-9)


def test_kappa1_max_of_model_md_section_8(md8_params: FishParams) -> None:
    assert aes_stiffness_max(md8_params) == pytest.approx(14.88, abs=0.01)


def test_kappa1_min_is_euler_buckling(params: FishParams) -> None:
    # π² E I / (μ l)² = F_cr with κ1 = E I / l.
    force = 2.5
    k_min = float(aes_stiffness_min(params, force))
    mu, length = params.spine.buckling_length_factor, params.spine.aes_length
    assert math.pi**2 * (k_min * length) / (mu * length) ** 2 == pytest.approx(force, rel=1e-12)


CONDITIONS = [(2.0, 0.164), (4.0, 2.57), (6.0, 10.51), (7.5, 1.31)]


def test_stiffness_bounds_batched_equal_one_at_a_time(params: FishParams) -> None:
    # One function for the bounds: a batch of conditions gives each condition's own bounds, the
    # lower one the Euler-buckling stiffness of that steady cycle's peak fin load (M18).
    f = np.array([c[0] for c in CONDITIONS])
    k2 = np.array([c[1] for c in CONDITIONS])
    lower, upper = aes_stiffness_bounds(params, f, k2)
    assert upper == aes_stiffness_max(params)
    for i, (fi, k2i) in enumerate(CONDITIONS):
        one_lower, one_upper = aes_stiffness_bounds(params, fi, k2i)
        assert isinstance(one_lower, float)
        # A batch integrates on the finest grid any of its conditions needs: ~1e-4 apart.
        assert one_lower == pytest.approx(float(lower[i]), rel=1e-3)
        traj = periodic_steady_state(params, fi, k2i)
        force = float(np.max(np.abs(traj.loads.fin_axial_force)))
        # The peak is refined between samples, so it is at least the largest sample, and close to it.
        sampled = float(aes_stiffness_min(params, force))
        assert sampled <= one_lower <= sampled * (1 + 1e-3)
        assert one_lower < one_upper


@pytest.fixture(scope="module", params=["morison", "morison_reactive"])
def splits(request, morison_params: FishParams, reactive_params: FishParams
           ) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """A, B and P_m(κ1 = 0) per condition, for each hydrodynamics option (MODEL.md §9)."""
    fish = morison_params if request.param == "morison" else reactive_params
    traj = periodic_steady_state(fish, [c[0] for c in CONDITIONS], [c[1] for c in CONDITIONS])
    a, b = traj.power_split()
    return [(a[i], b[i], traj.motor_power(0.0)[i]) for i in range(len(CONDITIONS))]


@pytest.mark.parametrize("i", range(len(CONDITIONS)))
def test_closed_form_optimum_equals_brute_force(params: FishParams, splits, i: int) -> None:
    a, b, _ = splits[i]
    quad = VarianceQuadratic.from_samples(a, b)
    k_star = float(optimal_aes_stiffness(quad, 0.0, 50.0))

    def brute_force(scan: np.ndarray) -> tuple[float, float]:
        variances = (a[None, :] + scan[:, None] * b[None, :]).var(axis=1)
        j = int(np.argmin(variances))
        return float(scan[j]), float(variances[j])

    coarse, _ = brute_force(np.linspace(0.0, 20.0, 2001))             # 0.01 N m steps
    brute, var_brute = brute_force(np.linspace(coarse - 0.02, coarse + 0.02, 4001))  # 1e-5 N m
    assert k_star == pytest.approx(brute, rel=1e-3)
    # M13's quadratic equals the directly computed variance.
    assert float(quad.variance(brute)) == pytest.approx(var_brute, rel=1e-9)


def test_clipping_to_bounds(splits) -> None:
    a, b, _ = splits[2]
    quad = VarianceQuadratic.from_samples(a, b)
    free = float(quad.unconstrained_optimum)
    assert float(optimal_aes_stiffness(quad, 0.0, free / 2)) == pytest.approx(free / 2)
    assert float(optimal_aes_stiffness(quad, free * 2, 50.0)) == pytest.approx(free * 2)


@pytest.mark.parametrize("i", range(len(CONDITIONS)))
def test_peak_to_peak_optimum_equals_brute_force(splits, i: int) -> None:
    a, b, _ = splits[i]
    k_lp = peak_to_peak_optimum(a, b, 0.0, 20.0)
    coarse = np.linspace(0.0, 20.0, 2001)
    k0 = coarse[int(np.argmin(peak_to_peak(a, b, coarse)))]
    fine = np.linspace(max(k0 - 0.02, 0.0), k0 + 0.02, 4001)
    values = peak_to_peak(a, b, fine)
    best = values.min()
    assert float(peak_to_peak(a, b, k_lp)) <= best + 1e-9 * max(best, 1.0)
    assert k_lp == pytest.approx(fine[int(np.argmin(values))], rel=1e-3, abs=1e-5)


def test_variance_range_roots(splits) -> None:
    a, b, _ = splits[1]
    quad = VarianceQuadratic.from_samples(a, b)
    k_star = float(quad.unconstrained_optimum)
    target = 1.5 * float(quad.variance(k_star))
    lo, hi = variance_range(quad, target)
    assert lo < k_star < hi
    assert float(quad.variance(lo)) == pytest.approx(target, rel=1e-9)
    assert float(quad.variance(hi)) == pytest.approx(target, rel=1e-9)
    assert variance_range(quad, 0.5 * float(quad.variance(k_star))) is None
    clipped = variance_range(quad, target, lower=(lo + k_star) / 2)
    assert clipped == (pytest.approx((lo + k_star) / 2), pytest.approx(hi))


@pytest.mark.parametrize("i", range(len(CONDITIONS)))
def test_stock_thickness_is_the_best_stock_within_bounds(params: FishParams, splits, i: int) -> None:
    a, b, _ = splits[i]
    quad = VarianceQuadratic.from_samples(a, b)
    lower, upper = 0.05, aes_stiffness_max(params)
    k_star = float(optimal_aes_stiffness(quad, lower, upper))
    choice = stock_thickness(params, k_star, lower, upper, lambda k: float(quad.variance(k)))
    stocks = np.arange(1, 40) * params.spine.stock_thickness_step
    kappas = aes_stiffness(params, stocks)
    inside = (kappas >= lower) & (kappas <= upper)
    best = stocks[inside][np.argmin(quad.variance(kappas[inside]))]
    assert choice.thickness == pytest.approx(best, rel=1e-12)
    assert choice.objective == pytest.approx(float(quad.variance(choice.stiffness)))
