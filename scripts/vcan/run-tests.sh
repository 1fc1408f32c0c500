#!/usr/bin/env bash
# The vcan stage: run the `-m vcan` tests over a real SocketCAN vcan interface.
#
#   scripts/vcan/run-tests.sh [extra pytest args]
#
# - Where this kernel can create a vcan interface (lab PC, most CI runners):
#   runs `pytest -m vcan tests/vcan` directly.
# - Otherwise: prepares (scripts/vcan/prepare.sh) and boots Debian's kernel in
#   qemu (TCG) through virtme-ng, runs the same tests inside, copies the log and
#   junit.xml back to .vm/results/ and exits with the verdict below.
# - The tests are first collected on the host; afterwards scripts/vcan/check_junit.py
#   requires every collected test to have passed in junit.xml (none skipped, failed
#   or missing), natively and in the VM: pytest's exit status alone is 0 when all skip.
# - Required (CI=true, or VCAN_REQUIRED=1; .ci/run sets it): a VM that cannot be
#   prepared, booted or set up fails the stage with a one-line `vcan: error:` reason.
# - Not required (a laptop): in those cases the same tests are run on the host
#   with ACROBOT_VCAN_UNAVAILABLE=<reason>, so every one is reported SKIPPED with
#   that reason (never passed, and not a failure: the code was not tested).
# - Always a failure: a VM that booted but cannot `import can` (a defect of the
#   environment, not of the machine), and tests that failed, hung or timed out.
#
# Environment: VCAN_VM_TIMEOUT (s, default 780) bounds the VM run;
#              VCAN_FORCE_VM=1 uses the VM even where vcan works natively;
#              VCAN_GUEST_CMD='...' runs that shell command in the prepared VM instead of pytest (diagnostics;
#                no junit.xml, so a required run fails);
#              VCAN_REQUIRED=1 as CI=true; VCAN_VM_DIR (default .vm) holds the caches and results;
#              VCAN_PREPARE (default scripts/vcan/prepare.sh) is the preparation command (tests/ci fake it).
set -uo pipefail

ROOT="$(cd "$(dirname "$0")/../.." && pwd)"
cd "$ROOT" || exit 2
PY="$ROOT/.venv/bin/python"
TESTS=(tests/vcan)
VM_TIMEOUT="${VCAN_VM_TIMEOUT:-780}"
VM_DIR="${VCAN_VM_DIR:-$ROOT/.vm}"
PREPARE="${VCAN_PREPARE:-$ROOT/scripts/vcan/prepare.sh}"
RES="$VM_DIR/results"
EXPECTED="$VM_DIR/expected-tests.txt"
START=$(date +%s)

say() { printf 'vcan: %s\n' "$*"; }

case "$(printf '%s' "${CI:-}" | tr '[:upper:]' '[:lower:]')" in
  true | 1 | yes) REQUIRED="CI=${CI}" ;;
  *) REQUIRED="" ;;
esac
[ "${VCAN_REQUIRED:-0}" = 1 ] && REQUIRED="VCAN_REQUIRED=1"

fail() {
  say "error: $*"
  exit 1
}

# The VM (or vcan) is unavailable: a failure where the stage is required, else every test reported skipped.
unavailable() {
  local reason="$1"
  shift
  if [ -n "$REQUIRED" ]; then
    fail "VM unavailable, and $REQUIRED requires the vcan tests to run: $reason"
  fi
  say "VM unavailable: $reason"
  say "running the vcan tests on the host so that each one is reported as skipped (CI=true would fail here)"
  ACROBOT_VCAN_UNAVAILABLE="$reason" "$PY" -m pytest -m vcan -p no:cacheprovider -q -rs "${TESTS[@]}" "$@"
  exit $?
}

# pytest's status, then the junit check: every test collected on the host must have passed.
verdict() {
  local rc="$1" allow=()
  [ -n "$REQUIRED" ] || allow=(--allow-skips)
  "$PY" "$ROOT/scripts/vcan/check_junit.py" --expected "$EXPECTED" "${allow[@]}" "$RES/junit.xml"
  local jrc=$?
  if [ "$rc" != 0 ]; then
    fail "pytest exited $rc"
  fi
  [ "$jrc" = 0 ] || exit 1
  exit 0
}

rm -rf "$RES"
mkdir -p "$RES" || exit 2
# What must pass, from the host's own collection (so it follows the tests as they are added).
if ! timeout 600 "$PY" -m pytest -m vcan --collect-only -q -p no:cacheprovider "${TESTS[@]}" "$@" \
  >"$EXPECTED" 2>"$RES/collect.err"; then
  cat "$EXPECTED" "$RES/collect.err" | tail -n 20 | sed 's/^/vcan: collect: /'
  fail "collecting the vcan tests on the host failed (pytest -m vcan --collect-only ${TESTS[*]} $*)"
fi
say "collected $(grep -c '::' "$EXPECTED") vcan tests on the host"

native_vcan() {
  modprobe vcan 2>/dev/null || true
  local probe="vcanprobe$$"
  if ip link add dev "$probe" type vcan 2>/dev/null; then
    ip link del dev "$probe" 2>/dev/null
    return 0
  fi
  return 1
}

