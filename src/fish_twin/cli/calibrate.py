"""``fish-twin calibrate`` and ``fish-twin compare``: the model against published or recorded data.

``compare --targets FILE`` prints target | model | rel. error per item and the cost.
``calibrate`` fits ``--free`` parameters (``section.key=LO:HI[:log]``, or a ``--free-file``) to
``--targets`` and/or ``--bag`` recordings, prints target | before | after | rel. error, the cost,
each parameter's value ± 1σ and whether it is identifiable, and writes a complete parameter
file with provenance to ``--out`` (never over an existing file without ``--force``).
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import math
import os
import re
import sys
import textwrap
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from fish_twin.calibration.cv import parse_cv
from fish_twin.calibration.fit import (
    DEFAULT_MAX_STEPS,
    DEFAULT_TOLERANCE,
    CalibrationData,
    CalibrationResult,
    parse_free,
)
from fish_twin.calibration.observations import HarmonicObservation
from fish_twin.calibration.targets import Evaluation, evaluate, load_targets
from fish_twin.cli.calibrate_cv import (
    add_cv_options,
    cv_provenance,
    cv_table,
    directions_from_args,
    fit_with_cv,
    prior_from_args,
)
from fish_twin.cli.options import (
    add_model_options,
    finite_float,
    joint_pair,
    model_params,
    nonnegative_float,
    positive_float,
)
from fish_twin.model.errors import FishTwinError
from fish_twin.model.params import load_params, params_from_mapping, params_to_mapping

__all__ = ["add_calibration_commands"]


class CalibrateCliError(FishTwinError):
    """A calibrate/compare request that cannot be carried out (exit code 2)."""


def _fmt(x: float) -> str:
    return f"{x:.4g}" if math.isfinite(x) else "nan"


def _target_table(before: Evaluation, after: Evaluation | None = None, markdown: bool = False) -> str:
    """target | before | after | rel. error per item (``after``'s error; the model's alone without it)."""
    head = ["id", "metric", "condition", "target", "before" if after else "model", *(["after"] if after else []),
            "rel. error", "weight", "residual"]
    rows = []
    final = after or before
    for b, a in zip(before.rows(), final.rows(), strict=True):
        rows.append([b["id"], b["metric"], b["condition"], _fmt(b["target"]), _fmt(b["model"]),
                     *([_fmt(a["model"])] if after else []), f"{a['rel_error']:+.1%}", f"{a['weight']:g}",
                     f"{a['residual']:+.3f}"])
    if markdown:
        return "\n".join(["| " + " | ".join(head) + " |", "|" + "---|" * len(head),
                          *("| " + " | ".join(r) + " |" for r in rows)])
    widths = [max(len(h), *(len(r[i]) for r in rows)) for i, h in enumerate(head)]
    line = "  ".join(h.ljust(w) for h, w in zip(head, widths, strict=True))
    out = [line, "-" * len(line)]
    out += ["  ".join(c.ljust(w) if i < 3 else c.rjust(w) for i, (c, w) in enumerate(zip(r, widths, strict=True)))
            for r in rows]
    return "\n".join(out)


def _observation_table(observations: tuple[HarmonicObservation, ...], before: np.ndarray, after: np.ndarray) -> str:
    out = [f"{'bag':<24} {'signal':<8} {'f [Hz]':>7} {'rms rel. error before':>22} {'after':>10}"]
    start = 0
    for obs in observations:
        n = 2 * obs.harmonics + 1
        for name in obs.coefficients:
            rb = float(np.sqrt(np.mean(before[start:start + n] ** 2)))
            ra = float(np.sqrt(np.mean(after[start:start + n] ** 2)))
            out.append(f"{obs.source:<24} {name:<8} {obs.frequency_hz:>7.3f} {rb:>22.3e} {ra:>10.3e}")
            start += n
    return "\n".join(out)


def _parameter_table(result: CalibrationResult) -> str:
    out = [f"{'parameter':<36} {'start':>11} {'fitted':>11} {'± 1σ':>10} {'rel. σ':>8} {'data':>5}  "
           "identifiable (by the data alone)"]
    for p in result.parameters:
        verdict = "yes" if p.identifiable else "NO: " + "; ".join(p.reasons)
        if p.kept_at_prior:
            verdict = "kept at prior; " + verdict
        rel = f"{p.relative_sigma:.1%}" if p.relative_sigma < 10 else f"{p.relative_sigma:.2g}×"
        out.append(f"{p.name:<36} {p.start:>11.5g} {p.value:>11.5g} {p.sigma:>10.3g} {rel:>8} "
                   f"{p.data_share:>5.2f}  {verdict}")
    return "\n".join(out)


def _free_specs(args: argparse.Namespace) -> tuple[list[str], Any, Any]:
    """The free parameter specs, the free file's ``prior:`` and ``directions:`` (None without them)."""
    specs = list(args.free or [])
    prior = directions = None
    if args.free_file is not None:
        try:
            data = yaml.safe_load(args.free_file.read_text(encoding="utf-8"))
        except OSError as exc:
            raise CalibrateCliError(f"{args.free_file}: cannot read ({exc.strerror or exc})") from None
        except yaml.YAMLError as exc:
            raise CalibrateCliError(f"{args.free_file}: not valid YAML: {exc}") from None
        if not isinstance(data, dict) or not isinstance(data.get("free"), list) \
                or not all(isinstance(s, str) for s in data["free"]):
            raise CalibrateCliError(f"{args.free_file}: expected 'free:' with a list of section.key=LO:HI[:log]")
        unknown = sorted(set(map(str, data)) - {"free", "prior", "directions"})
        if unknown:
            raise CalibrateCliError(f"{args.free_file}: unknown key(s) {', '.join(unknown)} "
                                    "(known: free, prior, directions)")
        specs.extend(data["free"])
        prior = data.get("prior")
        if prior is not None and not isinstance(prior, dict):
            raise CalibrateCliError(f"{args.free_file}: 'prior:' must be a mapping")
        directions = data.get("directions")
    return specs, prior, directions


