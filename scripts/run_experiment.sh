#!/usr/bin/env bash
# Run one experiment through the plant, controller and trajectory nodes, without launch.
#
#   scripts/run_experiment.sh [-p PRESET] [-e EXPERIMENT] [-o OUT_DIR] [-n NAMESPACE]
#                             [-t TIMEOUT_S] [-b BIN_DIR] [-s NODE:NAME:=VALUE]...
#                             [-r BAG] [-y REFERENCE_BAG]
#
#   -p  preset name in config/ (thesis, finite_time, realtime_1khz, pid) or a YAML path
#   -e  step | step_series | complex | sine | triangle   (default: the preset's)
#   -o  output directory: samples.csv (+ .timing.json) and one log per node
#   -n  namespace for the whole stage (lockstep /clock is remapped into it too)
#   -t  give up after this many seconds without progress (default 600): connecting,
#       or with the trajectory's sample count unchanged (its "progress:" lines), so a
#       slow run on a loaded machine goes on and a stuck one stops
#   -b  directory holding the plant/controller/trajectory executables (default: PATH,
#       e.g. install/pea_stage/lib/pea_stage after a colcon build, or a venv's bin;
#       if none is found, or $PYTHON is set: $PYTHON -m pea_stage.nodes.NAME, which
#       runs the source tree when started from the repository root)
#   -s  extra parameter for one node, e.g. -s trajectory:step.duration:=5
#       or -s plant:initial_position_um:=5.0 (repeatable; nodes: plant, controller,
#       trajectory, recorder, replay)
#   -r  record the run into the bag directory BAG (recorder node, MCAP; must not exist)
#   -y  no trajectory node: replay the reference and experiment_done of REFERENCE_BAG
#       into this run (replay node, paced by the live /clock)
#
# Starts the three nodes in the background, waits until they report being connected,
# waits for the trajectory's end of experiment, stops them with SIGTERM and waits.
# Progress goes to stderr (samples done of total, experiment time, samples per second,
# ETA): a bar on a terminal, a line every 5 s otherwise (PEA_STAGE_PROGRESS=off: none),
# from the trajectory node's progress lines (python -m pea_stage.progress follow).
# Exit status: 0 if the experiment ended and every node exited 0; 1 otherwise.
set -u

here=$(cd "$(dirname "$0")/.." && pwd)
preset=thesis experiment="" out=runs/experiment namespace="" timeout=600 bin=""
bag="" reference_bag=""
declare -A extra=([plant]="" [controller]="" [trajectory]="" [recorder]="" [replay]="")
while getopts "p:e:o:n:t:b:s:r:y:h" opt; do
  case $opt in
    p) preset=$OPTARG ;;
    e) experiment=$OPTARG ;;
    o) out=$OPTARG ;;
    n) namespace=${OPTARG#/} ;;
    t) timeout=$OPTARG ;;
    b) bin=$OPTARG ;;
    s) node=${OPTARG%%:*}
       [[ -v "extra[$node]" ]] || { echo "unknown node in -s $OPTARG" >&2; exit 2; }
       extra[$node]+=" -p ${OPTARG#*:}" ;;
    r) bag=$OPTARG ;;
    y) reference_bag=$OPTARG ;;
    h) sed -n '2,29p' "$0"; exit 0 ;;
    *) exit 2 ;;
  esac
done

if [[ -f $preset ]]; then params=$preset
elif [[ -f $here/config/$preset.yaml ]]; then params=$here/config/$preset.yaml
else echo "no preset '$preset' (config/*.yaml or a path)" >&2; exit 2; fi

