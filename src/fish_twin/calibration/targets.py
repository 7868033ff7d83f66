"""Calibration targets: published figures, and the model's value of each (MODEL.md §5–§9).

A targets file (format of ``reference/paper_targets.yaml``) holds ``items``, each a ``metric``
at a condition (``f`` [Hz], ``kappa1``, ``kappa2`` [N m]) or a ``range`` (min/max over a grid of
conditions), with the published ``value`` and a ``weight``. :func:`load_targets` validates it
(unknown metric or key, missing condition, non-numeric value: :class:`TargetError`);
:func:`evaluate` computes every metric for a parameter set with one batched steady state per
(f, κ2) and one batched from-rest run; :func:`residuals` gives w·ln(|model|/|target|), whose
half sum of squares is the calibration cost.

Conventions (the file's header): steady metrics over whole cycles of the periodic steady state;
amplitudes are half the peak-to-peak over the first ``from_rest_window_s`` (1 s) from rest;
κ1* is clipped to [κ1_min, κ1_max]; var_P_opt is var P_m at the model's own κ1* (an item's
``kappa1`` records the paper's optimum and is not used); η_r is compared through 1 − η_r; a κ2 within 1 % of a
stock thickness's stiffness (``spine.stock_thickness_step``) means that thickness exactly.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from fish_twin.model.analysis import phase_lag
from fish_twin.model.cycles import cycle_peak
from fish_twin.model.errors import TargetError
from fish_twin.model.from_rest import from_rest_batch
from fish_twin.model.params import FishParams
from fish_twin.model.steady_state import periodic_steady_state, steps_per_cycle_each
from fish_twin.model.stiffness import (
    VarianceQuadratic,
    aes_stiffness_bounds,
    aes_stiffness_max,
    pes_stiffness,
    pes_thickness,
)

__all__ = [
    "METRICS",
    "RANGES",
    "Evaluation",
    "Target",
    "TargetSet",
    "evaluate",
    "load_targets",
    "residuals",
    "target_conditions",
    "targets_from_mapping",
]


class MetricKind(str, enum.Enum):
    """How a metric is computed."""

    STEADY = "steady"
    """Over whole cycles of the periodic steady state."""
    FROM_REST = "from_rest"
    """Over the first window of a run from rest."""
    STATIC = "static"
    """Independent of the motion (e.g. κ1_max, M17)."""


@dataclass(frozen=True)
class MetricSpec:
    """How a metric is computed (:class:`MetricKind`), its unit, and whether it needs κ1."""

    kind: MetricKind
    unit: str
    needs_kappa1: bool = False
    doc: str = ""


METRICS: dict[str, MetricSpec] = {
    "mean_P": MetricSpec(MetricKind.STEADY, "W", doc="cycle mean of P_m (M12) at κ1 (default 0)"),
    "peak_tauJ1": MetricSpec(MetricKind.STEADY, "N m", doc="max over the cycle of |τJ1| (M8)"),
    "kappa1_star": MetricSpec(MetricKind.STEADY, "N m", doc="κ1* (M14) clipped to [κ1_min, κ1_max]"),
    "var_P_opt": MetricSpec(MetricKind.STEADY, "W^2", doc="var P_m (M13) at the model's own κ1* (kappa1 ignored)"),
    "eta_r": MetricSpec(MetricKind.STEADY, "-", doc="(var A − var*)/var A, compared through 1 − η_r"),
    "kappa1_min": MetricSpec(MetricKind.STEADY, "N m", doc="κ1_min (M18) from F_cr"),
    "kappa1_max": MetricSpec(MetricKind.STATIC, "N m", doc="κ1_max (M17)"),
    "mean_thrust": MetricSpec(MetricKind.STEADY, "N", doc="cycle mean of the x force on the body"),
    "Eaes_max": MetricSpec(MetricKind.STEADY, "J", needs_kappa1=True, doc="max over the cycle of ½κ1β² (M9)"),
    "phase_lag": MetricSpec(MetricKind.STEADY, "rad", doc="θ1's fundamental phase minus θ2's"),
    "amp_thetas": MetricSpec(MetricKind.FROM_REST, "rad", doc="half peak-to-peak of θs from rest"),
    "amp_theta1": MetricSpec(MetricKind.FROM_REST, "rad", doc="half peak-to-peak of θ1 from rest"),
    "amp_theta2": MetricSpec(MetricKind.FROM_REST, "rad", doc="half peak-to-peak of θ2 from rest"),
}

RANGES = ("min_over_f", "max_over_f", "min_over_grid", "max_over_grid")

DEFAULT_GRID_FREQUENCIES_HZ = (0.5, 2.0, 3.0, 4.0, 5.0, 6.0, 6.5, 7.0, 7.5)
DEFAULT_GRID_PES_THICKNESS_M = tuple(round(0.1e-3 * k, 7) for k in range(2, 9))
_ITEM_KEYS = {"id", "metric", "value", "unit", "weight", "approx", "range", "f", "kappa1", "kappa2", "note",
              "group"}
_STOCK_MATCH = 0.01
_FLOOR = 1e-9


@dataclass(frozen=True)
class Target:
    """One published figure. Conditions are None where the item does not fix them."""

    id: str
    metric: str
    value: float
    weight: float
    unit: str = ""
    approx: bool = False
    range: str | None = None
    frequency_hz: float | None = None
    aes_stiffness: float | None = None
    pes_stiffness: float | None = None
    group: str = ""
    """Cross-validation group (``--cv groups`` leaves one out): the item's ``group`` key, else
    ``kappa2=<κ2>`` for items at a fixed κ2, else the metric."""

    def condition(self) -> str:
        """A short human-readable condition, e.g. ``f=4 κ1=0.15 κ2=1.31`` or ``max over f, κ2=0.164``."""
        parts = [f"{k}={v:g}" for k, v in (("f", self.frequency_hz), ("κ1", self.aes_stiffness),
                                           ("κ2", self.pes_stiffness)) if v is not None]
        if self.range:
            parts.insert(0, self.range.replace("_", " "))
        return " ".join(parts)


@dataclass(frozen=True)
class TargetSet:
    """Validated targets plus the grid ranges range over (f [Hz] × PES thickness [m])."""

    items: tuple[Target, ...]
    grid_frequencies_hz: tuple[float, ...] = DEFAULT_GRID_FREQUENCIES_HZ
    grid_pes_thickness: tuple[float, ...] = DEFAULT_GRID_PES_THICKNESS_M
    from_rest_window_s: float = 1.0
    source: str = "<mapping>"

    @property
    def values(self) -> np.ndarray:
        """The published values, in item order."""
        return np.array([t.value for t in self.items])

    @property
    def weights(self) -> np.ndarray:
        """The residual weights, in item order."""
        return np.array([t.weight for t in self.items])


def _number(where: str, raw: Any, *, positive: bool = False, nonzero: bool = False) -> float:
    if isinstance(raw, bool) or not isinstance(raw, (int, float)) or not math.isfinite(raw):
        raise TargetError(f"{where} = {raw!r}: must be a finite number")
    if positive and not raw > 0:
        raise TargetError(f"{where} = {raw!r}: must be > 0")
    if nonzero and raw == 0:
        raise TargetError(f"{where} = {raw!r}: must be nonzero (residuals are log ratios)")
    return float(raw)


def _item(raw: Any, index: int, source: str) -> Target:
    where = f"{source}: items[{index}]"
    if not isinstance(raw, Mapping):
        raise TargetError(f"{where}: must be a mapping, got {raw!r}")
    unknown = sorted(set(map(str, raw)) - _ITEM_KEYS)
    if unknown:
        raise TargetError(f"{where}: unknown key(s) {', '.join(unknown)} (known: {', '.join(sorted(_ITEM_KEYS))})")
    for key in ("id", "metric", "value"):
        if key not in raw:
            raise TargetError(f"{where}: missing key {key!r}")
    tid = str(raw["id"])
    where = f"{source}: item {tid!r}"
    metric = raw["metric"]
    if metric not in METRICS:
        raise TargetError(f"{where}: unknown metric {metric!r} (known: {', '.join(METRICS)})")
    spec = METRICS[metric]
    value = _number(f"{where}: value", raw["value"], nonzero=True)
    if metric == "eta_r" and not value < 1.0:
        raise TargetError(f"{where}: eta_r = {value!r} must be < 1 (it is compared through 1 − η_r)")
    weight = _number(f"{where}: weight", raw.get("weight", 1.0))
    if weight < 0:
        raise TargetError(f"{where}: weight = {weight!r} must be >= 0")
    rng = raw.get("range")
    if rng is not None and rng not in RANGES:
        raise TargetError(f"{where}: range {rng!r} unknown (known: {', '.join(RANGES)})")
    cond = {key: (None if raw.get(key) is None else _number(f"{where}: {key}", raw[key], positive=True))
            for key in ("f", "kappa1", "kappa2")}
    if spec.kind is MetricKind.STATIC:
        if rng is not None:
            raise TargetError(f"{where}: {metric} depends on no condition, it takes no range")
    elif rng is None:
        missing = [k for k in ("f", "kappa2") if cond[k] is None]
        if missing:
            raise TargetError(f"{where}: {metric} needs the condition(s) {', '.join(missing)} (or a range)")
    else:
        if cond["f"] is not None:
            raise TargetError(f"{where}: a range over f takes no f")
        if rng.endswith("_over_f") and cond["kappa2"] is None:
            raise TargetError(f"{where}: {rng} needs kappa2 (held fixed)")
        if rng.endswith("_over_grid") and cond["kappa2"] is not None:
            raise TargetError(f"{where}: {rng} ranges over kappa2 too; remove kappa2")
    if spec.needs_kappa1 and cond["kappa1"] is None:
        raise TargetError(f"{where}: {metric} needs kappa1")
    group = raw.get("group")
    if group is not None and (not isinstance(group, str) or not group.strip()):
        raise TargetError(f"{where}: group = {group!r} must be a non-empty string")
    if group is None:
        group = f"kappa2={cond['kappa2']:g}" if cond["kappa2"] is not None else metric
    return Target(id=tid, metric=metric, value=value, weight=weight, unit=str(raw.get("unit", spec.unit)),
                  approx=bool(raw.get("approx", False)), range=rng, frequency_hz=cond["f"],
                  aes_stiffness=cond["kappa1"], pes_stiffness=cond["kappa2"], group=str(group).strip())


def _grid(raw: Any, source: str) -> dict[str, Any]:
    if raw is None:
        return {}
    if not isinstance(raw, Mapping):
        raise TargetError(f"{source}: grid must be a mapping")
    out: dict[str, Any] = {}
    for key, name, scale in (("frequencies_hz", "grid_frequencies_hz", 1.0),
                             ("pes_thickness_mm", "grid_pes_thickness", 1e-3)):
        if key in raw:
            values = raw[key]
            if not isinstance(values, list) or not values:
                raise TargetError(f"{source}: grid.{key} must be a non-empty list")
            out[name] = tuple(scale * _number(f"{source}: grid.{key}", v, positive=True) for v in values)
    unknown = sorted(set(map(str, raw)) - {"frequencies_hz", "pes_thickness_mm"})
    if unknown:
        raise TargetError(f"{source}: grid: unknown key(s) {', '.join(unknown)}")
    return out


def targets_from_mapping(data: Any, *, source: str = "<mapping>") -> TargetSet:
    """Validate a parsed targets document; raises :class:`TargetError` naming the item and key."""
    if not isinstance(data, Mapping) or "items" not in data:
        raise TargetError(f"{source}: a targets file is a mapping with a list 'items'")
    unknown = sorted(set(map(str, data)) - {"items", "grid", "from_rest_window_s"})
    if unknown:
        raise TargetError(f"{source}: unknown top-level key(s) {', '.join(unknown)}")
    raw_items = data["items"]
    if not isinstance(raw_items, list) or not raw_items:
        raise TargetError(f"{source}: 'items' must be a non-empty list")
    items = tuple(_item(raw, i, source) for i, raw in enumerate(raw_items))
    seen: set[str] = set()
    for t in items:
        if t.id in seen:
            raise TargetError(f"{source}: duplicate item id {t.id!r}")
        seen.add(t.id)
    extra: dict[str, Any] = _grid(data.get("grid"), source)
    if "from_rest_window_s" in data:
        extra["from_rest_window_s"] = _number(f"{source}: from_rest_window_s", data["from_rest_window_s"],
                                              positive=True)
    return TargetSet(items=items, source=source, **extra)


def load_targets(path: str | Path) -> TargetSet:
    """Read and validate a targets file (YAML, safe loader)."""
    p = Path(path)
    try:
        data = yaml.safe_load(p.read_text(encoding="utf-8"))
    except OSError as exc:
        raise TargetError(f"{p}: cannot read targets file: {exc.strerror or exc}") from None
    except yaml.YAMLError as exc:
        raise TargetError(f"{p}: not valid YAML: {exc}") from None
    return targets_from_mapping(data, source=str(p))


def resolve_pes_stiffness(params: FishParams, kappa2: float) -> float:
    """κ2 [N m] as meant: the stiffness of a stock thickness when within 1 % of it, else as given."""
    step = params.spine.stock_thickness_step
    d = max(round(float(pes_thickness(params, kappa2)) / step), 1) * step
    exact = float(pes_stiffness(params, d))
    return exact if abs(exact / kappa2 - 1.0) < _STOCK_MATCH else float(kappa2)


@dataclass(frozen=True)
class _Steady:
    """Per-condition steady statistics (arrays over the conditions)."""

    quad: VarianceQuadratic
    mean_a: np.ndarray
    mean_b: np.ndarray
    peak_tau: np.ndarray
    thrust: np.ndarray
    lag: np.ndarray
    k1_min: np.ndarray
    beta2_max: np.ndarray


Condition = tuple[float, float]
"""(f [Hz], κ2 [N m])."""
WarmStart = dict[Condition, tuple[float, float]]
"""The steady state's (q2(0) [rad], q̇2(0) [rad/s]) per condition: a start for nearby parameters."""


