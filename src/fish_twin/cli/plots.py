"""PNG figures for the CLI (matplotlib, Agg backend): cycle plots and heatmaps."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from fish_twin.bag.analyze import BagAnalysis
from fish_twin.live.profile_run import ProfileRun
from fish_twin.model.analysis import StiffnessMap
from fish_twin.model.design import DesignObjective, DesignPoint
from fish_twin.model.mission_profile import FrequencyProfile
from fish_twin.model.params import FishParams
from fish_twin.model.steady_state import Trajectory

__all__ = ["plot_bag", "plot_cycle", "plot_map"]


def plot_cycle(traj: Trajectory, aes_stiffness: float, path: Path, cycles: int = 2) -> None:
    """T_m, P_m with its mean, θ1/θ2/θs, thrust and E_aes over ``cycles`` steady cycles."""
    reps = cycles if traj.steady else 1
    t0 = traj.time[0]
    period = 1.0 / traj.frequency_hz[0]
    t = np.concatenate([t0 + i * period for i in range(reps)]) if traj.steady else t0

    def rep(x: np.ndarray) -> np.ndarray:
        return np.tile(np.asarray(x)[0], reps)

    power = rep(traj.motor_power(aes_stiffness))
    ld = traj.loads
    fig, axes = plt.subplots(5, 1, figsize=(8, 11), sharex=True)
    axes[0].plot(t, rep(traj.motor_torque(aes_stiffness)), color="tab:blue")
    axes[0].set_ylabel("T_m [N m]")
    axes[1].plot(t, power, color="tab:red", label="P_m")
    axes[1].axhline(power.mean(), color="k", ls="--", lw=1, label=f"mean {power.mean():.2f} W")
    axes[1].set_ylabel("P_m [W]")
    axes[1].legend(loc="upper right")
    for name, label in (("theta1", "θ1"), ("theta2", "θ2"), ("theta_s", "θs")):
        axes[2].plot(t, rep(np.asarray(getattr(ld, name))), label=label)
    axes[2].set_ylabel("angle [rad]")
    axes[2].legend(loc="upper right")
    axes[3].plot(t, rep(np.asarray(ld.force_x)), color="tab:green")
    axes[3].axhline(float(np.mean(ld.force_x)), color="k", ls="--", lw=1)
    axes[3].set_ylabel("thrust F_x [N]")
    axes[4].plot(t, rep(traj.aes_energy(aes_stiffness)), color="tab:purple")
    axes[4].set_ylabel("E_aes [J]")
    axes[4].set_xlabel("time [s]")
    fig.suptitle(f"f = {traj.frequency_hz[0]:g} Hz, κ1 = {aes_stiffness:.4g} N m, "
                 f"κ2 = {traj.pes_stiffness[0]:.4g} N m ({traj.convention.value})")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


_LABELS = {
    "aes_stiffness_optimal": "κ1* [N m]",
    "variance_optimal": "var P_m at κ1* [W²]",
    "variance_rigid": "var P_m, rigid spine [W²]",
    "eta_r": "relative decline η_r [-]",
    "eta_a": "absolute decline η_a [W²]",
    "power_mean": "mean P_m [W]",
    "joint_torque_peak": "peak |τJ1| [N m]",
    "amp_theta_s": "θs amplitude [rad]",
    "phase_lag": "phase lag φs [rad]",
    "aes_stiffness_min": "κ1_min [N m]",
}


def plot_map(result: StiffnessMap, field: str, path: Path) -> None:
    """A heatmap of one map field over frequency × PES thickness."""
    values = getattr(result, field)
    fig, ax = plt.subplots(figsize=(6.5, 4.5))
    mesh = ax.pcolormesh(result.pes_thickness * 1e3, result.frequency_hz, values, shading="nearest",
                         cmap="viridis")
    fig.colorbar(mesh, ax=ax, label=_LABELS.get(field, field))
    ax.set_xlabel("PES thickness d_T2 [mm]")
    ax.set_ylabel("frequency f [Hz]")
    ax.set_title(f"{_LABELS.get(field, field)} ({result.convention})")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_bag(analysis: BagAnalysis, out: Path, params: FishParams | None = None) -> list[str]:
    """power.png (P_m with its mean), variance.png (var vs κ1: optimum, bounds, stock), angles.png (if recorded)."""
    from fish_twin.model.stiffness import VarianceQuadratic, aes_stiffness

    s = analysis.summary
    series = analysis.series
    t, power = series["t"], series["power"]
    fig, ax = plt.subplots(figsize=(9, 3.5))
    ax.plot(t, power, lw=0.6, color="tab:red", label="P_m")
    ax.axhline(float(np.mean(power)), color="k", ls="--", lw=1, label=f"mean {np.mean(power):.2f} W")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("P_m [W]")
    ax.legend(loc="upper right")
    fig.tight_layout()
    fig.savefig(out / "power.png", dpi=110)
    plt.close(fig)

    windows = analysis.windows  # type: ignore[attr-defined]
    last = windows[-1]
    quad = VarianceQuadratic(last.a_var, last.ab_cov, last.b_var)
    hi = max(2.5 * s["aes_stiffness_optimal"], 1.0)
    k = np.linspace(0.0, hi, 400)
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.plot(k, quad.variance(k), color="tab:blue", label="var P_m (last window)")
    ax.axvline(s["aes_stiffness_optimal"], color="tab:green", label=f"κ1* = {s['aes_stiffness_optimal']:.3g} N m")
    ax.axvspan(0, s["aes_stiffness_min"], color="0.85", label="below κ1_min (buckling)")
    if s["aes_stiffness_max"] < hi:
        ax.axvspan(s["aes_stiffness_max"], hi, color="0.7", label="above κ1_max")
    if params is not None:
        stocks = np.arange(1, 30) * 1e-4
        ks = np.asarray(aes_stiffness(params, stocks))
        inside = ks <= hi
        ax.plot(ks[inside], quad.variance(ks[inside]), "o", ms=3, color="k", label="stock thicknesses")
    ax.set_xlabel("AES stiffness κ1 [N m]")
    ax.set_ylabel("var P_m [W²]")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "variance.png", dpi=110)
    plt.close(fig)

    if "theta1" not in series:           # measured power: the fish's angles are not recorded
        return ["power.png", "variance.png"]
    fig, ax = plt.subplots(figsize=(9, 3.5))
    for name, label in (("theta1", "θ1"), ("theta2", "θ2"), ("theta_s", "θs")):
        ax.plot(t, series[name], lw=0.7, label=label)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("angle [rad]")
    ax.legend(loc="upper right")
    fig.tight_layout()
    fig.savefig(out / "angles.png", dpi=110)
    plt.close(fig)
    return ["power.png", "variance.png", "angles.png"]


def plot_pareto(points: Sequence[DesignPoint], front: Sequence[DesignPoint], best: DesignPoint,
                objective: DesignObjective, path: Path) -> None:
    """pareto.png: every feasible stock pair's mean power against its variance (or peak power).

    Coloured by forward thrust; the Pareto front ringed, the best pair marked.
    """
    def second(p: DesignPoint) -> float:
        return p.peak_power if objective is DesignObjective.PEAK_POWER else p.variance
    feasible = [p for p in points if p.feasible]
    fig, ax = plt.subplots(figsize=(7, 5))
    sc = ax.scatter([second(p) for p in feasible], [p.mean_power for p in feasible],
                    c=[-p.mean_thrust for p in feasible], cmap="viridis", s=14)
    fig.colorbar(sc, ax=ax, label="mean forward thrust [N]")
    # The front is three-dimensional (mean power, variance or peak, thrust): its pairs are ringed,
    # not joined (a line through a projection would cross dominated pairs).
    ax.scatter([second(p) for p in front], [p.mean_power for p in front], s=70, facecolors="none",
               edgecolors="k", linewidths=1.2, label=f"Pareto front ({len(front)} pairs)")
    ax.plot([second(best)], [best.mean_power], "r*", ms=14,
            label=f"best: AES {best.aes_thickness * 1e3:.1f} mm, PES {best.pes_thickness * 1e3:.1f} mm")
    ax.set_xlabel("mission peak power [W]" if objective is DesignObjective.PEAK_POWER
                  else "mission-weighted var P_m [W²]")
    ax.set_ylabel("mission mean power [W]")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_profile(run: ProfileRun, profile: FrequencyProfile, fixed_stiffness: float, path: Path) -> None:
    """profile.png: f(t), the AES setpoint κ1(t) beside the best fixed κ1, and P_m(t) of both."""
    fig, axes = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
    axes[0].plot(run.t, [profile.frequency_at(float(t)) for t in run.t], "k-", lw=1)
    axes[0].set_ylabel("f [Hz]")
    axes[1].plot(run.t, run.aes_stiffness, "C0-", lw=1, label="variable AES setpoint")
    axes[1].axhline(fixed_stiffness, color="C1", lw=1, label=f"best fixed AES {fixed_stiffness:.3g} N m")
    axes[1].set_ylabel("κ1 [N m]")
    axes[1].legend(fontsize=8)
    axes[2].plot(run.t, run.fixed_power(fixed_stiffness), "C1-", lw=0.5, label="best fixed AES")
    axes[2].plot(run.t, run.power, "C0-", lw=0.5, label="variable AES")
    axes[2].set_ylabel("P_m [W]")
    axes[2].set_xlabel("t [s]")
    axes[2].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
