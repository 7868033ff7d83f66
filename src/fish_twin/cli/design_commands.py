"""``design`` (κ1–κ2 stock pair for a mission, with its Pareto front) and ``schedule`` (κ1*(f) table)."""

from __future__ import annotations

import argparse
import csv
import math
import os
from pathlib import Path
from typing import Any

import yaml

from fish_twin.cli.options import (
    CliError,
    add_model_options,
    add_pes,
    emit,
    model_options,
    model_params,
    nonnegative_float,
    pes_from_args,
    positive_float,
    value_list,
)
from fish_twin.model.design import (
    DesignObjective,
    DesignPoint,
    Mission,
    MissionError,
    design,
    pareto_front,
    schedule,
)
from fish_twin.model.stiffness import aes_stiffness

__all__ = ["add_design_commands"]


def _mission(args: argparse.Namespace) -> Mission:
    """``--mission 3:0.6,6:0.4`` or ``--mission-file`` (YAML: a list of {frequency_hz, weight})."""
    if (args.mission is None) == (args.mission_file is None):
        raise CliError("give the mission as --mission F:W,... or --mission-file FILE (one of them)")
    if args.mission is not None:
        try:
            pairs = [item.split(":") for item in args.mission.split(",") if item.strip()]
            f, w = [float(p[0]) for p in pairs], [float(p[1]) for p in pairs]
        except (ValueError, IndexError):
            raise CliError(f"--mission {args.mission!r}: expected F:W,F:W,... (Hz:weight)") from None
    else:
        try:
            data = yaml.safe_load(Path(args.mission_file).read_text(encoding="utf-8"))
            items = data["mission"] if isinstance(data, dict) else data
            f = [float(i["frequency_hz"]) for i in items]
            w = [float(i["weight"]) for i in items]
        except (OSError, yaml.YAMLError, KeyError, TypeError, ValueError) as exc:
            raise CliError(f"{args.mission_file}: not a mission file (a list of frequency_hz, weight): "
                           f"{exc}") from None
    return Mission.of(f, w)


def _row(p: DesignPoint) -> dict[str, Any]:
    return {"aes_thickness_mm": round(p.aes_thickness * 1e3, 6), "aes_stiffness": p.aes_stiffness,
            "pes_thickness_mm": round(p.pes_thickness * 1e3, 6), "pes_stiffness": p.pes_stiffness,
            "variance": p.variance, "peak_power": p.peak_power, "mean_power": p.mean_power,
            "mean_thrust": p.mean_thrust, "peak_torque": p.peak_torque, "feasible": p.feasible}


def cmd_design(args: argparse.Namespace) -> int:
    """``fish-twin design``: the best (AES, PES) stock pair for a mission; CSV and PNG of the front."""
    params = model_params(args)
    mission = _mission(args)
    objective = DesignObjective(args.objective)
    if args.out is not None and args.out.exists():
        raise CliError(f"{args.out} already exists (nothing is overwritten)")
    result = design(params, mission, aes_thicknesses=[d * 1e-3 for d in args.aes_stock_mm],
                    pes_thicknesses=[d * 1e-3 for d in args.pes_stock_mm], objective=objective,
                    torque_max=args.torque_max, power_max=args.power_max, thrust_min=args.thrust_min,
                    workers=args.workers)
    if result.best is None:
        reasons = sorted({p.reason for p in result.points})
        raise MissionError("no stock pair meets the constraints: " + " | ".join(reasons[:4]))
    front = pareto_front(result.points, objective)
    best = result.best
    out: dict[str, Any] = {**model_options(params), "objective": objective.value,
                           "mission": [{"frequency_hz": f, "weight": w}
                                       for f, w in zip(mission.frequencies_hz, mission.weights, strict=True)],
                           "best": _row(best),
                           "per_frequency": [{k: float(v[i]) for k, v in best.per_frequency.items()}
                                             for i in range(len(mission.frequencies_hz))],
                           "mission_aes_stiffness_optimal": {f"{d * 1e3:.3g} mm": k
                                                             for d, k in result.continuous_optimum.items()},
                           "pairs": len(result.points), "feasible": sum(p.feasible for p in result.points),
                           "pareto": len(front)}
    if args.out is not None:
        args.out.mkdir(parents=True)
        with (args.out / "pairs.csv").open("w", newline="", encoding="utf-8") as fh:
            writer = csv.DictWriter(fh, fieldnames=[*_row(best), "pareto", "reason"])
            writer.writeheader()
            for p in result.points:
                writer.writerow({**_row(p), "pareto": p in front, "reason": p.reason})
        from fish_twin.cli.plots import plot_pareto
        plot_pareto(result.points, front, best, objective, args.out / "pareto.png")
        out["out"], out["files"] = str(args.out), ["pairs.csv", "pareto.png"]
    emit(out)
    return 0