def _steady_stats(params: FishParams, conditions: Sequence[Condition],
                  warm: WarmStart | None, solved: WarmStart) -> _Steady:
    f = np.array([c[0] for c in conditions])
    k2 = np.array([c[1] for c in conditions])
    need = steps_per_cycle_each(params, f, k2)
    # Group conditions whose step counts are within 2× of each other: each group is one batch.
    order = np.argsort(need)
    groups: list[list[int]] = []
    for i in order:
        if groups and need[i] <= 2 * need[groups[-1][0]]:
            groups[-1].append(int(i))
        else:
            groups.append([int(i)])
    n = len(conditions)
    out = {name: np.empty(n) for name in ("var_a", "cov_ab", "var_b", "mean_a", "mean_b", "peak_tau",
                                          "thrust", "lag", "k1_min", "beta2_max")}
    for idx in groups:
        start = None
        if warm is not None and all(conditions[i] in warm for i in idx):
            start = (np.array([warm[conditions[i]][0] for i in idx]),
                     np.array([warm[conditions[i]][1] for i in idx]))
        traj = periodic_steady_state(params, f[idx], k2[idx], initial_state=start)
        for n_i, i in enumerate(idx):
            solved[conditions[i]] = (float(np.asarray(traj.state.q2)[n_i, 0]),
                                     float(np.asarray(traj.state.q2_rate)[n_i, 0]))
        a, b = traj.power_split()
        quad = VarianceQuadratic.from_samples(a, b)
        ld = traj.loads
        beta = np.asarray(traj.drive.beta)
        values = {"var_a": quad.var_a, "cov_ab": quad.cov_ab, "var_b": quad.var_b,
                  "mean_a": a.mean(-1), "mean_b": b.mean(-1),
                  "peak_tau": cycle_peak(np.abs(np.asarray(ld.joint_torque))),
                  "thrust": np.mean(ld.force_x, axis=-1),
                  "lag": phase_lag(np.asarray(ld.theta1), np.asarray(ld.theta2), traj.phase),
                  "k1_min": aes_stiffness_bounds(params, f[idx], k2[idx], traj)[0],
                  "beta2_max": cycle_peak(np.broadcast_to(beta * beta, a.shape))}
        for name, v in values.items():
            out[name][idx] = np.asarray(v)
    return _Steady(VarianceQuadratic(out["var_a"], out["cov_ab"], out["var_b"]), out["mean_a"], out["mean_b"],
                   out["peak_tau"], out["thrust"], out["lag"], out["k1_min"], out["beta2_max"])