def _observations(args: argparse.Namespace) -> tuple[HarmonicObservation, ...]:
    if not args.bag:
        return ()
    from fish_twin.bag.observations import bag_observations
    return tuple(o for b in args.bag
                 for o in bag_observations(b, skip_s=args.skip_s, harmonics=args.harmonics, block_s=args.bag_block_s,
                                           aes_stiffness=args.bag_aes_stiffness, pes_stiffness=args.bag_pes_stiffness,
                                           power=args.bag_power, stamps=args.bag_stamps,
                                           measured_delay_s=args.bag_measured_delay_s,
                                           command_topic=args.bag_command_topic,
                                           measured_topic=args.bag_measured_topic,
                                           command_joints=args.bag_command_joints,
                                           measured_joint=args.bag_measured_joint))


def cmd_compare(args: argparse.Namespace) -> int:
    params = model_params(args)
    ev = evaluate(params, load_targets(args.targets))
    print(f"parameters: {params.source} (hydrodynamics {params.model.hydrodynamics.value}); "
          f"targets: {args.targets}")
    if args.against is not None:
        other = model_params(argparse.Namespace(**{**vars(args), "params": args.against}))
        ev_other = evaluate(other, ev.targets)
        print(f"before: {other.source} (cost {ev_other.cost:.6g}); after: {params.source}")
        print(_target_table(ev_other, ev, markdown=args.markdown))
    else:
        print(_target_table(ev, markdown=args.markdown))
    print(f"cost ½Σr² = {ev.cost:.6g} over {len(ev.targets.items)} targets")
    return 0


