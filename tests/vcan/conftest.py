"""Fixtures for the `-m vcan` suite: a real SocketCAN vcan interface, or a skip with the reason.

Run it with `scripts/vcan/run-tests.sh` (native where vcan exists, else inside the CI VM) or
natively on a lab machine with `.venv/bin/pytest -m vcan tests/vcan` (see docs/vcan-ci.md).
"""

from __future__ import annotations

import itertools
import os
import shutil
import subprocess
from collections.abc import Iterator

import pytest

# Set by scripts/vcan/run-tests.sh when the VM could not be prepared or booted:
# every vcan test is then reported skipped with this reason, never passed.
UNAVAILABLE_ENV = "ACROBOT_VCAN_UNAVAILABLE"
# Set by scripts/vcan/guest.sh inside the VM, where vcan must work: failing to get one is a failure there.
IN_VM_ENV = "ACROBOT_VCAN_IN_VM"
# A lab machine without root can name an interface it brought up itself (default: an existing vcan0).
IFACE_ENV = "ACROBOT_VCAN_IFACE"

_names = itertools.count()


def _ip(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(["ip", *args], capture_output=True, text=True, timeout=10, check=False)


def _is_up_vcan(name: str) -> bool:
    res = _ip("-details", "link", "show", "dev", name)
    return res.returncode == 0 and " vcan " in res.stdout.replace("\n", " ") and "UP" in res.stdout


def _unavailable(reason: str) -> None:
    if os.environ.get(IN_VM_ENV):
        pytest.fail(f"vcan must work inside the CI VM but does not: {reason}")
    pytest.skip(f"vcan unavailable: {reason}")


@pytest.fixture
def vcan_channel() -> Iterator[str]:
    """The name of an UP vcan interface used by this test alone where we can create one.

    A fresh interface per test keeps a killed process's frames out of the next test's capture.
    """
    reason = os.environ.get(UNAVAILABLE_ENV)
    if reason:
        pytest.skip(f"vcan unavailable: {reason}")
    if shutil.which("ip") is None:
        _unavailable("no `ip` command (iproute2)")
    # Interface names are at most 15 bytes.
    name = f"vcanh{os.getpid() % 100000}x{next(_names)}"[:15]
    subprocess.run(["modprobe", "vcan"], capture_output=True, timeout=30, check=False)
    add = _ip("link", "add", "dev", name, "type", "vcan")
    if add.returncode == 0:
        try:
            up = _ip("link", "set", "up", "dev", name)
            if up.returncode != 0:
                _unavailable(f"ip link set up {name}: {up.stderr.strip()}")
            yield name
        finally:
            _ip("link", "del", "dev", name)
        return
    shared = os.environ.get(IFACE_ENV, "vcan0")
    if _is_up_vcan(shared):
        yield shared
        return
    _unavailable(
        f"`ip link add dev {name} type vcan` failed ({add.stderr.strip() or add.returncode}) and no UP vcan "
        f"interface {shared!r} exists (sudo modprobe vcan; sudo ip link add dev vcan0 type vcan; "
        "sudo ip link set up vcan0)"
    )