@dataclass(frozen=True)
class Evaluation:
    """The model's value of every target (same order as ``targets.items``) and the residuals."""

    targets: TargetSet
    model: np.ndarray
    residual: np.ndarray = field(repr=False)
    warm_start: WarmStart = field(default_factory=dict, repr=False)

    @property
    def cost(self) -> float:
        """½ Σ r² with r = w·ln(|model|/|target|)."""
        return 0.5 * float(np.sum(self.residual**2))

    def rows(self) -> list[dict[str, Any]]:
        """target | model | relative error | residual, one dict per item."""
        out = []
        for t, m, r in zip(self.targets.items, self.model, self.residual, strict=True):
            out.append({"id": t.id, "metric": t.metric, "condition": t.condition(), "target": t.value,
                        "model": float(m), "rel_error": float(m / t.value - 1.0), "weight": t.weight,
                        "residual": float(r), "unit": t.unit})
        return out


def residuals(targets: TargetSet, model: np.ndarray) -> np.ndarray:
    """w·ln(|model|/|target|) per item (η_r through 1 − η_r); |model| floored at 1e-9·|target|."""
    out = np.empty(len(targets.items))
    for i, (t, m) in enumerate(zip(targets.items, model, strict=True)):
        mv, tv = (1.0 - m, 1.0 - t.value) if t.metric == "eta_r" else (m, t.value)
        mag = abs(mv) if math.isfinite(mv) else _FLOOR * abs(tv)
        out[i] = t.weight * math.log(max(mag, _FLOOR * abs(tv)) / abs(tv))
    return out


