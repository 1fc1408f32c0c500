"""scripts/vcan/run-tests.sh: which outcomes fail the vcan stage, without booting a VM.

The real script runs against fakes of what it cannot get here: a preparation step
(``VCAN_PREPARE``) that fails or that describes a fake VM, whose ``vng`` writes the results
files a guest would (``booted``, ``guest_error``, ``rc``, ``junit.xml``), and an ``ip`` that
reports a native vcan. The host's real collection of tests/vcan decides what must pass.
Everything lives under ``VCAN_VM_DIR`` in the test's tmp dir, never in the checkout's ``.vm``.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
STAGE = REPO / "scripts" / "vcan" / "run-tests.sh"
sys.path.insert(0, str(REPO / "scripts" / "vcan"))
import check_junit  # noqa: E402  (a script, not a package: imported from its folder)

pytestmark = pytest.mark.slow  # each run collects tests/vcan; the VM cases also stage the work tree

FAILING_PREPARE = """#!/bin/sh
echo "prepare: apt-get update failed" >&2
exit 1
"""

# A fake virtme-ng: finds --rwdir (the results dir) and plays the guest for FAKE_VM.
FAKE_VNG = """#!{python}
import os, sys
from pathlib import Path
sys.path.insert(0, {scripts!r})
import check_junit

args = sys.argv[1:]
res = Path(args[args.index("--rwdir") + 1])
scenario = os.environ["FAKE_VM"]
if scenario == "hang":  # what `timeout` reports for a VM that never reached its init script
    sys.exit(124)
(res / "booted").write_text("booted\\n")
if scenario == "no-import-can":
    err = "python cannot import can in the VM: ModuleNotFoundError: No module named 'can'"
    (res / "guest_error").write_text(err + "\\n")
    sys.exit(0)
ids = check_junit.parse_collected((res.parent / "expected-tests.txt").read_text())
cases = []
for i, nodeid in enumerate(ids):
    cls, name = check_junit.junit_key(nodeid)
    body = '<skipped message="vcan unavailable"/>' if scenario == "one-skipped" and i == 0 else ""
    cases.append(f'<testcase classname="{{cls}}" name="{{name}}">{{body}}</testcase>')
(res / "junit.xml").write_text(f"<testsuites><testsuite>{{''.join(cases)}}</testsuite></testsuites>")
(res / "pytest.log").write_text(f"{{len(ids)}} passed\\n")
(res / "rc").write_text("0\\n")
"""

FAKE_IP = """#!/bin/sh
# A native vcan for run-tests.sh's probe only; the tests' own `ip link add` fails, as without root.
case "$*" in
  *vcanprobe*) exit 0 ;;
