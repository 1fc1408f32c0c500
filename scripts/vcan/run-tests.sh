#!/usr/bin/env bash
# The vcan stage: run the `-m vcan` tests over a real SocketCAN vcan interface.
#
#   scripts/vcan/run-tests.sh [extra pytest args]
#
# - Where this kernel can create a vcan interface (lab PC, most CI runners):
#   runs `pytest -m vcan tests/vcan` directly.
# - Otherwise: prepares (scripts/vcan/prepare.sh) and boots Debian's kernel in
#   qemu (TCG) through virtme-ng, runs the same tests inside, copies the log and
#   junit.xml back to .vm/results/ and exits with pytest's status.
# - If the VM cannot be prepared or booted, the same tests are run on the host
#   with ACROBOT_VCAN_UNAVAILABLE=<reason>, so every one is reported SKIPPED with
#   that reason (never passed, and not a failure: the code was not tested).
#   A VM that booted but whose tests failed, hung or timed out fails the stage.
#
# Environment: VCAN_VM_TIMEOUT (s, default 780) bounds the VM run;
#              VCAN_FORCE_VM=1 uses the VM even where vcan works natively;
#              VCAN_GUEST_CMD='...' runs that shell command in the prepared VM instead of pytest (diagnostics).
set -uo pipefail

ROOT="$(cd "$(dirname "$0")/../.." && pwd)"
cd "$ROOT" || exit 2
PY="$ROOT/.venv/bin/python"
TESTS=(tests/vcan)
VM_TIMEOUT="${VCAN_VM_TIMEOUT:-780}"
START=$(date +%s)

say() { printf 'vcan: %s\n' "$*"; }

skip_all() {
  local reason="$1"
  shift
  say "VM unavailable: $reason"
  say "running the vcan tests on the host so that each one is reported as skipped"
  ACROBOT_VCAN_UNAVAILABLE="$reason" "$PY" -m pytest -m vcan -p no:cacheprovider -q -rs "${TESTS[@]}" "$@"
  exit $?
}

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
  "$PY" -m pytest -m vcan "${TESTS[@]}" "$@"
  exit $?
fi

say "no vcan on this kernel ($(uname -r)): using a qemu VM with Debian's kernel"
t_prep=$(date +%s)
if ! "$ROOT/scripts/vcan/prepare.sh"; then
  skip_all "scripts/vcan/prepare.sh failed (see the 'prepare:' line above)" "$@"
fi
say "prepare took $(($(date +%s) - t_prep)) s"
# shellcheck disable=SC1091
. "$ROOT/.vm/vm.env"

# The work tree as it is now, with compiled bytecode, as a second disk.
RES="$ROOT/.vm/results"
rm -rf "$RES" "$ROOT/.vm/repo.stage" "$ROOT/.vm/repo.img"
mkdir -p "$RES" "$ROOT/.vm/repo.stage"
tar -C "$ROOT" -cf - --exclude=./.git --exclude=./.venv --exclude=./.vm --exclude=./logs --exclude='./.*_cache' \
  --exclude='./bench/out' . | tar -C "$ROOT/.vm/repo.stage" -xf -
mkdir -p "$ROOT/.vm/repo.stage/.venv" "$ROOT/.vm/repo.stage/.vm" "$ROOT/.vm/repo.stage/logs"
"$PY" -m compileall -q -j 0 -s "$ROOT/.vm/repo.stage" -p "$ROOT" "$ROOT/.vm/repo.stage" >/dev/null 2>&1 || true
if ! mksquashfs "$ROOT/.vm/repo.stage" "$ROOT/.vm/repo.img" -comp lz4 -no-progress -quiet -no-xattrs >/dev/null; then
  skip_all "mksquashfs of the work tree failed" "$@"
fi
rm -rf "$ROOT/.vm/repo.stage"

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
  --qemu-opts="-drive if=none,id=acrobotrepo,file=$ROOT/.vm/repo.img,format=raw,readonly=on -device virtio-blk-pci,drive=acrobotrepo,serial=acrobotrepo" \
  --exec "/bin/sh $ROOT/scripts/vcan/guest.sh $RES" </dev/null >"$RES/console.log" 2>&1
vm_rc=$?
say "VM ran $(($(date +%s) - t_vm)) s (vng exit $vm_rc); console log: .vm/results/console.log"
[ -f "$RES/timings" ] && say "guest timings: $(tr '\n' ' ' <"$RES/timings")"

if [ ! -f "$RES/booted" ]; then
  tail -n 20 "$RES/console.log" | sed 's/^/vcan: console: /'
  if [ "$vm_rc" = 124 ] || [ "$vm_rc" = 137 ]; then
    skip_all "the VM did not reach its init script within ${VM_TIMEOUT} s" "$@"
  fi
  skip_all "the VM did not boot (vng exit $vm_rc)" "$@"
fi
if [ -f "$RES/infra_error" ]; then
  skip_all "VM environment setup failed: $(cat "$RES/infra_error")" "$@"
fi
[ -f "$RES/pytest.log" ] && cat "$RES/pytest.log"
if [ ! -f "$RES/rc" ]; then
  tail -n 30 "$RES/console.log" | sed 's/^/vcan: console: /'
  say "FAILED: the VM booted but pytest did not finish (vng exit $vm_rc, timeout ${VM_TIMEOUT} s)"
  exit 1
fi
rc="$(cat "$RES/rc")"
say "pytest in the VM exited $rc; junit: .vm/results/junit.xml; stage took $(($(date +%s) - START)) s"
exit "$rc"