def target_conditions(params: FishParams, targets: TargetSet, t: Target) -> list[tuple[float, float]]:
    """The (f [Hz], κ2 [N m]) conditions item ``t`` needs: one, a row of the grid, or all of it."""
    if METRICS[t.metric].kind is MetricKind.STATIC:
        return []
    if t.range is None:
        assert t.frequency_hz is not None and t.pes_stiffness is not None
        return [(t.frequency_hz, resolve_pes_stiffness(params, t.pes_stiffness))]
    if t.range.endswith("_over_f"):
        assert t.pes_stiffness is not None
        k2 = resolve_pes_stiffness(params, t.pes_stiffness)
        return [(f, k2) for f in targets.grid_frequencies_hz]
    grid_k2 = [float(pes_stiffness(params, d)) for d in targets.grid_pes_thickness]
    return [(f, k2) for f in targets.grid_frequencies_hz for k2 in grid_k2]


def evaluate(params: FishParams, targets: TargetSet, *, warm_start: WarmStart | None = None) -> Evaluation:
    """The model's value of every target for ``params`` (one batch per step-count group).

    ``warm_start`` (an earlier :attr:`Evaluation.warm_start`, for nearby parameters) starts the
    steady-state shooting from those states instead of a coarse-grid solve.
    """
    per_item = [target_conditions(params, targets, t) for t in targets.items]
    steady_conds = sorted({c for t, cs in zip(targets.items, per_item, strict=True)
                           if METRICS[t.metric].kind is MetricKind.STEADY for c in cs})
    rest_conds = sorted({c for t, cs in zip(targets.items, per_item, strict=True)
                         if METRICS[t.metric].kind is MetricKind.FROM_REST for c in cs})
    s_index = {c: i for i, c in enumerate(steady_conds)}
    r_index = {c: i for i, c in enumerate(rest_conds)}
    solved: WarmStart = {}
    steady = _steady_stats(params, steady_conds, warm_start, solved) if steady_conds else None
    amps: dict[str, np.ndarray] = {}
    if rest_conds:
        run = from_rest_batch(params, [c[0] for c in rest_conds], [c[1] for c in rest_conds],
                              targets.from_rest_window_s)
        amps = {f"amp_{k.replace('_', '')}": v for k, v in run.amplitudes().items()}
    k1_max = aes_stiffness_max(params)
    model = np.empty(len(targets.items))
    for i, (t, conds) in enumerate(zip(targets.items, per_item, strict=True)):
        if t.metric == "kappa1_max":
            model[i] = k1_max
            continue
        if METRICS[t.metric].kind is MetricKind.FROM_REST:
            vals = amps[t.metric][[r_index[c] for c in conds]]
        else:
            assert steady is not None
            vals = _steady_metric(steady, t, np.array([s_index[c] for c in conds]), k1_max)
        model[i] = (np.min(vals) if t.range.startswith("min") else np.max(vals)) if t.range else vals[0]
    return Evaluation(targets=targets, model=model, residual=residuals(targets, model), warm_start=solved)