def cmd_schedule(args: argparse.Namespace) -> int:
    """``fish-twin schedule``: κ1*(f) with bounds, optionally snapped; CSV or YAML for firmware."""
    params = model_params(args)
    k2 = pes_from_args(args, params)
    available = [float(aes_stiffness(params, d * 1e-3)) for d in args.stock_mm] if args.stock_mm else []
    available += args.stiffnesses or []
    rows = schedule(params, args.frequencies, k2, available=available)
    table = [{k: (None if isinstance(v, float) and math.isnan(v) else v) for k, v in vars(r).items()} for r in rows]
    if args.out is not None:
        if args.out.exists():
            raise CliError(f"{args.out} already exists (nothing is overwritten)")
        if args.out.suffix == ".csv":
            with args.out.open("w", newline="", encoding="utf-8") as fh:
                writer = csv.DictWriter(fh, fieldnames=list(table[0]))
                writer.writeheader()
                writer.writerows(table)
        else:
            args.out.write_text(yaml.safe_dump({"pes_stiffness": k2, "schedule": table}, sort_keys=False),
                                encoding="utf-8")
    emit({**model_options(params), "pes_stiffness": k2, "schedule": table,
          **({"out": str(args.out)} if args.out is not None else {})})
    return 0


def add_design_commands(sub: Any) -> None:
    """Register ``design`` and ``schedule`` on the ``fish-twin`` subparsers."""
    p = sub.add_parser("design", help="the (AES, PES) stock pair for a mission, with its Pareto front",
                       description="Mission-weighted κ1–κ2 co-design over spring-steel stock: the variance "
                                   "is a quadratic in κ1 for each PES (exact inner optimum); constraints on "
                                   "κ1 bounds, motor torque and power, and mean thrust.")
    p.add_argument("--mission", metavar="F:W,...", help="frequencies [Hz] with time weights, e.g. 3:0.6,6:0.4")
    p.add_argument("--mission-file", type=Path, metavar="FILE", help="YAML list of {frequency_hz, weight}")
    p.add_argument("--objective", choices=[o.value for o in DesignObjective], default="variance")
    p.add_argument("--aes-stock-mm", type=value_list, default=value_list("0.1:2.0:0.1"), metavar="LIST",
                   help="AES thicknesses in stock [mm] (default 0.1:2.0:0.1)")
    p.add_argument("--pes-stock-mm", type=value_list, default=value_list("0.2:0.8:0.1"), metavar="LIST",
                   help="PES thicknesses in stock [mm] (default 0.2:0.8:0.1)")
    p.add_argument("--torque-max", type=positive_float, metavar="N_M", help="motor torque limit (default T_m,max)")
    p.add_argument("--power-max", type=positive_float, metavar="W", help="motor power limit (default P_allow)")
    p.add_argument("--thrust-min", type=nonnegative_float, default=0.0, metavar="N",
                   help="required mean forward thrust over the mission [N]")
    p.add_argument("--out", type=Path, metavar="DIR", help="write pairs.csv and pareto.png (new directory)")
    p.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1), metavar="N",
                   help="threads for the steady states (default: up to 2); the result does not depend on it")
    add_model_options(p)
    p.set_defaults(handler=cmd_design)

    p = sub.add_parser("schedule", help="κ1*(f) over a frequency range, for a variable-stiffness AES",
                       description="The optimal AES stiffness at each frequency (M14) within its bounds "
                                   "(M17, M18), optionally snapped to the stiffnesses an AES can take.")
    p.add_argument("--frequencies", type=value_list, default=value_list("2:8:0.5"), metavar="LIST",
                   help="frequencies [Hz]: start:stop:step or a comma list (default 2:8:0.5)")
    add_pes(p)
    p.add_argument("--stock-mm", type=value_list, metavar="LIST", help="snap to these AES thicknesses [mm]")
    p.add_argument("--stiffnesses", type=value_list, metavar="LIST", help="snap to these AES stiffnesses [N m]")
    p.add_argument("--out", type=Path, metavar="FILE", help="write the table (.csv, else YAML)")
    add_model_options(p)
    p.set_defaults(handler=cmd_schedule)
