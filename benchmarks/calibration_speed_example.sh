#!/usr/bin/env bash
# docs/calibration.md's "A ros2_control robot, step by step": every command from the robot's description and
# bag to a calibrated twin of a speed-driven robot.
#   URDF -> robot (params, topic map) -> excite --drive speed (the setpoint program to send) -> the robot's bags
#   (benchmarks/ros2_control_robot.py: a hidden robot, recorded as a ros2_control robot records) -> log convert
#   -> odometry (encoders + pose) -> replay (the command log through the drivers) -> identify (drivers + chassis)
#   -> replay of the held-out log -> run the calibrated twin ([drive] kind = "speed").
#
#   bash benchmarks/calibration_speed_example.sh OUT_DIR      # about 5 min on 2 cores
#
# Needs the package importable (the venv active) and the checkout's tests/ (the bag's message builders).
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
out="$(realpath -m "$1")"
mkdir -p "$out" && cd "$out"
export PYTHONPATH="$root${PYTHONPATH:+:$PYTHONPATH}"
mt() { python -m mecanum_twin.cli.main "$@"; }
step() { printf '\n$ %s\n' "$*"; "$@"; }

# the description: the ROS 2 Mecanum layout of mecanum_twin/robot/example.py (base_link, four continuous wheel joints)
python -c "from mecanum_twin.robot.example import description; print(description())" > robot.urdf
step mt robot robot.urdf --table plant_params --out robot.toml
# the robot as it is, which the calibration does not know: its drivers' gains +15 % and -10 % against the
# defaults, 1.22 kg more on the chassis than the URDF says
cat > hidden.toml <<'TOML'
[plant_params]
drive_kp = 2.1505
drive_ki = 918.0
m_1 = 13.42
TOML
step mt excite --drive speed --seconds 60 --out ex
step mt excite --drive speed --seconds 60 --seed 1 --out ex_holdout
step python -m benchmarks.ros2_control_robot ex/program.csv robot.toml hidden.toml bag 0
step python -m benchmarks.ros2_control_robot ex_holdout/program.csv robot.toml hidden.toml bag_holdout 1
step mt log convert bag --topics robot_topics.toml --out log.csv
step mt log convert bag_holdout --topics robot_topics.toml --out holdout.csv
step mt odometry log.csv --holdout holdout.csv --params robot.toml --out odo
step mt replay log.csv --plant ideal --params robot.toml --out replay_nominal
cat > fit.toml <<'TOML'
plant = "ideal"
[fit]
"plant_params.drive_kp" = { lo = 0.5, hi = 5.0, log = true }
"plant_params.drive_ki" = { lo = 100.0, hi = 5000.0, log = true }
"plant_params.m_1" = { lo = 6.0, hi = 20.0 }
TOML
step mt identify log.csv --fit fit.toml --params robot.toml --validate holdout.csv --out id --quiet
step mt replay holdout.csv --plant ideal --params robot.toml --params id/identified.toml --out replay_identified
# the calibrated twin: the URDF's parameters with the identified ones over them, one [plant_params] file
python - <<'PY'
import tomllib
pp = {**tomllib.load(open("robot.toml", "rb"))["plant_params"], **tomllib.load(open("id/identified.toml", "rb"))["plant_params"]}
open("calibrated.toml", "w").write("[plant_params]\n" + "".join(f"{k} = {v!r}\n" for k, v in pp.items()))
PY
step mt run circle --method kinematic --set 'drive.kind="speed"' --params calibrated.toml --set duration=10 --quiet --out twin
