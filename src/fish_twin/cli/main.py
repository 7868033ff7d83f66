"""``fish-twin``: offline design work with the same physics the nodes run.

Commands: ``simulate`` (metrics of one condition, optional plot), ``tune`` (optimal AES),
``map`` (f × PES thickness maps, CSV + PNG), ``max-frequency`` (M20), ``analyze`` and ``bag``
(recorded bags), ``compare`` and ``calibrate`` (against published targets and bags), ``design`` and
``schedule`` (spines for a mission, κ1*(f) tables), ``profile`` (a variable-stiffness AES over a
mission profile). Every command takes ``--params FILE`` and the model options; thicknesses in mm or stiffnesses in N m.
Exit codes: 0 success, 2 bad input (arguments, parameter file, no steady state).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from fish_twin.cli.bag_commands import add_bag_commands
from fish_twin.cli.calibrate import add_calibration_commands
from fish_twin.cli.design_commands import add_design_commands
from fish_twin.cli.model_commands import add_model_commands
from fish_twin.cli.profile_command import add_profile_command
from fish_twin.model.errors import FishTwinError

__all__ = ["build_parser", "main"]


def build_parser() -> argparse.ArgumentParser:
    """The ``fish-twin`` argument parser: every command and its options."""
    parser = argparse.ArgumentParser(
        prog="fish-twin", description="Offline physics of the wire-driven elastic robotic fish (SI units).")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    add_model_commands(sub)
    add_bag_commands(sub)
    add_calibration_commands(sub)
    add_design_commands(sub)
    add_profile_command(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``fish-twin``; the exit code: 0 success, 2 bad input (arguments, parameter file, no steady state)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.handler(args))
    except (FishTwinError, ValueError, OSError) as exc:
        print(f"fish-twin {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