mkdir -p "$out"
out=$(cd "$out" && pwd)
rm -f "$out"/samples.csv "$out"/samples.csv.timing.json "$out"/*.log

launcher() {  # the command that starts node $1
  if [[ -n $bin ]]; then echo "$bin/$1"
  elif [[ -z ${PYTHON:-} ]] && command -v "$1" >/dev/null 2>&1; then command -v "$1"
  else echo "${PYTHON:-python3} -m pea_stage.nodes.$1"; fi
}

progress_python() {  # a Python that imports pea_stage.progress: $PYTHON, the one of the
  # trajectory executable (its #! line), or python3
  local exe first py candidates=()
  [[ -n ${PYTHON:-} ]] && candidates+=("$PYTHON")
  read -r exe _ <<<"$(launcher trajectory)"
  if [[ -f $exe ]] && IFS= read -r first <"$exe" 2>/dev/null && [[ $first == '#!'* ]]; then
    candidates+=("${first#\#!}")
  fi
  candidates+=(python3)
  for py in "${candidates[@]}"; do
    # shellcheck disable=SC2086  # a #! line such as "/usr/bin/env python3" is two words
    if $py -c 'import pea_stage.progress, tqdm' 2>/dev/null; then echo "$py"; return 0; fi
  done
  return 1
}

progress_pid=""
start_progress() {  # the follower of $1's log: progress on stderr until stop_progress
  [[ -z $progress_pid && ${PEA_STAGE_PROGRESS:-auto} != off ]] || return 0
  local py
  if ! py=$(progress_python); then
    echo "no progress display: no Python here imports pea_stage.progress" >&2; return 0
  fi
  # shellcheck disable=SC2086
  $py -m pea_stage.progress follow "$out/$1.log" --desc "$(basename "$out")" &
  progress_pid=$!
}

stop_progress() {  # SIGTERM the follower: it reads the rest of the log, prints its last
  # state and exits; $1 s at most first for the trajectory to log the end (it may lag)
  [[ -n $progress_pid ]] || return 0
  local _
  for _ in $(seq $((${1:-0} * 20))); do
    grep -qs "experiment done at t" "$out/trajectory.log" && break; sleep 0.05
  done
  kill -TERM "$progress_pid" 2>/dev/null
  wait "$progress_pid" 2>/dev/null
  progress_pid=""
}

if [[ -n $namespace ]]; then
  # parameter file sections name nodes by their full name: move them into the namespace
  sed -E "s#^(plant|controller|trajectory|recorder|replay):#/$namespace/\1:#" "$params" >"$out/params.yaml"
  params=$out/params.yaml
fi
ros_args=(--ros-args --params-file "$params")
if [[ -n $namespace ]]; then
  ros_args+=(-r "__ns:=/$namespace" -r "/clock:=/$namespace/clock")
fi
[[ -n $experiment ]] && extra[trajectory]+=" -p experiment:=$experiment"
extra[controller]+=" -p sample_log:=$out/samples.csv"

# The nodes of this run: the loop (plant, controller) and its reference (trajectory, or
# a replay of a recorded one); the recorder first, so that it is there from sample 0.
loop=(plant controller)
source_node=trajectory
if [[ -n $reference_bag ]]; then
  source_node=replay
  extra[replay]+=" -p bag:=$(realpath "$reference_bag") -p timing:=clock -p use_sim_time:=true"
  extra[replay]+=" -p topics:=[/reference,/experiment_done]"
  if [[ -n $namespace ]]; then
    extra[replay]+=" -p topics:=[/$namespace/reference,/$namespace/experiment_done]"
  fi
fi
nodes=("${loop[@]}" "$source_node")
if [[ -n $bag ]]; then
  [[ -e $bag ]] && { echo "$bag exists: refusing to overwrite a bag" >&2; exit 2; }
  extra[recorder]+=" -p output:=$(realpath -m "$bag")"
  # the first sample waits until the recorder is matched: on measured_state (plant) and
  # on command and controller_state (controller); a -s of its own (a further subscriber,
  # such as the live view) wins
  for node in plant controller; do
    [[ ${extra[$node]} == *start_subscribers:=* ]] || extra[$node]+=" -p start_subscribers:=2"
  done
  nodes=(recorder "${nodes[@]}")
fi

export RCUTILS_LOGGING_BUFFERED_STREAM=0 RCUTILS_COLORIZED_OUTPUT=0 PYTHONUNBUFFERED=1
# In a log the progress starts at once (its lines show the wait for the nodes too); on a
# terminal after the "connected:" line (a bar and this script's lines would share a line).
[[ -t 2 ]] || start_progress "$source_node"
# A node stops within 2 s of SIGTERM on its own (test_nodes_signals.py); the nodes of
# a recorded run run at nice 10, and on a saturated machine their exit (DDS teardown, a
# CPU-bound second) took over 5 s of wall time. A hung one is still killed, and fails the run.
STOP_GRACE_S=30
stop_all() {  # SIGTERM, wait up to STOP_GRACE_S, then SIGKILL (a failure)
  local node status=0 deadline
  stop_progress 0
  for node in "${nodes[@]}"; do kill -TERM "${pid[$node]}" 2>/dev/null; done
  deadline=$((SECONDS + STOP_GRACE_S))
  for node in "${nodes[@]}"; do
    while kill -0 "${pid[$node]}" 2>/dev/null && ((SECONDS < deadline)); do sleep 0.05; done
    if kill -0 "${pid[$node]}" 2>/dev/null; then
      echo "$node did not stop within $STOP_GRACE_S s of SIGTERM: killed" >&2
      kill -KILL "${pid[$node]}" 2>/dev/null; wait "${pid[$node]}" 2>/dev/null; status=1
    else
      wait "${pid[$node]}"; local code=$?
      if ((code != 0)); then echo "$node exited with $code (log: $out/$node.log)" >&2; status=1; fi
    fi
  done
  return $status
}
trap 'stop_all; exit 1' INT TERM

started_alive() {  # the recorder and the loop, before the source node starts
  local node
  for node in recorder "${loop[@]}"; do
    kill -0 "${pid[$node]}" 2>/dev/null && continue
    echo "$node stopped early (log: $out/$node.log)" >&2; return 1
  done
}

recorder_has_the_loop() {  # real time, recording: before the experiment starts, the
  # recorder has received every topic the loop publishes from its first tick on
  # (measured_state, and the controller's topics from its "loop:" line); DDS discovery
  # can take seconds, and an experiment started before it would be missing from the bag.
  # Lockstep needs no wait: plant and controller hold their first sample until
  # start_subscribers are matched. Returns 1 if a node stopped or $timeout s passed.
  local line topics topic deadline=$((SECONDS + timeout))
  while ! line=$(grep -s -m1 "]: loop: " "$out/controller.log"); do
    started_alive || return 1
    ((SECONDS < deadline)) || { echo "timed out: the controller did not start" >&2; return 1; }
    sleep 0.05
  done
  [[ $line == *"loop: realtime "* ]] || return 0
  IFS=', ' read -r -a topics <<<"measured_state ${line##*publishes }"
  for topic in "${topics[@]}"; do
    until grep -qs "receiving .*/$topic\$" "$out/recorder.log"; do
      started_alive || return 1
      if ((SECONDS >= deadline)); then
        echo "timed out: the recorder received no $topic in $timeout s (log: $out/recorder.log)" >&2
        return 1
      fi
      sleep 0.05
    done
  done
  echo "recording: the recorder receives ${topics[*]}"
}