def _provenance(args: argparse.Namespace, result: CalibrationResult) -> dict[str, str]:
    not_ident = [f"{p.name} ({'; '.join(p.reasons)})" for p in result.parameters if not p.identifiable]
    fitted = [p.name for p in result.parameters if not p.kept_at_prior]
    prov = {
        "source": "fish-twin calibrate",
        "date": dt.datetime.now(dt.timezone.utc).isoformat(timespec="seconds"),
        "start_parameters": result.start_params.source,
        "hydrodynamics": result.params.model.hydrodynamics.value,
        "targets": str(args.targets) if args.targets else "none",
        "bags": ", ".join(str(b) for b in args.bag) if args.bag else "none",
        "cost_start": f"{result.cost_start:.6g}",
        "cost": f"{result.cost:.6g}",
        "free": ", ".join(p.spec() for p in result.free),
        "fitted": ", ".join(fitted) or "none",
        "not_identifiable": ", ".join(not_ident) or "none",
        "starts": str(len(result.starts)),
        **cv_provenance(result),
    }
    return prov


def _rewrite_start_file(text: str, values: dict[str, float], provenance: dict[str, str]) -> str:
    """The start file's text with fitted values replaced in place (comments kept), new provenance."""
    out: list[str] = []
    section = ""
    skipping = False
    lines = text.splitlines()
    while lines and (lines[0].startswith("#") or not lines[0].strip()):
        lines.pop(0)                    # the start file's own header describes the start
    for line in lines:
        top = re.match(r"^([A-Za-z_][A-Za-z0-9_]*):", line)
        if top:
            section = top.group(1)
            skipping = section in ("provenance", "uncertainty")
            if section == "uncertainty":
                continue
            if skipping:
                out.append("provenance:")
                out.extend(f"  {k}: {json.dumps(v, ensure_ascii=False)}" for k, v in provenance.items())
                out.append("")
                continue
        elif skipping and (line.startswith((" ", "\t")) or not line.strip()):
            continue
        else:
            skipping = False
        if top and "#" in line and any(n.startswith(section + ".") for n in values):
            line = re.sub(r"\s*\([^)]*\)", "", line)      # its derived figures no longer hold
        m = re.match(r"^(\s+)([A-Za-z_][A-Za-z0-9_]*):(\s*)([^#]*?)(\s*)(#.*)?$", line)
        name = f"{section}.{m.group(2)}" if m else ""
        if m and name in values:
            unit = m.group(6)[1:].split("(")[0].strip() if m.group(6) else ""
            comment = f"  # {unit + ' ' if unit else ''}calibrated (start {m.group(4)})"
            line = f"{m.group(1)}{m.group(2)}: {values[name]!r}{comment}"
        out.append(line)
    return "\n".join(out) + "\n"


def _write_params(path: Path, start_file: Path, result: CalibrationResult, provenance: dict[str, str]) -> None:
    """Write the calibrated parameters to ``path``.

    The start file is edited in place when that reproduces them exactly, else the parameters are
    dumped plainly; either way the written file is loaded back and checked.
    """
    values = {p.name: p.value for p in result.parameters}
    header = "".join(f"# {line}\n" for line in [
        "fish_twin physical parameters, SI units throughout (m, kg, kg m^2, Pa, N m, W).",
        *textwrap.wrap(f"Calibrated by fish-twin calibrate on {provenance['date']} from "
                       f"{provenance['start_parameters']} against targets {provenance['targets']} and bags "
                       f"{provenance['bags']}: cost {provenance['cost_start']} -> {provenance['cost']}.", 100),
        *textwrap.wrap(f"Fitted: {provenance['fitted']}.", 100),
        *textwrap.wrap(f"Kept at prior: {provenance['kept_at_prior']}.", 100),
        *textwrap.wrap(f"Not identifiable (by the data alone): {provenance['not_identifiable']}.", 100),
        "Everything else is the start file's. Provenance below; every key is required."])
    tail = ""
    if result.params.uncertainty is not None:
        tail = ("\n# Posterior covariance of the fitted parameters in their fitting scale (ln x for log-scaled ones):\n"
                "# tune --interval propagates it to κ1*, its stock thickness and f_max.\n"
                + yaml.safe_dump({"uncertainty": result.params.uncertainty.to_mapping()}, sort_keys=False,
                                 default_flow_style=None, width=200))
    text = None
    try:
        text = header + _rewrite_start_file(start_file.read_text(encoding="utf-8"), values, provenance) + tail
        if params_to_mapping(params_from_mapping(yaml.safe_load(text))) != \
                {**params_to_mapping(result.params), "provenance": provenance}:
            text = None
    except (OSError, yaml.YAMLError, FishTwinError):
        text = None
    if text is None:
        data = params_to_mapping(result.params)
        data["provenance"] = provenance
        text = header + yaml.safe_dump(data, sort_keys=False, allow_unicode=True)
    path.write_text(text, encoding="utf-8")
    load_params(path)


