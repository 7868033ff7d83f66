"""Options and output shared by every ``fish-twin`` command.

Every command takes ``--params FILE`` and the model options; thicknesses in mm or stiffnesses
in N m. Output is YAML on stdout; :class:`CliError` is a request that cannot be carried out
(exit code 2).
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from fish_twin.model.errors import FishTwinError
from fish_twin.model.params import ChordLength, FishParams, Hydrodynamics, ModelConvention, load_params
from fish_twin.model.stiffness import aes_stiffness, pes_stiffness

__all__ = ["CliError", "add_aes", "add_model_options", "add_pes", "aes_from_args", "emit", "finite_float",
           "joint_pair", "model_options", "model_params", "nonnegative_float", "pes_from_args", "positive_float",
           "positive_int", "refuse_existing", "value_list"]


class CliError(FishTwinError):
    """A command-line request that cannot be carried out (exit code 2)."""


def positive_float(text: str) -> float:
    """argparse type: a finite number > 0."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not math.isfinite(value) or value <= 0.0:
        raise argparse.ArgumentTypeError(f"{text!r} must be a finite number > 0")
    return value


def finite_float(text: str) -> float:
    """argparse type: a finite number."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"{text!r} must be finite")
    return value


def joint_pair(text: str) -> tuple[str, str]:
    """argparse type: two different joint names ``MOTOR,REEL``."""
    names = [x.strip() for x in text.split(",")]
    if len(names) != 2 or not all(names) or names[0] == names[1]:
        raise argparse.ArgumentTypeError(f"expected two different joint names MOTOR,REEL, got {text!r}")
    return names[0], names[1]


def positive_int(text: str) -> int:
    """argparse type: a whole number >= 1."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"{text!r} must be at least 1")
    return value


def nonnegative_float(text: str) -> float:
    """argparse type: a finite number >= 0."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not math.isfinite(value) or value < 0.0:
        raise argparse.ArgumentTypeError(f"{text!r} must be a finite number >= 0")
    return value


def value_list(text: str) -> list[float]:
    """``start:stop:step`` (stop included) or a comma list; every value > 0."""
    try:
        if ":" in text:
            start, stop, step = (float(x) for x in text.split(":"))
            if step <= 0 or stop < start:
                raise ValueError
            values = list(np.round(np.arange(start, stop + 0.5 * step, step), 12))
        else:
            values = [float(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"{text!r}: expected start:stop:step (step > 0) or a comma list") from None
    if not values or any(not math.isfinite(v) or v <= 0 for v in values):
        raise argparse.ArgumentTypeError(f"{text!r}: values must be finite and > 0")
    return values


def add_model_options(p: argparse.ArgumentParser) -> None:
    """Add ``--params``, ``--convention``, ``--hydrodynamics`` and ``--chord-length`` to ``p``."""
    g = p.add_argument_group("model")
    g.add_argument("--params", type=Path, default=None, metavar="FILE",
                   help="parameter file (default: config/fish.yaml)")
    g.add_argument("--convention", choices=[c.value for c in ModelConvention],
                   help="transmission convention (MODEL.md §4); default from the parameter file")
    g.add_argument("--hydrodynamics", choices=[h.value for h in Hydrodynamics],
                   help="fin hydrodynamics (MODEL.md §9); default from the parameter file")
    g.add_argument("--chord-length", choices=[c.value for c in ChordLength],
                   help="AES chord model (M3); default from the parameter file")


def add_pes(p: argparse.ArgumentParser) -> None:
    """Add ``--pes-thickness-mm`` | ``--pes-stiffness`` (one of them) to ``p``."""
    g = p.add_mutually_exclusive_group()
    g.add_argument("--pes-thickness-mm", type=positive_float, metavar="MM",
                   help="PES thickness d_T2 [mm] (default: the parameter file's)")
    g.add_argument("--pes-stiffness", type=positive_float, metavar="N_M", help="PES stiffness κ2 [N m]")


def add_aes(p: argparse.ArgumentParser) -> None:
    """Add ``--aes-thickness-mm`` | ``--aes-stiffness`` (one of them) to ``p``."""
    g = p.add_mutually_exclusive_group()
    g.add_argument("--aes-thickness-mm", type=positive_float, metavar="MM",
                   help="installed AES thickness d_T1 [mm] (default: the parameter file's)")
    g.add_argument("--aes-stiffness", type=nonnegative_float, metavar="N_M",
                   help="installed AES stiffness κ1 [N m] (0 = rigid spine)")


def model_params(args: argparse.Namespace) -> FishParams:
    """The parameter file of ``--params`` with the model options applied."""
    params = load_params(args.params)
    changes = {f"model.{key}": getattr(args, attr) for key, attr in
               (("model_convention", "convention"), ("hydrodynamics", "hydrodynamics"),
                ("chord_length", "chord_length")) if getattr(args, attr, None)}
    return params.replace(**changes) if changes else params


def pes_from_args(args: argparse.Namespace, params: FishParams) -> float:
    """κ2 [N m] from ``--pes-stiffness`` or ``--pes-thickness-mm``, else the parameter file's."""
    if args.pes_stiffness is not None:
        return float(args.pes_stiffness)
    if args.pes_thickness_mm is not None:
        return float(pes_stiffness(params, args.pes_thickness_mm * 1e-3))
    return params.pes_stiffness


def aes_from_args(args: argparse.Namespace, params: FishParams) -> float:
    """Installed κ1 [N m] from ``--aes-stiffness`` or ``--aes-thickness-mm``, else the parameter file's."""
    if args.aes_stiffness is not None:
        return float(args.aes_stiffness)
    if args.aes_thickness_mm is not None:
        return float(aes_stiffness(params, args.aes_thickness_mm * 1e-3))
    return params.aes_stiffness


def model_options(params: FishParams) -> dict[str, str]:
    """The model options in force, for every command's output."""
    m = params.model
    return {"params_file": params.source, "model_convention": m.model_convention.value,
            "hydrodynamics": m.hydrodynamics.value, "chord_length": m.chord_length.value}


def emit(data: dict[str, Any]) -> None:
    """Write ``data`` as YAML to stdout (NaN as null)."""
    clean = {k: (None if isinstance(v, float) and math.isnan(v) else v) for k, v in data.items()}
    sys.stdout.write(yaml.safe_dump(clean, sort_keys=False, allow_unicode=True))


def refuse_existing(path: Path, force: bool) -> None:
    """Raise :class:`CliError` if ``path`` exists and ``force`` is not set."""
    if path.exists() and not force:
        raise CliError(f"{path} already exists (use --force to overwrite)")