declare -A pid
for node in "${nodes[@]}"; do
  if [[ -n $bag && $node == "$source_node" ]] && ! recorder_has_the_loop; then
    nodes=("${!pid[@]}"); stop_all; exit 1
  fi
  # When recording, the lockstep nodes (which run as fast as the CPU lets them) get a
  # lower priority, so that the recorder keeps up with them on a small machine.
  priority=()
  [[ -n $bag && $node != recorder ]] && priority=(nice -n 10)
  # shellcheck disable=SC2086  # word splitting of the launcher and the extra -p args
  "${priority[@]}" $(launcher $node) "${ros_args[@]}" ${extra[$node]} >"$out/$node.log" 2>&1 &
  pid[$node]=$!
  if [[ $node == recorder ]]; then  # let it subscribe before the others start
    for _ in $(seq 100); do grep -qs "recording to" "$out/recorder.log" && break; sleep 0.05; done
  fi
done


alive() {  # the recorder and the replay may end by themselves; the others may not
  local node
  for node in "${loop[@]}" trajectory recorder; do
    [[ -v "pid[$node]" ]] || continue
    [[ $node == recorder ]] && [[ $state == done ]] && continue
    if ! kill -0 "${pid[$node]}" 2>/dev/null; then
      echo "$node stopped early (log: $out/$node.log):" >&2; tail -5 "$out/$node.log" >&2
      return 1
    fi
  done
}

connected() {
  grep -qs "connected:" "$out/plant.log" && grep -qs "connected:" "$out/controller.log" &&
    { [[ $source_node == replay ]] || grep -qs "connected:" "$out/trajectory.log"; }
}

deadline=$((SECONDS + timeout))
state=connecting
marker="" checked=0
while :; do
  if ((SECONDS > checked)); then  # once a second: has the run moved on?
    checked=$SECONDS
    now=$(grep -o 'progress: [0-9]*/' "$out/$source_node.log" 2>/dev/null | tail -1)
    if [[ -n $now && $now != "$marker" ]]; then marker=$now; deadline=$((SECONDS + timeout)); fi
  fi
  if ! alive; then stop_all; exit 1; fi
  if [[ $state == connecting ]] && connected; then
    state=running
    if [[ $source_node == trajectory ]]; then
      echo "connected: running $(grep -o 'connected: .*' "$out/trajectory.log")"
    else
      echo "connected: replaying the reference of $reference_bag"
    fi
    start_progress "$source_node"
  fi
  if grep -qs "experiment '.*' done" "$out/controller.log"; then
    state=done
    # the controller writes its samples when it sees the end; the recorder closes its
    # bag by itself once it has the end too (stop_on_done): give both a moment
    sleep 0.2
    if [[ -v "pid[recorder]" ]]; then
      for _ in $(seq 200); do kill -0 "${pid[recorder]}" 2>/dev/null || break; sleep 0.05; done
    fi
    if [[ $source_node == trajectory ]]; then stop_progress 5; else stop_progress 0; fi
    break
  fi
  if ((SECONDS >= deadline)); then
    echo "timed out: no progress for $timeout s ($state${marker:+, last ${marker%/}})" >&2
    stop_all; exit 1
  fi
  sleep 0.1
done
stop_all; status=$?
if [[ -n $bag ]]; then
  # a bag without the loop's samples is a failed run, whatever the exit codes said
  closed=$(grep -o 'bag closed: .*' "$out/recorder.log")
  if [[ -z $closed ]]; then
    echo "the recorder did not close its bag (log: $out/recorder.log)" >&2; status=1
  elif ! [[ $closed =~ measured_state:\ [1-9] ]]; then
    echo "the bag holds no measured_state message: nothing of the loop was recorded" \
         "(log: $out/recorder.log)" >&2
    status=1
  else
    echo "bag: $bag"
  fi
fi
if ((status == 0)); then echo "done: $out/samples.csv"; fi
exit $status
