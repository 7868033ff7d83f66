"""Where the project's files are: one place for the repository root and ``config/``.

A leaf module (it imports nothing of fish_twin), so every layer may use it, the model included.
The package is installed in editable mode (``make install``), so the source tree is at hand.
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["CONFIG_DIR", "REPO_ROOT", "config_file"]

REPO_ROOT = Path(__file__).resolve().parents[2]
"""The repository (the directory holding ``src/``, ``config/``, ``launch_scripts/``)."""

CONFIG_DIR = REPO_ROOT / "config"
"""The repository's ``config/`` directory (parameter files, node parameters, targets)."""


def config_file(name: str) -> Path:
    """``config/<name>`` of the repository (not checked for existence)."""
    return CONFIG_DIR / name
