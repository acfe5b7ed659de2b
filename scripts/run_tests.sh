#!/usr/bin/env bash
# The test suite as two pytest processes side by side (`make test` runs this):
#
#   scripts/run_tests.sh [PYTEST_ARGS...]   (e.g. -k lockstep, or test/test_stage.py)
#
#   wall clock  the tests marked wall_clock (a bound on wall time, a real-time loop, a
#               provoked stall, a kill, several busy processes of their own), one after
#               the other;
#   other       every other test (in-process computation, lockstep runs), one after the
#               other.
# So beside a wall-clock test runs at most one other test, which keeps about one core
# busy: the condition the suite is soaked in beside a CPU hog (test/conftest.py).
# Each line is prefixed with its process's name; each prints its own failures and
# slowest tests. PYTHON (default python3) runs pytest; each process has its own
# --basetemp. Exit status: the first failure's; else 0, or 5 (pytest's "no tests
# collected") if neither process collected any.
set -uo pipefail
set -m  # each pytest in a process group of its own, which does not ignore SIGINT (as a
# background command of a script otherwise does); the trap below sends SIGINT to both
# groups, as Ctrl-C sends it to a plain pytest's: its tests' finally blocks stop the
# nodes they started, and a script a fixture runs gets it too
cd "$(dirname "$0")/.."
python=${PYTHON:-python3}
base=$(mktemp -d "${TMPDIR:-/tmp}/pea_stage_tests.XXXXXX")
pids=()
trap 'for pid in "${pids[@]}"; do kill -INT -- "-$pid" 2>/dev/null; done; wait; rm -rf "$base"; exit 130' INT TERM

start() {  # NAME MARK_EXPRESSION PYTEST_ARGS...: one pytest process, its lines prefixed
  local name=$1 marks=$2
  shift 2
  "$python" -m pytest -q -p no:cacheprovider --basetemp "$base/${name// /_}" -m "$marks" \
    --durations=15 "$@" "${targets[@]}" > >(sed -u "s/^/[$name] /") 2>&1 &
  pids+=($!)
}

targets=(test)  # the whole suite, unless the arguments name test files or folders
for arg in "$@"; do
  [[ $arg != -* && -e ${arg%%::*} ]] && targets=()
done

start "wall clock" "wall_clock" "$@"
start "other" "not wall_clock" "$@"

status=5
for pid in "${pids[@]}"; do
  wait "$pid"
  code=$?
  if ((code != 5 && (status == 5 || status == 0))); then
    status=$code
  fi
done
wait  # the prefixing of the last lines
rm -rf "$base"
exit "$status"