esac
echo "fake ip: RTNETLINK answers: Operation not permitted" >&2
exit 2
"""


def _exe(path: Path, text: str) -> Path:
    path.write_text(text)
    path.chmod(0o755)
    return path


def _env(tmp_path: Path, **extra: str) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in ("CI", "VCAN_REQUIRED", "VCAN_FORCE_VM", "VCAN_GUEST_CMD")}
    env.update(VCAN_VM_DIR=str(tmp_path / "vm"), PYTHONDONTWRITEBYTECODE="1")
    env.update(extra)
    return env


def _stage(env: dict[str, str]) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        ["bash", str(STAGE)], cwd=REPO, env=env, capture_output=True, text=True, timeout=420, check=False
    )


def _fake_vm(tmp_path: Path, scenario: str, **extra: str) -> dict[str, str]:
    """Environment for a run whose preparation succeeds and whose VM is FAKE_VNG playing ``scenario``."""
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    vng = _exe(bin_dir / "vng", FAKE_VNG.format(python=sys.executable, scripts=str(REPO / "scripts" / "vcan")))
    _exe(bin_dir / "mksquashfs", "#!/bin/sh\nexit 0\n")  # the work-tree image is never read here
    vm_env = f"VNG={vng}\nVM_TOOLS_BIN={bin_dir}\nVMLINUZ=/nonexistent\nKVER=fake\nENV_IMG=/nonexistent\n"
    vm_env += "PY_BASE=/nonexistent\nPY_VER=python3\n"
    prepare = _exe(tmp_path / "prepare.sh", f'#!/bin/sh\ncat >"$VCAN_VM_DIR/vm.env" <<EOF\n{vm_env}EOF\n')
    return _env(
        tmp_path,
        VCAN_PREPARE=str(prepare),
        VCAN_FORCE_VM="1",
        FAKE_VM=scenario,
        PATH=f"{bin_dir}:{os.environ['PATH']}",
        **extra,
    )


def _last(out: subprocess.CompletedProcess[str]) -> str:
    lines = out.stdout.strip().splitlines()
    return lines[-1] if lines else ""


@pytest.fixture(scope="module")
def n_vcan() -> int:
    """How many vcan tests the host collects (what the stage must see pass)."""
    collected = subprocess.run(
        [sys.executable, "-m", "pytest", "-m", "vcan", "--collect-only", "-q", "-p", "no:cacheprovider", "tests/vcan"],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    n = len(check_junit.parse_collected(collected.stdout))
    assert n > 0, collected.stdout + collected.stderr
    return n


@pytest.mark.parametrize("required", [{"CI": "true"}, {"VCAN_REQUIRED": "1"}])
def test_required_a_failed_prepare_fails_the_stage_with_the_reason(tmp_path: Path, required: dict[str, str]) -> None:
    prepare = _exe(tmp_path / "prepare.sh", FAILING_PREPARE)
    out = _stage(_env(tmp_path, VCAN_PREPARE=str(prepare), VCAN_FORCE_VM="1", **required))
    assert out.returncode == 1, out.stdout + out.stderr
    ((name, value),) = required.items()
    assert _last(out) == (
        f"vcan: error: VM unavailable, and {name}={value} requires the vcan tests to run: "
        "prepare.sh failed (see the 'prepare:' line above)"
    )
    assert "prepare: apt-get update failed" in out.stderr
    assert "skipped" not in out.stdout  # the tests were not run as skips


def test_on_a_laptop_a_failed_prepare_reports_every_test_skipped(tmp_path: Path, n_vcan: int) -> None:
    prepare = _exe(tmp_path / "prepare.sh", FAILING_PREPARE)
    # CI=false is a laptop too (the native laptop case below runs with CI unset).
    out = _stage(_env(tmp_path, VCAN_PREPARE=str(prepare), VCAN_FORCE_VM="1", CI="false"))
    assert out.returncode == 0, out.stdout + out.stderr
    assert "vcan: VM unavailable: prepare.sh failed" in out.stdout
    assert f"{n_vcan} skipped" in _last(out) and "passed" not in _last(out)


def test_required_a_vm_that_never_boots_fails(tmp_path: Path) -> None:
    out = _stage(_fake_vm(tmp_path, "hang", CI="true", VCAN_VM_TIMEOUT="5"))
    assert out.returncode == 1, out.stdout + out.stderr
    assert _last(out) == (
        "vcan: error: VM unavailable, and CI=true requires the vcan tests to run: "
        "the VM did not reach its init script within 5 s"
    )


def test_a_vm_that_cannot_import_can_fails_even_on_a_laptop(tmp_path: Path) -> None:
    out = _stage(_fake_vm(tmp_path, "no-import-can"))
    assert out.returncode == 1, out.stdout + out.stderr
    assert _last(out) == (
        "vcan: error: the VM booted but its environment is broken: "
        "python cannot import can in the VM: ModuleNotFoundError: No module named 'can'"
    )


def test_required_every_collected_test_passed_in_the_vm_passes(tmp_path: Path, n_vcan: int) -> None:
    out = _stage(_fake_vm(tmp_path, "all-passed", CI="true"))
    assert out.returncode == 0, out.stdout + out.stderr
    n = n_vcan
    assert f"vcan: collected {n} vcan tests on the host" in out.stdout
    assert _last(out) == f"vcan: junit: {n} of {n} expected vcan tests passed"


def test_required_one_skipped_test_in_the_vm_fails(tmp_path: Path, n_vcan: int) -> None:
    out = _stage(_fake_vm(tmp_path, "one-skipped", CI="true"))
    assert out.returncode == 1, out.stdout + out.stderr
    n = n_vcan
    assert _last(out).startswith(f"vcan: error: junit: {n - 1} of {n} expected vcan tests passed (skipped: tests/vcan/")


@pytest.mark.parametrize(("ci", "rc"), [("true", 1), (None, 0)])
def test_native_vcan_counts_skips_as_not_run_when_required(
    tmp_path: Path, ci: str | None, rc: int, n_vcan: int
) -> None:
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    _exe(bin_dir / "ip", FAKE_IP)
    _exe(bin_dir / "modprobe", "#!/bin/sh\nexit 0\n")
    env = _env(tmp_path, PATH=f"{bin_dir}:{os.environ['PATH']}")
    if ci is not None:
        env["CI"] = ci
    out = _stage(env)
    assert out.returncode == rc, out.stdout + out.stderr
    assert "vcan: this kernel has vcan: running natively" in out.stdout
    n = n_vcan
    if rc:
        assert _last(out).startswith(f"vcan: error: junit: 0 of {n} expected vcan tests passed (skipped: ")
    else:
        assert _last(out) == f"vcan: junit: 0 of {n} expected vcan tests passed, {n} skipped"
