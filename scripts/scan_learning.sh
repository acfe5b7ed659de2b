#!/usr/bin/env bash
# A scan learned in the stage node: a triangle streamed by the trajectory node, pass by
# pass, recorded, then the pass table and the report. Without launch files.
#
#   scripts/scan_learning.sh [-l LOW] [-H HIGH] [-f HZ] [-n PASSES] [-s STAGE] [-o OUT_DIR]
#                            [-p NAME:=VALUE]...
#
#   -l -H  the triangle's low and high levels, µm (default 10 48)
#   -f     its frequency, Hz (default 100)
#   -n     passes the trajectory streams (default 30)
#   -s     the simulated stage (a preset or a stage YAML; default realistic)
#   -o     output directory (default runs/scan_learning): scan.npz (the learned file:
#          made by `learn` with 3 offline passes if it is not there, then learned further
#          by every run), bag/, passes.txt (metrics' table), report.html, one log per node
#   -p     another parameter of the stage node (repeatable; after the script's own
#          robust.gain_adaptation_s:=0.0, the law's input-gain adaptation off while it
#          learns: docs/learning.md), e.g. -p robust.gain_adaptation_s:=0.25
#
# Exit status: 0 if every node exited 0 and the bag has learned passes; 1 otherwise;
# 2 for bad options or a refused learned file.
set -u

here=$(cd "$(dirname "$0")/.." && pwd)
low=10 high=48 hz=100 passes=30 stage=realistic out=runs/scan_learning extra=()
while getopts "l:H:f:n:s:o:p:h" opt; do
  case $opt in
    l) low=$OPTARG ;; H) high=$OPTARG ;; f) hz=$OPTARG ;; n) passes=$OPTARG ;;
    s) stage=$OPTARG ;; o) out=$OPTARG ;;
    p) extra+=(-p "$OPTARG") ;;
    h) sed -n '2,17p' "$0"; exit 0 ;;
    *) exit 2 ;;
  esac
done
python=${PYTHON:-python3}
mkdir -p "$out" && out=$(cd "$out" && pwd)
cd "$here" || exit 2
run() { "$python" -m "pea_stage.$1" "${@:2}"; }  # the source tree's modules
file=$out/scan.npz
if [[ ! -f $file ]]; then
  run tools.learn --triangle "$low" "$high" "$hz" --stage "$stage" --passes 3 \
    --file "$file" > "$out/learn.log" || { cat "$out/learn.log" >&2; exit 2; }
fi
rm -rf "$out/bag"
pids=()
cleanup() { for pid in "${pids[@]}"; do kill -TERM "$pid" 2>/dev/null; done; }
trap cleanup EXIT
"$python" -m pea_stage.nodes.recorder --ros-args -p "output:=$out/bag" -p "topics:=[samples,/diagnostics]" \
  -p stop_on_done:=false > "$out/recorder.log" 2>&1 & pids+=($!)
"$python" -m pea_stage.nodes.stage --ros-args -p "stage:=$stage" -p "learning.file:=$file" \
  -p "initial_position_um:=$low" -p start_subscribers:=1 -p rt.lock_memory:=false \
  -p robust.gain_adaptation_s:=0.0 "${extra[@]}" > "$out/stage.log" 2>&1 & stage_pid=$!
wait_for() {  # file text seconds
  local deadline=$((SECONDS + $3))
  until grep -q "$2" "$1" 2>/dev/null; do
    ((SECONDS < deadline)) || { echo "no '$2' in $1 after $3 s" >&2; cat "$1" >&2; return 1; }
    kill -0 "$stage_pid" 2>/dev/null || { echo "the stage node exited" >&2; cat "$out/stage.log" >&2; return 1; }
    sleep 0.2
  done
}
status=0
if wait_for "$out/stage.log" "connected:" 120; then
  duration=$("$python" -c "print($passes / $hz)")
  "$python" -m pea_stage.nodes.trajectory --ros-args -p timing:=realtime -p start_delay:=0.3 -p preview:=1.0 \
    -p experiment:=triangle -p "triangle.low_um:=$low" -p "triangle.high_um:=$high" \
    -p "triangle.frequency_hz:=$hz" -p "triangle.duration:=$duration" \
    > "$out/trajectory.log" 2>&1 & trajectory_pid=$!
  wait_for "$out/trajectory.log" "experiment done at" $((60 + passes / 10)) || status=1
  kill -TERM "$trajectory_pid" 2>/dev/null; wait "$trajectory_pid" || status=1
  wait_for "$out/stage.log" "learning: trajectory 1: .* passes learned" 20 || status=1
  sleep 1.2  # one more diagnostics period into the bag
else
  status=1
fi
kill -TERM "$stage_pid" 2>/dev/null; wait "$stage_pid" || status=1
grep -q "refusing to start" "$out/stage.log" && { cat "$out/stage.log" >&2; exit 2; }
cleanup; for pid in "${pids[@]}"; do wait "$pid" || status=1; done; pids=()
grep "learning" "$out/stage.log" | sed 's/^\[[A-Z]*\] \[[0-9.]*\] \[stage\]: //'
run tools.metrics "$out/bag" --html "$out/report.html" > "$out/metrics.txt" || status=1
sed -n '/learning: RMS error per pass/,/^$/p' "$out/metrics.txt" > "$out/passes.txt"
[[ -s $out/passes.txt ]] || { echo "no learned pass in the bag" >&2; status=1; }
cat "$out/passes.txt"
echo "report: $out/report.html"
exit $status
