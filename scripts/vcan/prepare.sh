#!/usr/bin/env bash
# Prepare everything the vcan CI VM needs, caching it under .vm/ (git-ignored; VCAN_VM_DIR overrides).
# Idempotent: a second run only re-checks and reuses the caches.
#
#   scripts/vcan/prepare.sh            # from the repo root (or anywhere)
#
# What it prepares, and why:
#   - qemu + busybox + kmod + squashfs-tools (apt): the VM itself, virtme-ng's
#     initramfs, depmod for the extracted kernel, and the environment image.
#   - .vm/tools: a separate venv with virtme-ng (PyPI), so the project venv
#     stays exactly what pyproject.toml says.
#   - .vm/kernel/<version>: Debian's current kernel package, resolved through the
#     linux-image-amd64 meta-package (exact versions vanish from the archive),
#     unpacked with dpkg -x and depmod'ed. The host kernel has no SocketCAN;
#     this one has vcan/can-raw as modules. virtme-ng finds the modules itself
#     because they sit at <root>/lib/modules/<ver> next to <root>/boot/vmlinuz-<ver>.
#   - .vm/env.img: a squashfs of the Python install (sys.base_prefix, trimmed)
#     and the project .venv, with every .pyc precompiled. The guest mounts it
#     over the same paths, so imports read a block device instead of the 9p
#     host share (the 9p share costs ~10 s per `import can` under TCG).
#     Rebuilt only when the interpreter or the installed distributions change.
#
# On success the last line written to .vm/vm.env describes the VM (sourced by run-tests.sh).
# Exit status: 0 ready; non-zero with a one-line "prepare: ..." reason on stderr.
set -euo pipefail

ROOT="$(cd "$(dirname "$0")/../.." && pwd)"
VM="${VCAN_VM_DIR:-$ROOT/.vm}" # run-tests.sh passes its VCAN_VM_DIR
VENV="$ROOT/.venv"
VIRTME_NG_SPEC="virtme-ng==1.42"
mkdir -p "$VM"

log() { printf 'prepare: %s\n' "$*" >&2; }
die() { printf 'prepare: %s\n' "$*" >&2; exit 1; }

[ -x "$VENV/bin/python" ] || die "no project venv at $VENV (run ./dev test once, or python3 -m venv .venv && .venv/bin/pip install -e .[test])"

# --- 1. system packages -------------------------------------------------------
need_pkgs=()
command -v qemu-system-x86_64 >/dev/null || need_pkgs+=(qemu-system-x86)
[ -x /bin/busybox ] || command -v busybox >/dev/null || need_pkgs+=(busybox-static)
command -v depmod >/dev/null || need_pkgs+=(kmod)
command -v mksquashfs >/dev/null || need_pkgs+=(squashfs-tools)
command -v ip >/dev/null || need_pkgs+=(iproute2)
command -v file >/dev/null || need_pkgs+=(file)
APT_UPDATED=0
apt_update() {
  if [ "$APT_UPDATED" = 0 ]; then
    log "apt-get update"
    apt-get update -qq >/dev/null || die "apt-get update failed"
    APT_UPDATED=1
  fi
}
if [ "${#need_pkgs[@]}" -gt 0 ]; then
  command -v apt-get >/dev/null || die "missing ${need_pkgs[*]} and no apt-get to install them"
  apt_update
  log "apt-get install ${need_pkgs[*]}"
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "${need_pkgs[@]}" >/dev/null \
    || die "apt-get install ${need_pkgs[*]} failed"
fi

# --- 2. virtme-ng in its own venv ---------------------------------------------
TOOLS="$VM/tools"
if [ ! -x "$TOOLS/bin/vng" ] || [ "$(cat "$TOOLS/.spec" 2>/dev/null)" != "$VIRTME_NG_SPEC" ]; then
  log "installing $VIRTME_NG_SPEC into $TOOLS"
  rm -rf "$TOOLS"
  python3 -m venv "$TOOLS" || die "python3 -m venv $TOOLS failed"
  "$TOOLS/bin/pip" install --quiet --disable-pip-version-check "$VIRTME_NG_SPEC" 2>/dev/null \
    || die "pip install $VIRTME_NG_SPEC failed"
  echo "$VIRTME_NG_SPEC" >"$TOOLS/.spec"
fi

# --- 3. Debian's current kernel -----------------------------------------------
resolve_kernel_pkg() {
  # linux-image-amd64 depends on exactly one linux-image-<abi>-amd64 package.
  apt-cache depends linux-image-amd64 2>/dev/null \
    | sed -n 's/^ *Depends: *\(linux-image-[0-9][^ ]*-amd64\)\( .*\)\?$/\1/p' | head -n1
}
KPKG="$(resolve_kernel_pkg || true)"
if [ -z "$KPKG" ]; then
  apt_update
  KPKG="$(resolve_kernel_pkg || true)"
