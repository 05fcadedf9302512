"""Data shipped inside the package: the scenario files and the generated MJCF models.

The repository's top-level ``scenarios/`` and ``models/`` are links to these folders (one copy), so a
checkout and an installed wheel find the same files.
"""
from __future__ import annotations

from pathlib import Path

DATA_DIR = Path(__file__).resolve().parent
SCENARIO_DIR = DATA_DIR / "scenarios"
MODELS_DIR = DATA_DIR / "models"


def scenario_names() -> list[str]:
    """The shipped scenarios' names (file stems), sorted: what ``mecanum-twin run NAME`` accepts."""
    return sorted(p.stem for p in SCENARIO_DIR.glob("*.toml"))


def scenario_descriptions() -> dict[str, str]:
    """Each shipped scenario's one-line ``description`` (empty if it has none), by name."""
    import tomllib

    out = {}
    for name in scenario_names():
        with (SCENARIO_DIR / f"{name}.toml").open("rb") as fh:
            out[name] = str(tomllib.load(fh).get("description", ""))
    return out
