"""Helpers for the vcan end-to-end tests: child processes with bounded waits, configs, captures.

Every wait has a deadline, and every child is killed in ``Procs.close()`` (used in a ``finally``),
so a hung emulator or controller fails the test instead of hanging it. The deadlines are generous
because the CI VM emulates its CPU (qemu TCG): a Python start-up that takes 0.3 s on a host takes
10-30 s there.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import can
import yaml

from acrobot_hil.config.base import MAX_TIMEOUT

REPO = Path(__file__).resolve().parents[2]
BIN = Path(sys.executable).parent
PAPER_CONFIG = REPO / "configs" / "paper.yaml"
# In the VM everything is ~20-40x slower than on a host; on a host these deadlines are never reached.
SLOW = 1.0 if not os.environ.get("ACROBOT_VCAN_IN_VM") else 4.0
STARTUP_TIMEOUT = 40.0 * SLOW
# 250 Hz balances Fig. 3 as well as 1 kHz (checked on the built-in emulator) at a quarter of the
# frames, which matters on an emulated CPU; the bus, PDO and watchdog logic is the same at any rate.
RATE_HZ = 250.0


def console_script(name: str) -> str:
    """The venv's console script (what a lab user runs), not an in-process call."""
    path = BIN / name
    if not path.exists():
        raise FileNotFoundError(f"{path} missing: pip install -e . into this venv")
    return str(path)


def write_config(path: Path, overrides: dict[str, dict[str, object]]) -> Path:
    """configs/paper.yaml (Fig. 3 initial condition) with sections updated by ``overrides``."""
    data = yaml.safe_load(PAPER_CONFIG.read_text())
    for section, values in overrides.items():
        data.setdefault(section, {}).update(values)
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def relaxed_timing(
    heartbeat_ms: int = 10_000, sync_loss_s: float = 10.0, rpdo_cycles: int = 10
) -> dict[str, dict[str, object]]:
    """Wall-clock timeouts wide enough for an emulated CPU; the cycle-counted ones stay as configured.

    Lockstep pacing makes the control itself independent of wall time, but the boot, SDO, SYNC-loss
    and heartbeat watchdogs are wall clock; on a CPU emulated 30x slower, on a shared host, a process
    can stall for seconds (a 3 s SYNC-loss limit tripped mid-run in the VM).
    """
    return {
        "bus": {"heartbeat_consumer_ms": heartbeat_ms, "rpdo_timeout_cycles": rpdo_cycles, "cycle_rate": RATE_HZ},
        # 0.5 ms RK4 sub-steps (the paper's sims use 0.1 ms) keep the emulated CPU's work per cycle down.
        "emulator": {"clock": "lockstep", "lockstep_sync_timeout_s": sync_loss_s, "step": 0.0005},
        "runtime": {
            "pacing": "lockstep",
            # The config caps every wait (MAX_TIMEOUT); the VM boots the nodes well inside it.
            "boot_timeout": min(30.0 * SLOW, MAX_TIMEOUT),
            "sdo_timeout": 5.0 * SLOW,
            "state_timeout": 5.0 * SLOW,
            "lockstep_tpdo_wait": 5.0 * SLOW,
            "lockstep_tpdo_gap": 1.0 * SLOW,
            "stop_timeout": 5.0 * SLOW,
        },
    }


@dataclass
class Child:
    name: str
    proc: subprocess.Popen[bytes]
    out: Path

    def text(self) -> str:
        return self.out.read_text(errors="replace") if self.out.exists() else ""

    def wait_for(self, needle: str, timeout: float) -> None:
        """Wait until ``needle`` appears in the child's output; fail if it exits or the time runs out."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if needle in self.text():
                return
            if self.proc.poll() is not None:
                raise AssertionError(f"{self.name} exited {self.proc.returncode} before {needle!r}:\n{self.text()}")
            time.sleep(0.1)
        raise AssertionError(f"{self.name}: no {needle!r} within {timeout:.0f} s:\n{self.text()}")

    def wait(self, timeout: float) -> int:
        try:
            return self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            raise AssertionError(f"{self.name} still running after {timeout:.0f} s:\n{self.text()}") from None

    def interrupt(self, timeout: float) -> int:
        """SIGINT (a clean stop for the emulator and the logger), then wait for the exit."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
        return self.wait(timeout)


@dataclass
class Procs:
    workdir: Path
    children: list[Child] = field(default_factory=list)
    t0: float = field(default_factory=time.monotonic)

    def mark(self, what: str) -> None:
        """Append to timeline.txt in the work dir (copied out of the CI VM with the other files)."""
        with (self.workdir / "timeline.txt").open("a") as fh:
            fh.write(f"{time.monotonic() - self.t0:8.1f} s  {what}\n")

    def start(self, name: str, argv: Sequence[str]) -> Child:
        out = self.workdir / f"{name}.out"
        env = dict(os.environ, PYTHONUNBUFFERED="1", ACROBOT_HIL_DEBUG="")
        with out.open("wb") as fh:
            proc = subprocess.Popen(
                list(argv), stdout=fh, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, cwd=self.workdir, env=env
            )
        child = Child(name, proc, out)
        self.children.append(child)
        self.mark(f"started {name}")
        return child

    def close(self) -> None:
        for child in reversed(self.children):
            if child.proc.poll() is None:
                child.proc.send_signal(signal.SIGINT)
        for child in reversed(self.children):
            try:
                child.proc.wait(timeout=10.0 * SLOW)
            except subprocess.TimeoutExpired:
                child.proc.kill()
                child.proc.wait(timeout=10.0)


def start_capture(procs: Procs, channel: str, path: Path) -> Child:
    """python-can's own logger, writing the candump `.log` format: the independent record of the bus."""
    child = procs.start(
        "can.logger", [sys.executable, "-u", "-m", "can.logger", "-i", "socketcan", "-c", channel, "-f", str(path)]
    )
    return child


def read_capture(path: Path) -> list[can.Message]:
    return list(can.LogReader(str(path)))


def start_emulator(procs: Procs, channel: str, config: Path, *extra: str) -> Child:
    return procs.start(
        "firmware-sim",
        [
            console_script("firmware-sim"),
            "--interface",
            "socketcan",
            "--iface",
            channel,
            "--config",
            str(config),
            "--clock",
            "lockstep",
            *extra,
        ],
    )


EMULATOR_READY = "firmware-sim: drive node"
CAPTURE_READY = "Connected to"


def controller_argv(channel: str, config: Path, out: Path, duration: float, rate: float = RATE_HZ) -> list[str]:
    return [
        console_script("acrobot-hil"),
        "run",
        "--config",
        str(config),
        "--interface",
        "socketcan",
        "--iface",
        channel,
        "--pacing",
        "lockstep",
        "--duration",
        f"{duration:g}",
        "--rate",
        f"{rate:g}",
        "--out",
        str(out),
        "--no-realtime",
        "--no-status",
    ]
