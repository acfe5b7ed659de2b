#!/usr/bin/env bash
# Reproduce the published experiments through the ROS graph in lockstep, record each
# run, and print the tables computed from the recordings beside the published values.
#
#   scripts/reproduce.sh [--quick | --full] [-o OUT_DIR] [-b BIN_DIR]
#
#   (default)  the 10 µm step (12 s) and the complex signal (15.5 s): ≈ 4 min
#   --full     all 14 published steps (12 s each) and the complex signal: ≈ 30 min
#   --quick    the 10 µm step (6 s) and 1.5 s of the complex signal (CI)
#   -o         output directory (default runs/reproduce); one sub-directory per run
#              with its bag, logs and samples.csv; plots of the complex run in plots/
#   -b         directory of the executables (default: PATH, else $PYTHON -m …)
# Exit status: 0 if every run succeeded and the tables were computed.
# Each run shows its progress on stderr (scripts/run_experiment.sh): a bar on a
# terminal, a line every 5 s otherwise.
set -euo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
mode=default out=runs/reproduce bin_args=()
while (($#)); do
  case $1 in
    --quick) mode=quick ;;
    --full) mode=full ;;
    -o) out=$2; shift ;;
    -b) bin_args=(-b "$2"); shift ;;
    -h|--help) sed -n '2,15p' "$0"; exit 0 ;;
    *) echo "unknown argument $1" >&2; exit 2 ;;
  esac
  shift
done
case $mode in
  quick)   steps=(10); step_s=6; complex_s=1.5 ;;
  default) steps=(10); step_s=12; complex_s=15.5 ;;
  full)    steps=(1 2 3 5 10 20 30 40 50 60 70 80 90 100); step_s=12; complex_s=15.5 ;;
esac
tool() {  # a console script of the package, or the module from $PYTHON
  if [[ -z ${PYTHON:-} ]] && command -v "$1" >/dev/null 2>&1; then "$1" "${@:2}"
  else "${PYTHON:-python3}" -m "pea_stage.tools.$1" "${@:2}"; fi
}
rm -rf "$out"
mkdir -p "$out"
bags=()
runs=$((${#steps[@]} + 1)) index=0
for amplitude in "${steps[@]}"; do
  run=$out/step_$amplitude
  index=$((index + 1))
  echo "== run $index of $runs: step $amplitude µm, $step_s s (lockstep, recorded)"
  "$here/scripts/run_experiment.sh" -p thesis -e step -o "$run" -r "$run/bag" "${bin_args[@]}" \
    -s "trajectory:step.amplitude_um:=$amplitude" -s "trajectory:step.duration:=$step_s"
  bags+=("$run/bag")
done
run=$out/complex
echo "== run $runs of $runs: complex signal, $complex_s s from x(0) = 5 µm, x'(0) = -2 µm/s (lockstep, recorded)"
"$here/scripts/run_experiment.sh" -p thesis -e complex -o "$run" -r "$run/bag" "${bin_args[@]}" \
  -s "trajectory:complex.duration:=$complex_s" \
  -s plant:initial_position_um:=5.0 -s plant:initial_velocity_um_s:=-2.0
bags+=("$run/bag")
echo
tool published_tables "${bags[@]}"
tool metrics "$run/bag" --plots "$out/plots" | tail -1
