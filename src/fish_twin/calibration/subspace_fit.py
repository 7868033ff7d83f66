"""The fit along K directions (:class:`fish_twin.calibration.subspace.Subspace`): least squares in z."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from concurrent.futures import Executor

import numpy as np

from fish_twin.calibration.objective import FitOutcome, Objective, ResidualProblem, identifiability
from fish_twin.calibration.prior import DEFAULT_WIDTH, Prior
from fish_twin.calibration.subspace import Subspace
from fish_twin.model.errors import CalibrationError, FishTwinError

__all__ = ["fit_subspace"]


def fit_subspace(problem: ResidualProblem, u0: np.ndarray, rank: int, *, mask: np.ndarray | None,
                 prior: Prior | None, pool: Executor | None, max_nfev: int, tolerance: float,
                 progress: Callable[[str], None] | None) -> FitOutcome:
    """Least squares along the ``rank`` leading whitened directions at u0 (:mod:`subspace`).

    The posterior covariance (fitting scale g) is the data's within the subspace,
    W V_K s² (J_zᵀJ_z + λI)⁻¹ V_Kᵀ W with J_z = ∂r/∂z at the fit, plus the prior's in the kept
    directions, W (I − V_K V_Kᵀ) W / λ (λ = 1 without a prior: the whitening widths).
    """
    free = problem.free
    n = len(free)
    widths = prior.widths if prior is not None else tuple(DEFAULT_WIDTH for _ in free)
    strength = prior.strength if prior is not None and prior.strength > 0 else 0.0
    obj = Objective(problem, pool, mask, prior, progress)
    jac0 = obj.data_jac(u0)
    sub = Subspace.at_start(jac0 if mask is None else jac0[mask], free, widths, u0, rank)

    def fun(z: np.ndarray) -> np.ndarray:
        return obj.fun(sub.u(z))

    def jac(z: np.ndarray) -> np.ndarray:
        u = sub.u(z)
        if np.array_equal(u, u0):           # the start's Jacobian is already known
            prior_jac = np.zeros((0, n)) if prior is None else prior.jacobian(u)
            return np.asarray(np.vstack([jac0 if mask is None else jac0[mask], prior_jac]) @ sub.basis)
        return np.asarray(obj.jac(u) @ sub.basis)

    from scipy.optimize import least_squares  # here, as in fit.py

    try:
        sol = least_squares(fun, np.zeros(rank), jac=jac, method="trf", x_scale=1.0, ftol=tolerance,
                            xtol=tolerance, gtol=tolerance, max_nfev=max_nfev)
        z_fit, status = np.asarray(sol.x), str(sol.message)
    except (ValueError, ArithmeticError, FishTwinError) as exc:
        raise CalibrationError(f"the fit along {rank} direction(s) failed: {exc}") from exc
    u_fit = sub.u(z_fit)
    jac_all = obj.data_jac(u_fit)
    r_all = obj.r_data
    sel = r_all if mask is None else r_all[mask]
    jac_fit = jac_all if mask is None else jac_all[mask]
    cost = 0.5 * float(sel @ sel)
    reports, sv, _ = identifiability(free, u_fit, jac_fit, cost, sel.size, prior)
    w = np.asarray(widths, dtype=float)
    jac_z = jac_fit @ sub.basis
    info_z = jac_z.T @ jac_z
    post_z = np.linalg.inv(info_z + strength * np.eye(rank)) if strength > 0 else np.linalg.pinv(info_z)
    n_eff = float(np.trace(post_z @ info_z))
    s2 = 2.0 * cost / (sel.size - n_eff) if sel.size > n_eff + 0.5 else 1.0
    wv = w[:, None] * sub.vectors.T
    kept_proj = np.eye(n) - sub.vectors.T @ sub.vectors
    cov = s2 * (wv @ post_z @ wv.T) + (w[:, None] * kept_proj * w[None, :]) / (strength or 1.0)
    cov = 0.5 * (cov + cov.T)                      # exactly symmetric, as a written file must be
    x = np.array([float(p.value(ui)) for p, ui in zip(free, u_fit, strict=True)])
    sigma = np.sqrt(np.clip(np.diag(cov), 0.0, None)) * np.where([p.log for p in free], x, 1.0)
    shares = sub.shares()
    reports = [dataclasses.replace(r, sigma=float(sg), data_share=float(sh), kept_at_prior=bool(sh < 0.5))
               for r, sg, sh in zip(reports, sigma, shares, strict=True)]
    r_prior = np.zeros(0) if prior is None else prior.residuals(u_fit)
    run = {"start": 0, "cost": cost, "evaluations": obj.evaluations,
           "status": f"{rank} of {n} directions: {status}", "rejected_without_steady_state": obj.failures,
           "values": {p.name: float(xi) for p, xi in zip(free, x, strict=True)}}
    return FitOutcome(u=u_fit, cost=cost, prior_cost=0.5 * float(r_prior @ r_prior), residual=r_all,
                      parameters=tuple(reports), singular_values=sv, covariance=cov, starts=(run,),
                      evaluations=obj.evaluations, subspace=sub)
