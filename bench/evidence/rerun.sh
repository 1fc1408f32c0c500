#!/usr/bin/env bash
# Rerun the region-of-attraction and robustness evidence of docs/findings.md on whatever laws the tree holds.
#
#   bench/evidence/rerun.sh [LAW ...]              # default: every shipped balance law but the MPC
#   ROBUST="lqr pfl" bench/evidence/rerun.sh       # the robustness study for these laws only (default: LAWS)
#   WORKERS=0 bench/evidence/rerun.sh              # in this process (default: 2 worker processes)
#   KALMAN=0 bench/evidence/rerun.sh               # skip the study behind the Kalman stage
#
# One sweep at a time, at nice 5, each under a timeout (the development host is shared): first one
# 61 × 61 ROA map per law (bench/evidence/roa-150; two chunks, one per worker), then the robustness
# study of the ROBUST laws in one command (bench/evidence/robustness; one study per worker; it writes
# its tables only when every study is done), then the same study behind configs/paper.yaml's Kalman
# stage (configs/evidence-150-kalman.yaml, bench/evidence/robustness-kalman). No result depends on the
# workers or the chunks: a study is one seeded batch, and the ROA starts are noise-free.
# Writes bench/evidence/rerun.log: the date, the load average, `git status --short acrobot_hil/control
# configs` of the tree it ran on, and each command's wall time. The MPC is left out by default: its ROA
# map took 1660 s on two worker processes, and its study is of the same order.
set -u
cd "$(dirname "$0")/../.."
PY=.venv/bin
CONFIG=configs/evidence-150.yaml
LOG=bench/evidence/rerun.log
WORKERS=${WORKERS:-2}
if [ "$#" -gt 0 ]; then LAWS=("$@"); else LAWS=(com-pendulum com-pendulum-literal lqr pfl lqr-integral); fi
read -r -a ROBUST_LAWS <<<"${ROBUST:-${LAWS[*]}}"
{
  echo "# bench/evidence/rerun.sh ${LAWS[*]} (robust: ${ROBUST_LAWS[*]})"
  echo "date: $(date -u '+%Y-%m-%d %H:%M:%S UTC'), workers: $WORKERS"
  echo "load: $(cut -d' ' -f1-3 /proc/loadavg) on $(nproc) cores"
  echo "HEAD: $(git rev-parse --short HEAD)"
  echo "git status --short acrobot_hil/control configs:"
  git status --short acrobot_hil/control configs | sed 's/^/    /'
} >"$LOG"

timed() { # timed SECONDS CMD...: run at nice 5 under a timeout, log the command, its wall time and status
  local limit=$1
  shift
  local t0=$SECONDS
  timeout "$limit" nice -n 5 "$@" >>"$LOG" 2>&1
  local rc=$?
  local load
  load=$(cut -d' ' -f1-3 /proc/loadavg)
  echo "\$ $* -> rc $rc, $((SECONDS - t0)) s wall, $(date -u '+%H:%M:%S UTC'), load $load" >>"$LOG"
  return $rc
}

for law in "${LAWS[@]}"; do
  # Two chunks per map (3721 cases): large chunks keep the per-step interpreter overhead low.
  timed 1200 "$PY/acrobot-hil" roa --config "$CONFIG" --controller "$law" --grid 61 --duration 10 \
    --torque-limit 150 --workers "$WORKERS" --chunk 1861 --out bench/evidence/roa-150 --no-progress
done
ctl=()
for law in "${ROBUST_LAWS[@]}"; do ctl+=(--controller "$law"); done
timed 2400 "$PY/acrobot-hil" robust --config "$CONFIG" "${ctl[@]}" --workers "$WORKERS" \
  --out bench/evidence/robustness --no-progress
if [ "${KALMAN:-1}" != 0 ]; then
  timed 2400 "$PY/acrobot-hil" robust --config configs/evidence-150-kalman.yaml "${ctl[@]}" --workers "$WORKERS" \
    --out bench/evidence/robustness-kalman --no-progress
fi
echo "done: $(date -u '+%H:%M:%S UTC')" >>"$LOG"
