"""The ``fish-twin`` command: one module per command group, shared options, plots."""

from fish_twin.cli.main import build_parser, main

__all__ = ["build_parser", "main"]
