#!/usr/bin/env bash
# docs/calibration.md's worked example on the twin, every command of the chain (issue 18, "The whole chain"):
#   excite -> a hidden-parameter twin logged with noise -> identify on the twin -> tune rstsm_hgo on the
#   identified parameters -> the tuned gains and the paper's checked on the hidden-parameter twin.
#
#   bash benchmarks/calibration_example.sh OUT_DIR [JOBS]      # about 20 min on 2 cores with JOBS=2
#
# Prints the figures the doc quotes: the identified values with their intervals beside the truth, the tunes'
# verdicts, and the tracking error on the hidden robot of four gain sets: the paper's, tuned on the nominal
# ideal model, tuned on the ideal model with the identified parameters, tuned on the identified twin.
# Needs the package importable (the venv active).
set -euo pipefail
out="$(realpath -m "$1")"; jobs="${2:-2}"
mkdir -p "$out" && cd "$out"
mt() { python -m mecanum_twin.cli.main "$@"; }

# The hidden robot: 8 kg chassis (nominal 7), dry friction 0.01 N m per wheel, wheels 2 and 3 with motor
# gains +5 % and -4 %, a 1 ms motor delay; pose noise 1e-4 m (2e-4 rad), tachometer noise 0.02 rad/s.
cat > hidden.toml <<'TOML'
[plant_params]
m_1 = 8.0
F_c = 0.01
k_a_scale = [1.0, 1.05, 0.96, 1.0]
motor_delay = 0.001
TOML
cat > fit.toml <<'TOML'
plant = "mujoco"
[fit]
"plant_params.k_a" = { lo = 0.005, hi = 0.03, log = true }
"plant_params.k_v" = { lo = 1e-4, hi = 1e-2, log = true }
"plant_params.m_1" = { lo = 4.0, hi = 12.0 }
"plant_params.F_c" = { lo = 0.0, hi = 0.05, init = 0.005 }
"plant_params.k_a_scale[1]" = { lo = 0.8, hi = 1.2 }
"plant_params.k_a_scale[2]" = { lo = 0.8, hi = 1.2 }
"plant_params.motor_delay" = { values = [0.0, 0.001, 0.002] }
TOML
mt excite --seconds 10 --out ex > excite.txt
mt run ex/excite.toml --set plant=mujoco --params hidden.toml --set 'sensing.noise_std=[1e-4, 1e-4, 2e-4]' \
   --set sensing.wheel_speed_noise_std=0.02 --log-out robot.csv --quiet --out robot-run > robot.txt
( time mt identify robot.csv --fit fit.toml --out id --jobs "$jobs" ) > identify.txt 2>&1 || true
python - <<'PY'
import json, tomllib
truth = tomllib.load(open("hidden.toml", "rb"))["plant_params"]
nominal = {"k_a": 0.013, "k_v": 0.001, "m_1": 7.0, "F_c": 0.0, "motor_delay": 0.0}
par = json.load(open("id/identify.json"))["parameters"]
print("| parameter | nominal | truth | identified | 95 % interval | |")
print("|---|---|---|---|---|---|")
for key, e in par.items():
    n = key.removeprefix("plant_params.")
    t = truth[n.split("[")[0]][int(n[-2])] if "[" in n else truth.get(n, nominal.get(n))
    ci = e["ci95"]
    verdict = "-" if ci is None else ("inside" if ci[0] <= t <= ci[1] else "**outside**")
    print(f"| `{n}` | {e['nominal']:.6g} | {t:.6g} | {e['value']:.6g} | "
          f"{'-' if ci is None else f'[{ci[0]:.6g}, {ci[1]:.6g}]'} | {verdict} |")
d = json.load(open("id/identify.json"))
print("fit (noise units)", round(d["fit"]["weighted"], 3), "validation nominal",
      round(d["validation"]["nominal"]["weighted"], 3), "identified", round(d["validation"]["identified"]["weighted"], 3),
      "status", d["status"], "wall", round(d["wall_s"], 1), "s")
PY
# the gains tuned on the identified parameters, and (for comparison) on the nominal model as shipped
( time mt tune rstsm_hgo --params id/identified.toml --out tune --jobs "$jobs" ) > tune.txt 2>&1
( time mt tune rstsm_hgo --out tune-nominal --jobs "$jobs" ) > tune-nominal.txt 2>&1
# on the identified twin itself: runs shortened to 15 s (events at the same fraction), the file's budget
( time mt tune rstsm_hgo --plant mujoco --params id/identified.toml --duration 15 --out tune-twin --jobs "$jobs" ) \
  > tune-twin.txt 2>&1
grep -hE "objective default|candidates in" tune.txt tune-nominal.txt tune-twin.txt
gains_of() { python -c "import tomllib, sys; g = tomllib.load(open(sys.argv[1], 'rb'))['params']; print(' '.join('--set=params.%s=%s' % (k, str(v).replace(' ', '')) for k, v in g.items()))" "$1"; }
echo "| scenario (hidden twin, 40 s) | gains | max \|e_x\|, \|e_y\| last 10 s [m] | RMS position error last 10 s [m] |"
echo "|---|---|---|---|"
for sc in circle circle_load eight anti_c; do
  for g in paper tuned-nominal tuned-identified tuned-identified-twin; do
    extra=()
    [ "$g" = tuned-nominal ] && read -r -a extra <<< "$(gains_of tune-nominal/tuned.toml)"
    [ "$g" = tuned-identified ] && read -r -a extra <<< "$(gains_of tune/tuned.toml)"
    [ "$g" = tuned-identified-twin ] && read -r -a extra <<< "$(gains_of tune-twin/tuned.toml)"
    mt run "$sc" --method rstsm-hgo --set plant=mujoco --params hidden.toml "${extra[@]}" --quiet --out "check-$sc-$g" > /dev/null
    python -c "
import json; m = json.load(open('check-$sc-$g/metrics.json'))
print(f\"| $sc | $g | {max(m['max_error_last_10s'][:2]):.3g} | {m['rms_position_error_last_10s']:.3g} |\")"
  done
done
