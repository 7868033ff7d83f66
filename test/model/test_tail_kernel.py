"""The compiled RK4 kernel against the numpy path it replaces: the same numbers, to rounding."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fish_twin.model import from_rest, steady_state, tail_kernel
from fish_twin.model.design import Mission, design
from fish_twin.model.params import FishParams, Hydrodynamics
from fish_twin.model.tail import TailConstants


@pytest.mark.skipif(not tail_kernel.AVAILABLE, reason="numba not installed")
@pytest.mark.parametrize(("reactive", "pes_damping"), [(False, 0.0), (True, 0.0), (True, 2e-3)])
def test_the_kernel_integrates_as_the_numpy_path(morison_params: FishParams, reactive_params: FishParams,
                                                 reactive: bool, pes_damping: float) -> None:
    """Both hydrodynamics options, and the PES damping extension (c_s [N m s])."""
    p = (reactive_params if reactive else morison_params).replace(**{"spine.pes_damping": pes_damping})
    assert (p.model.hydrodynamics is Hydrodynamics.MORISON_REACTIVE) == reactive
    rng = np.random.default_rng(7)
    f = rng.uniform(0.5, 10.0, 40)
    k2 = rng.uniform(0.5, 20.0, 40)
    steps = 512
    tc = TailConstants.from_params(p)
    omega = 2 * math.pi * f
    h = (2 * math.pi / steps) / omega
    _, stages = steady_state._stage_drives(p, omega, steps)
    unit = steady_state._unit_stages(p, steps)
    q0, v0 = rng.normal(0, 0.5, (3, 40)), rng.normal(0, 20.0, (3, 40))
    numpy_path = steady_state._integrate(tc, k2, q0, v0, h, stages, 300, record=True)
    kernel = steady_state._integrate(tc, k2, q0, v0, h, stages, 300, record=True, unit=unit, omega=omega)
    for a, b in zip(numpy_path[:2], kernel[:2], strict=True):
        np.testing.assert_allclose(b, a, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(np.stack(kernel[2]), np.stack(numpy_path[2]), rtol=1e-12, atol=1e-12)


@pytest.mark.skipif(not tail_kernel.AVAILABLE, reason="numba not installed")
@pytest.mark.parametrize(("reactive", "pes_damping"), [(False, 0.0), (True, 2e-3)])
def test_from_rest_runs_through_the_kernel_as_through_the_numpy_path(
        morison_params: FishParams, reactive_params: FishParams, reactive: bool, pes_damping: float,
        monkeypatch: pytest.MonkeyPatch) -> None:
    """Many frequencies on one grid: each condition's drive tabulated at the stage times, ω = 1."""
    p = (reactive_params if reactive else morison_params).replace(**{"spine.pes_damping": pes_damping})
    f, k2 = [1.5, 4.0, 6.0, 9.0, 4.0], [0.164, 1.31, 10.51, 3.0, 0.164]
    kernel = from_rest.from_rest_batch(p, f, k2, 0.7)
    monkeypatch.setattr(tail_kernel, "AVAILABLE", False)
    numpy_path = from_rest.from_rest_batch(p, f, k2, 0.7)
    assert kernel.theta2.shape == numpy_path.theta2.shape == (5, kernel.time.size)
    assert np.max(np.abs(numpy_path.theta_s)) > 0.05                       # the fin moved
    np.testing.assert_allclose(kernel.theta2, numpy_path.theta2, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(kernel.theta_s, numpy_path.theta_s, rtol=1e-12, atol=1e-12)


def test_the_design_does_not_depend_on_the_threads(params: FishParams) -> None:
    mission = Mission.of([2.0, 4.0, 7.0], [0.3, 0.3, 0.4])
    kw = {"aes_thicknesses": [d * 1e-4 for d in range(2, 14)], "pes_thicknesses": [2e-4, 4e-4, 6e-4, 8e-4]}
    one, two = design(params, mission, workers=1, **kw), design(params, mission, workers=2, **kw)
    assert [(p.variance, p.peak_power, p.mean_thrust) for p in one.points] == \
        [(p.variance, p.peak_power, p.mean_thrust) for p in two.points]
