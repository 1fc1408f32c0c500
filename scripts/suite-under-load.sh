#!/usr/bin/env bash
# The host suite N times in a row with a CPU hog beside it (the "Truth first" issue's check that no test
# depends on an idle machine). The hog is one busy Python process per core minus one, killed on every exit.
#   scripts/suite-under-load.sh [N=3] [extra pytest args]
set -uo pipefail
cd "$(dirname "$0")/.." || exit 2
N="${1:-3}"
[ $# -gt 0 ] && shift
HOGS=()
cleanup() { for p in "${HOGS[@]}"; do kill "$p" 2>/dev/null; done; }
trap cleanup EXIT INT TERM
cores=$(nproc)
for _ in $(seq 1 $((cores > 1 ? cores - 1 : 1))); do
  python3 -c 'while True: pass' &
  HOGS+=($!)
done
echo "suite-under-load: ${#HOGS[@]} hog process(es) on $cores cores; $N runs"
fail=0
for i in $(seq 1 "$N"); do
  start=$(date +%s)
  .venv/bin/python -m pytest -m "not vcan" -q -p no:cacheprovider "$@" >".suite-under-load.$i.log" 2>&1
  rc=$?
  echo "run $i: exit $rc in $(($(date +%s) - start)) s: $(tail -n 1 ".suite-under-load.$i.log")"
  [ "$rc" = 0 ] || fail=1
done
exit "$fail"
