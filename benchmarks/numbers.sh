#!/usr/bin/env bash
# Every number the docs print, from the code at a given checkout, into one directory: reproduce's results.csv,
# the shipped sweeps' runs.csv and the README's ideal-model table. Run it on two commits of the same machine
# and compare with benchmarks/same_numbers.py (timing columns left out): "every number unchanged" means empty.
#
#   bash benchmarks/numbers.sh OUT_DIR [CHECKOUT]     # CHECKOUT: the tree whose package runs (default: this one)
set -euo pipefail
out="$(realpath -m "$1")"; src="$(realpath "${2:-$(dirname "${BASH_SOURCE[0]}")/..}")"
mkdir -p "$out"
export PYTHONPATH="$src" MPLBACKEND=Agg
cd "$out"
python -m mecanum_twin.cli.main reproduce --out "$out/reproduce" --jobs 2 > "$out/reproduce.log" 2>&1 || echo "reproduce exit $?" >> "$out/status"
for s in payload_mass mass_mc eps_noise paper_conditions paper_conditions_twin; do
    python -m mecanum_twin.cli.main sweep "$s" --out "$out/sweep-$s" --quiet > "$out/sweep-$s.log" 2>&1 || echo "sweep $s exit $?" >> "$out/status"
done
python "$src/benchmarks/ideal_table.py" > "$out/ideal_table.md" 2>&1 || echo "ideal_table exit $?" >> "$out/status"
echo done >> "$out/status"
