"""The machine record (mecanum_twin/io/machine.py): one definition, carrying what makes two machines' numbers
comparable bit for bit (numpy's SIMD level, the C library, MuJoCo's C library)."""
from __future__ import annotations

import importlib.util
import re
import subprocess
import sys
from pathlib import Path

from mecanum_twin.io import machine as m

PACKAGE = Path(__file__).resolve().parents[1] / "mecanum_twin"


def test_one_definition_of_the_machine_record():
    defs = sorted((p.relative_to(PACKAGE).as_posix(), d) for p in PACKAGE.rglob("*.py")
                  for d in re.findall(r"^\s*def (machine(?:_info)?)\(", p.read_text(encoding="utf-8"), re.M))
    assert defs == [("io/machine.py", "machine"), ("io/machine.py", "machine_info")], defs


def test_the_record_holds_numpy_simd_and_the_mujoco_c_library():
    rec = m.machine_info()
    assert rec["numpy_simd"] == m.numpy_simd() and rec["numpy_simd"] not in ("", "unknown")
    if importlib.util.find_spec("mujoco") is not None:
        import mujoco

        assert rec["mujoco_c"] == mujoco.mj_versionString()
        assert f"MuJoCo {mujoco.mj_versionString()}, " in m.machine()
    assert f"numpy SIMD {rec['numpy_simd']}, " in m.machine() and f"{rec['cores']} cores" in m.machine()


def test_without_mujoco_the_record_says_none(monkeypatch):
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "mujoco" else real(name, *a))
    assert m.machine_info()["mujoco_c"] is None and "MuJoCo" not in m.machine()


def test_the_module_does_not_import_mujoco():
    code = "import sys, mecanum_twin.io.machine; print('mujoco' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
