#!/usr/bin/env bash
# Fresh-clone CI runs, one after the other: QUIET runs on the machine as it is, then HOG
# runs beside a CPU hog (one process spinning on one core, started before the run and
# killed after it). Each run clones this repository's HEAD into a new directory and
# runs `.ci/run` with no standard input and CI=true, as CI does.
#
#   scripts/ci_soak.sh [--quiet N] [--hog N] [--out DIR]   (defaults: 5, 5, runs/ci_soak)
#
# Writes DIR/soak.tsv (kind, run, exit status, seconds, commit) and DIR/<kind>_<k>.log,
# and prints one line per run; exit 0 only if every run passed.
set -uo pipefail
quiet=5 hog=5 out=runs/ci_soak
while (($#)); do
  case $1 in
    --quiet) quiet=$2; shift 2 ;;
    --hog) hog=$2; shift 2 ;;
    --out) out=$2; shift 2 ;;
    *) echo "usage: $0 [--quiet N] [--hog N] [--out DIR]" >&2; exit 2 ;;
  esac
done
root=$(cd "$(dirname "$0")/.." && pwd)
commit=$(git -C "$root" rev-parse --short HEAD)
mkdir -p "$out"
out=$(cd "$out" && pwd)
work=$(mktemp -d "${TMPDIR:-/tmp}/pea_stage_ci_soak.XXXXXX")
hog_pid=
trap '[ -n "$hog_pid" ] && kill "$hog_pid" 2>/dev/null; rm -rf "$work"; exit 130' INT TERM
[ -s "$out/soak.tsv" ] || printf 'kind\trun\tstatus\tseconds\tcommit\n' > "$out/soak.tsv"
failed=0

one() {  # KIND K
  local kind=$1 k=$2 clone="$work/$1_$2" log="$out/$1_$2.log" start status seconds
  git clone -q "$root" "$clone" || return 1
  if [ "$kind" = hog ]; then
    python3 -c 'while True: pass' &
    hog_pid=$!
  fi
  start=$(date +%s.%N)
  (cd "$clone" && CI=true bash .ci/run </dev/null >"$log" 2>&1)
  status=$?
  seconds=$(python3 -c "import sys; print(f'{float(sys.argv[2]) - float(sys.argv[1]):.0f}')" \
    "$start" "$(date +%s.%N)")
  if [ -n "$hog_pid" ]; then kill "$hog_pid" 2>/dev/null; wait "$hog_pid" 2>/dev/null; hog_pid=; fi
  rm -rf "$clone"
  printf '%s\t%s\t%s\t%s\t%s\n' "$kind" "$k" "$status" "$seconds" "$commit" >> "$out/soak.tsv"
  echo "$kind run $k: exit $status in $seconds s ($(grep -hE '\] [0-9]+ (passed|failed)' "$log" | sed 's/ in .*//' | tr '\n' ';'))"
  ((status == 0)) || failed=1
}

for ((k = 1; k <= quiet; k++)); do one quiet "$k"; done
for ((k = 1; k <= hog; k++)); do one hog "$k"; done
rm -rf "$work"
exit "$failed"