def _steady_metric(s: _Steady, t: Target, j: np.ndarray, k1_max: float) -> np.ndarray:
    quad = VarianceQuadratic(s.quad.var_a[j], s.quad.cov_ab[j], s.quad.var_b[j])
    k_star = np.clip(quad.unconstrained_optimum, s.k1_min[j], k1_max)
    k1 = t.aes_stiffness
    if t.metric == "mean_P":
        return np.asarray(s.mean_a[j] + (k1 or 0.0) * s.mean_b[j], dtype=float)
    if t.metric == "peak_tauJ1":
        return np.asarray(s.peak_tau[j], dtype=float)
    if t.metric == "kappa1_star":
        return np.asarray(k_star)
    if t.metric == "var_P_opt":
        # The optimum of the model itself: an item's kappa1 records the paper's κ1* only.
        return np.asarray(quad.variance(k_star))
    if t.metric == "eta_r":
        return np.asarray(1.0 - quad.variance(k_star) / quad.var_a)
    if t.metric == "kappa1_min":
        return np.asarray(s.k1_min[j], dtype=float)
    if t.metric == "mean_thrust":
        return np.asarray(s.thrust[j], dtype=float)
    if t.metric == "Eaes_max":
        assert k1 is not None
        return np.asarray(0.5 * k1 * s.beta2_max[j])
    if t.metric == "phase_lag":
        return np.asarray(s.lag[j], dtype=float)
    raise TargetError(f"metric {t.metric!r} has no steady evaluation")  # pragma: no cover