def cmd_calibrate(args: argparse.Namespace) -> int:
    if args.targets is None and not args.bag:
        raise CalibrateCliError("nothing to calibrate against: give --targets FILE and/or --bag DIR")
    if args.out.exists() and not args.force:
        raise CalibrateCliError(f"{args.out} already exists (use --force to overwrite)")
    params = model_params(args)
    specs, prior_raw, directions_raw = _free_specs(args)
    free = parse_free(specs, params)
    if args.cv is not None:
        parse_cv(args.cv)
    prior, strengths = prior_from_args(args, prior_raw, params, free)
    directions = directions_from_args(args, directions_raw, len(free))
    data = CalibrationData(targets=load_targets(args.targets) if args.targets else None,
                           observations=_observations(args))
    jobs = args.jobs if args.jobs is not None else min(2, os.cpu_count() or 1)
    result = fit_with_cv(args, params, free, data, prior, strengths, jobs, directions)
    print(f"start: {params.source} (hydrodynamics {params.model.hydrodynamics.value})")
    if result.cross_validation is not None:
        print(cv_table(result.cross_validation))
    if result.evaluation_start is not None:
        print(_target_table(result.evaluation_start, result.evaluation))
    if data.observations:
        n_t = len(data.targets.items) if data.targets else 0
        print(_observation_table(data.observations, result.residual_start[n_t:], result.residual[n_t:]))
    if result.prior is not None:
        print(f"prior strength λ = {result.prior.strength:g}: prior cost {result.prior_cost:.6g} "
              "(not in the data cost below)")
    print(f"cost ½Σr²: {result.cost_start:.6g} -> {result.cost:.6g}  ({result.evaluations} model evaluations, "
          f"{result.wall_s:.1f} s, {len(result.starts)} start(s))")
    for run in result.starts:
        print(f"  start {run['start'] + 1}: cost {run['cost']:.6g} ({run['evaluations']} evaluations; {run['status']})")
    print(_parameter_table(result))
    _write_params(args.out, Path(params.source), result, _provenance(args, result))
    print(f"wrote {args.out}")
    _warn_unchecked_overfit(result)
    return 0


def _warn_unchecked_overfit(result: CalibrationResult) -> None:
    """Warn (stderr) when a fit without cross-validation or prior moved parameters the data do not pin down.

    Such a fit follows the data's noise along those directions. On the paper's 25 figures the plain
    fit of the reactive variant predicts held-out families with 0.49 against its start's 0.34 (issue 12).
    """
    if result.cross_validation is not None or (result.prior is not None and result.prior.strength > 0):
        return
    loose = [p.name for p in result.parameters if not p.identifiable]
    if loose:
        print(f"fish-twin calibrate: WARNING: {len(loose)} of {len(result.parameters)} fitted parameters are not "
              f"identifiable by these data ({', '.join(loose)}), and nothing checked that this fit predicts "
              "better than its start: run it again with --cv groups (or --cv K), which picks a prior strength "
              "(or --directions) by held-out error and keeps the start when no fit predicts better",
              file=sys.stderr)


