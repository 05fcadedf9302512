"""Data shipped inside the package: the scenario files and the generated MJCF models.

The repository's top-level ``scenarios/`` and ``models/`` are links to these folders (one copy), so a
checkout and an installed wheel find the same files.
"""
from __future__ import annotations

from pathlib import Path

DATA_DIR = Path(__file__).resolve().parent
SCENARIO_DIR = DATA_DIR / "scenarios"
MODELS_DIR = DATA_DIR / "models"