if [ "${VCAN_FORCE_VM:-0}" != 1 ] && native_vcan; then
  say "this kernel has vcan: running natively"
  "$PY" -m pytest -m vcan -p no:cacheprovider --junitxml="$RES/junit.xml" "${TESTS[@]}" "$@"
  verdict $?
fi

say "no vcan on this kernel ($(uname -r)): using a qemu VM with Debian's kernel"
t_prep=$(date +%s)
if ! VCAN_VM_DIR="$VM_DIR" "$PREPARE"; then
  unavailable "$(basename "$PREPARE") failed (see the 'prepare:' line above)" "$@"
fi
say "prepare took $(($(date +%s) - t_prep)) s"
[ -f "$VM_DIR/vm.env" ] || unavailable "$(basename "$PREPARE") succeeded but wrote no $VM_DIR/vm.env" "$@"
# shellcheck disable=SC1091
. "$VM_DIR/vm.env"

# The work tree as it is now, with compiled bytecode, as a second disk.
STAGE="$VM_DIR/repo.stage"
rm -rf "$STAGE" "$VM_DIR/repo.img"
mkdir -p "$STAGE"
tar -C "$ROOT" -cf - --exclude=./.git --exclude=./.venv --exclude=./.vm --exclude=./logs --exclude='./.*_cache' \
  --exclude='./bench/out' . | tar -C "$STAGE" -xf -
mkdir -p "$STAGE/.venv" "$STAGE/.vm" "$STAGE/logs"
"$PY" -m compileall -q -j 0 -s "$STAGE" -p "$ROOT" "$STAGE" >/dev/null 2>&1 || true
if ! mksquashfs "$STAGE" "$VM_DIR/repo.img" -comp lz4 -no-progress -quiet -no-xattrs >/dev/null; then
  unavailable "mksquashfs of the work tree failed" "$@"
fi
rm -rf "$STAGE"

# guest.sh reads these; the kernel command line is too short to carry them.
{
  printf 'ROOT=%q\nPY_BASE=%q\nPY_VER=%q\n' "$ROOT" "$PY_BASE" "$PY_VER"
  printf 'PYTEST_ARGS=%q\n' "${TESTS[*]} $*"
  printf 'GUEST_CMD=%q\n' "${VCAN_GUEST_CMD:-}"
} >"$RES/guest.env"

say "booting $KVER under qemu TCG (timeout ${VM_TIMEOUT} s)"
t_vm=$(date +%s)
PATH="$VM_TOOLS_BIN:$PATH" timeout --kill-after=10 "$VM_TIMEOUT" "$VNG" --run "$VMLINUZ" --disable-kvm --verbose \
  --memory 2G --cpus 2 --rwdir "$RES" \
  --qemu-opts="-drive if=none,id=acrobotenv,file=$ENV_IMG,format=raw,readonly=on -device virtio-blk-pci,drive=acrobotenv,serial=acrobotenv" \
  --qemu-opts="-drive if=none,id=acrobotrepo,file=$VM_DIR/repo.img,format=raw,readonly=on -device virtio-blk-pci,drive=acrobotrepo,serial=acrobotrepo" \
  --exec "/bin/sh $ROOT/scripts/vcan/guest.sh $RES" </dev/null >"$RES/console.log" 2>&1
vm_rc=$?
say "VM ran $(($(date +%s) - t_vm)) s (vng exit $vm_rc); console log: $RES/console.log"
[ -f "$RES/timings" ] && say "guest timings: $(tr '\n' ' ' <"$RES/timings")"

if [ ! -f "$RES/booted" ]; then
  tail -n 20 "$RES/console.log" | sed 's/^/vcan: console: /'
  if [ "$vm_rc" = 124 ] || [ "$vm_rc" = 137 ]; then
    unavailable "the VM did not reach its init script within ${VM_TIMEOUT} s" "$@"
  fi
  unavailable "the VM did not boot (vng exit $vm_rc)" "$@"
fi
if [ -f "$RES/guest_error" ]; then
  fail "the VM booted but its environment is broken: $(head -n 1 "$RES/guest_error")"
fi
if [ -f "$RES/infra_error" ]; then
  unavailable "VM environment setup failed: $(head -n 1 "$RES/infra_error")" "$@"
fi
[ -f "$RES/pytest.log" ] && cat "$RES/pytest.log"
if [ ! -f "$RES/rc" ]; then
  tail -n 30 "$RES/console.log" | sed 's/^/vcan: console: /'
  fail "the VM booted but pytest did not finish (vng exit $vm_rc, timeout ${VM_TIMEOUT} s)"
fi
rc="$(head -n 1 "$RES/rc")"
say "pytest in the VM exited $rc; junit: $RES/junit.xml; stage took $(($(date +%s) - START)) s"
if [ -n "${VCAN_GUEST_CMD:-}" ] && [ -z "$REQUIRED" ]; then
  exit "$rc" # diagnostics: no tests ran, so there is no junit.xml to check
fi
verdict "$rc"
