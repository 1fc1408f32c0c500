#!/bin/sh
# Runs as PID 1's child inside the virtme-ng VM (started by run-tests.sh); not for use on a host.
#   guest.sh RESULTS_DIR
# RESULTS_DIR is the host directory shared read-write over 9p; it holds guest.env
# (written by run-tests.sh) and receives: booted, pytest.log, junit.xml, rc,
# or infra_error (one line: why the VM could not be set up: the machine, not the code),
# or guest_error (one line: the VM is set up but the environment under test is broken,
# e.g. the venv cannot `import can`; always a failure of the stage).
RES="$1"
# shellcheck disable=SC1091
. "$RES/guest.env" # ROOT PY_BASE PY_VER PYTEST_ARGS GUEST_CMD
echo booted >"$RES/booted"

infra() {
  echo "$*" >"$RES/infra_error"
  echo "guest: infra error: $*"
  exit 0
}

defect() {
  echo "$*" >"$RES/guest_error"
  echo "guest: error: $*"
  exit 0
}

for m in virtio_blk squashfs overlay can can_raw can_bcm vcan; do
  modprobe "$m" 2>/dev/null || infra "modprobe $m failed in the VM"
done

# Disks are attached with serial numbers: env (python + venv) and repo (work tree).
dev_for() {
  for d in /sys/block/vd*; do
    [ "$(cat "$d/serial" 2>/dev/null)" = "$1" ] && { echo "/dev/${d##*/}"; return 0; }
  done
  return 1
}
ENV_DEV="$(dev_for acrobotenv)" || infra "environment disk not found in the VM"
REPO_DEV="$(dev_for acrobotrepo)" || infra "repository disk not found in the VM"

S=/run/acrobot
mkdir -p "$S/env" "$S/repo" "$S/up" "$S/results"
# The results share sits under ROOT, which is about to be covered by an overlay.
mount --bind "$RES" "$S/results" || infra "cannot bind the results dir"
RES="$S/results"
mount -t squashfs -o ro "$ENV_DEV" "$S/env" || infra "cannot mount the environment image"
mount -t squashfs -o ro "$REPO_DEV" "$S/repo" || infra "cannot mount the repository image"
mount -t tmpfs tmpfs "$S/up" && mkdir -p "$S/up/u" "$S/up/w"
# Same paths as on the host (the editable install, shebangs and pyvenv.cfg name
# them), but backed by block devices; writes go to tmpfs and vanish with the VM.
mount -t overlay overlay -o "lowerdir=$S/repo,upperdir=$S/up/u,workdir=$S/up/w" "$ROOT" \
  || infra "cannot overlay the repository"
mount --bind "$S/env/base" "$PY_BASE" || infra "cannot bind the python install over $PY_BASE"
mount --bind "$S/env/venv" "$ROOT/.venv" || infra "cannot bind the venv over $ROOT/.venv"

cd "$ROOT" || infra "cannot cd $ROOT"
ip link set lo up 2>/dev/null
t0=$(cut -d' ' -f1 /proc/uptime)
if ! "$ROOT/.venv/bin/python" -c 'import can' 2>"$RES/import.err"; then
  defect "python cannot import can in the VM: $(tail -n 1 "$RES/import.err")"
fi
t1=$(cut -d' ' -f1 /proc/uptime)
echo "import_can_s=$(awk "BEGIN{print $t1-$t0}")" >"$RES/timings"
echo "guest: import can took $(awk "BEGIN{print $t1-$t0}") s"

export ACROBOT_VCAN_IN_VM=1 PYTHONDONTWRITEBYTECODE=
if [ -n "${GUEST_CMD:-}" ]; then
  # Diagnostics (VCAN_GUEST_CMD of run-tests.sh): any command in the prepared guest instead of pytest.
  sh -c "$GUEST_CMD" >"$RES/pytest.log" 2>&1
else
  # shellcheck disable=SC2086
  "$ROOT/.venv/bin/python" -m pytest -m vcan -p no:cacheprovider --junitxml="$RES/junit.xml" \
    --basetemp=/run/acrobot/pytest-tmp $PYTEST_ARGS \
    >"$RES/pytest.log" 2>&1
fi
rc=$?
t2=$(cut -d' ' -f1 /proc/uptime)
# The tests' working files (child outputs, captures, MCAP logs) for the post-mortem on the host.
[ -d /run/acrobot/pytest-tmp ] && cp -r /run/acrobot/pytest-tmp "$RES/pytest-tmp" 2>/dev/null
echo "pytest_s=$(awk "BEGIN{print $t2-$t1}")" >>"$RES/timings"
sync
echo "$rc" >"$RES/rc"
sync
echo "guest: pytest exited $rc"