fi
[ -n "$KPKG" ] || die "cannot resolve linux-image-amd64 to a kernel package (apt-cache depends found nothing)"
KVER="${KPKG#linux-image-}"
KROOT="$VM/kernel/$KVER"
VMLINUZ="$KROOT/boot/vmlinuz-$KVER"
if [ ! -f "$KROOT/.ok" ]; then
  DEBS="$VM/deb"
  mkdir -p "$DEBS"
  rm -f "$DEBS"/*.deb
  log "downloading $KPKG"
  # An archive that dropped this exact version answers 404 until the lists are fresh.
  if ! (cd "$DEBS" && apt-get download -qq "$KPKG" >/dev/null 2>&1); then
    apt_update
    KPKG="$(resolve_kernel_pkg)"
    KVER="${KPKG#linux-image-}"
    KROOT="$VM/kernel/$KVER"
    VMLINUZ="$KROOT/boot/vmlinuz-$KVER"
    (cd "$DEBS" && apt-get download -qq "$KPKG" >/dev/null 2>&1) || die "apt-get download $KPKG failed"
  fi
  deb="$(find "$DEBS" -maxdepth 1 -name "${KPKG}_*.deb" | head -n1)"
  log "unpacking $(basename "$deb")"
  rm -rf "$KROOT"
  mkdir -p "$KROOT"
  dpkg -x "$deb" "$KROOT" || die "dpkg -x $deb failed"
  # Debian runs depmod in postinst, which dpkg -x skips.
  depmod -a -b "$KROOT" "$KVER" || die "depmod for $KVER failed"
  [ -f "$VMLINUZ" ] || die "$deb has no /boot/vmlinuz-$KVER"
  find "$KROOT/lib/modules/$KVER" -name 'vcan.ko*' | grep -q . || die "$KPKG ships no vcan module"
  rm -f "$deb"
  touch "$KROOT/.ok"
  # Older kernels are no longer what linux-image-amd64 points at.
  for old in "$VM"/kernel/*; do
    [ "$old" = "$KROOT" ] || rm -rf "$old"
  done
fi

# --- 4. the environment image -------------------------------------------------
BASE="$("$VENV/bin/python" -c 'import sys; print(sys.base_prefix)')"
PYVER="$("$VENV/bin/python" -c 'import sys; print("python%d.%d" % sys.version_info[:2])')"
SITE="$VENV/lib/$PYVER/site-packages"
# The image is valid while the interpreter, the set of installed distributions (name +
# version, from their dist-info directory names) and the top-level .pth/.py files (an
# editable install's finder, which `pip install -e .` rewrites) are unchanged.
KEY="$( { echo "$BASE $PYVER $VENV"; "$VENV/bin/python" --version; find "$SITE" -maxdepth 1 -name '*-info' | sort; \
  cat "$SITE"/*.pth "$SITE"/*.py 2>/dev/null || true; } | sha256sum | cut -c1-16)"
IMG="$VM/env.img"
if [ ! -f "$IMG" ] || [ "$(cat "$VM/env.key" 2>/dev/null)" != "$KEY" ]; then
  log "building $IMG (python $BASE + $VENV)"
  STAGE="$VM/env.stage"
  rm -rf "$STAGE" "$IMG" "$VM/env.key"
  mkdir -p "$STAGE/base" "$STAGE/venv"
  # The venv does not see the base site-packages (include-system-site-packages = false),
  # and nothing under test needs the interpreter's own test suite, IDLE or Tk.
  tar -C "$BASE" -cf - \
    --exclude="./lib/$PYVER/site-packages" --exclude="./lib/$PYVER/test" \
    --exclude="./lib/$PYVER/idlelib" --exclude="./lib/$PYVER/tkinter" --exclude="./lib/$PYVER/turtledemo" \
    --exclude="./lib/$PYVER/ensurepip" --exclude="./lib/$PYVER/config-*" --exclude='./lib/*.a' \
    --exclude='./share' --exclude='./include' . | tar -C "$STAGE/base" -xf -
  mkdir -p "$STAGE/base/lib/$PYVER/site-packages"
  tar -C "$VENV" -cf - . | tar -C "$STAGE/venv" -xf -
  # The 9p root is read-only in the guest: any .pyc missing here would be
  # recompiled on every import of every process.
  # -s/-p keep the real paths in the compiled code objects (tracebacks).
  "$VENV/bin/python" -m compileall -q -j 0 -s "$STAGE/base" -p "$BASE" "$STAGE/base/lib/$PYVER" >/dev/null 2>&1 || true
  "$VENV/bin/python" -m compileall -q -j 0 -s "$STAGE/venv" -p "$VENV" "$STAGE/venv/lib/$PYVER/site-packages" \
    >/dev/null 2>&1 || true
  mksquashfs "$STAGE" "$IMG" -comp lz4 -no-progress -quiet -no-xattrs -all-root >/dev/null \
    || die "mksquashfs failed"
  rm -rf "$STAGE"
  echo "$KEY" >"$VM/env.key"
fi

cat >"$VM/vm.env" <<EOF
VNG=$TOOLS/bin/vng
VM_TOOLS_BIN=$TOOLS/bin
VMLINUZ=$VMLINUZ
KVER=$KVER
ENV_IMG=$IMG
PY_BASE=$BASE
PY_VER=$PYVER
EOF
log "ready: kernel $KVER, env image $(du -h "$IMG" | cut -f1)"
