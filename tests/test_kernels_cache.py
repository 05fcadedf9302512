"""Where the compiled kernels are cached (mecanum_twin.compiled.cache_dir): named by the package's sources, so
an edit of any file (also one a kernel only calls into, which numba's own check misses) compiles afresh; a
user's NUMBA_CACHE_DIR wins."""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import mecanum_twin

PKG = Path(mecanum_twin.__file__).resolve().parent
PROBE = "import numba, mecanum_twin.compiled as k; print(k.cache_dir()); print(numba.config.CACHE_DIR)"


def _probe(root: Path, env_extra: dict) -> list[str]:
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    env.update(PYTHONPATH=str(root), **env_extra)
    out = subprocess.run([sys.executable, "-c", PROBE], env=env, cwd=root, capture_output=True, text=True,
                         check=True)
    return out.stdout.split()


def test_cache_dir_follows_every_source_file_and_the_user_s_choice(tmp_path):
    root = tmp_path / "src"
    shutil.copytree(PKG, root / "mecanum_twin", ignore=shutil.ignore_patterns("__pycache__"))
    xdg = {"XDG_CACHE_HOME": str(tmp_path / "cache")}
    first, used = _probe(root, xdg)
    assert first == used and first.startswith(str(tmp_path / "cache" / "mecanum-twin" / "numba"))
    assert _probe(root, xdg)[0] == first                              # the same sources, the same directory
    params = root / "mecanum_twin" / "model" / "params.py"             # a file kernels call into, not a kernel's
    params.write_text(params.read_text() + "\n# an edit\n")
    assert _probe(root, xdg)[0] != first
    mine = str(tmp_path / "mine")
    assert _probe(root, {**xdg, "NUMBA_CACHE_DIR": mine})[1] == mine


CHUNK_RUN = """
import json, sys
from mecanum_twin import simulate
from mecanum_twin.sim.chunk import ideal_chunks
from mecanum_twin.sim.scenario import build_scenario
for kind in sys.argv[1:]:
    simulate(build_scenario({"duration": 0.05, "controller": {"kind": kind}, "observer": {"kind": "exact"}},
                            "cache.toml"))
print(json.dumps({"hits": len(ideal_chunks.stats.cache_hits), "misses": len(ideal_chunks.stats.cache_misses)}))
"""


def test_the_chunk_loops_entry_is_read_from_the_cache_in_a_later_process(tmp_path):
    """The compiled chunk loop's entry (one per plant, its controller and observer picked by their arguments'
    type) compiles once per (controller, observer) and is then read from numba's on-disk cache: a later process
    compiles nothing, also with a second controller compiled in between."""
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache"), "MECANUM_TWIN_COMPILED": "1"}

    def run(*controllers):
        out = subprocess.run([sys.executable, "-c", CHUNK_RUN, *controllers], env=env, capture_output=True, text=True,
                             check=True)
        return json.loads(out.stdout.strip().splitlines()[-1])

    assert run("pid") == {"hits": 0, "misses": 1}                  # cold: compiled (and written)
    assert run("stsm") == {"hits": 0, "misses": 1}                 # another controller: its own specialization
    assert run("pid", "stsm") == {"hits": 2, "misses": 0}          # both read back, nothing compiled