def add_calibration_commands(sub: Any) -> None:
    """Register ``calibrate`` and ``compare`` on the ``fish-twin`` subparsers."""
    p = sub.add_parser("compare", help="the model against a targets file (no fitting)",
                       description="Prints target | model | rel. error for every item of a targets file "
                                   "(format of reference/paper_targets.yaml) and the cost ½Σ(w ln ratio)².")
    p.add_argument("--targets", type=Path, required=True, metavar="FILE")
    p.add_argument("--against", type=Path, metavar="FILE",
                   help="also show this parameter file's values as 'before' (e.g. the calibration's start)")
    p.add_argument("--markdown", action="store_true", help="print the table as Markdown")
    add_model_options(p)
    p.set_defaults(handler=cmd_compare)

    p = sub.add_parser("calibrate", help="fit parameters to a targets file and/or bags",
                       description="Bounded weighted least squares of the free parameters against targets "
                                   "and/or bags; prints before/after tables, uncertainties and identifiability, "
                                   "and writes a complete parameter file with provenance.")
    p.add_argument("--targets", type=Path, metavar="FILE", help="targets file (paper_targets.yaml format)")
    p.add_argument("--bag", type=Path, action="append", metavar="DIR",
                   help="a bag at one steady frequency (repeatable): tail angles, motor power, thrust; or a real "
                        "fish's commands and measured power (--bag-power)")
    p.add_argument("--skip-s", type=float, default=2.0, metavar="S", help="bag start-up transient to skip")
    p.add_argument("--harmonics", type=int, default=8, help="harmonics of the motor angle fitted per bag signal")
    p.add_argument("--bag-power", choices=["auto", "twin", "measured"], default="auto",
                   help="a bag's signals: the twin's (tail angles, motor power, thrust) or a real fish's measured "
                        "power over its commands' motor angle (motor/state_measured or motor/power_measured with "
                        "reel/command); auto: measured if the bag records it")
    p.add_argument("--bag-stamps", choices=["header", "receive"], default="header",
                   help="measured bags: time commands and measurements by header stamps or by receive time")
    p.add_argument("--bag-measured-delay-s", type=finite_float, default=0.0, metavar="S",
                   help="measured bags: how much later than the motor's instant a measurement is timed")
    p.add_argument("--bag-command-topic", metavar="TOPIC", help="measured bags: the commands' topic")
    p.add_argument("--bag-measured-topic", metavar="TOPIC",
                   help="measured bags: the measured power's topic (a JointState or a Float64)")
    p.add_argument("--bag-command-joints", type=joint_pair, default=("motor", "reel"), metavar="MOTOR,REEL",
                   help="measured bags: the motor's and reel's joints in the commands")
    p.add_argument("--bag-measured-joint", default="motor", metavar="NAME",
                   help="measured bags: the motor's joint in a measured JointState")
    p.add_argument("--bag-aes-stiffness", type=nonnegative_float, default=None, metavar="N_M",
                   help="the bags' installed κ1 (default: their motor/power_stats or metadata)")
    p.add_argument("--bag-pes-stiffness", type=positive_float, default=None, metavar="N_M",
                   help="the bags' κ2 (default: their motor/power_stats or metadata)")
    p.add_argument("--free", action="append", metavar="SPEC",
                   help="free parameter section.key=LO:HI[:log] (repeatable)")
    p.add_argument("--free-file", type=Path, metavar="FILE",
                   help="YAML with 'free:' a list of specs, e.g. config/calibrate_morison.yaml")
    p.add_argument("--starts", type=int, default=1, help="starts: the current values, then a spread (default 1)")
    p.add_argument("--seed", type=int, default=0, help="seed of the spread of starts")
    p.add_argument("--jobs", type=int, default=None, help="processes for the Jacobian (default min(2, CPUs))")
    p.add_argument("--max-evaluations", type=int, default=DEFAULT_MAX_STEPS,
                   help=f"optimiser steps per start (each also costs a Jacobian; default {DEFAULT_MAX_STEPS})")
    p.add_argument("--tolerance", type=float, default=DEFAULT_TOLERANCE,
                   help="least_squares ftol = xtol = gtol: stop when a step changes the cost by less than "
                        f"this fraction (default {DEFAULT_TOLERANCE:g})")
    add_cv_options(p)
    p.add_argument("--out", type=Path, required=True, metavar="FILE", help="parameter file to write")
    p.add_argument("--force", action="store_true", help="overwrite --out if it exists")
    add_model_options(p)
    p.set_defaults(handler=cmd_calibrate)

