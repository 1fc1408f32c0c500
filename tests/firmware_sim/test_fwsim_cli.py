"""``firmware-sim`` command line: help, one-line errors, a real process run and clean shutdown."""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from firmware_sim.cli import build_parser, main, resolve_config


def test_help_documents_every_fault_option(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exit_:
        main(["--help"])
    assert exit_.value.code == 0
    out = capsys.readouterr().out
    for opt in ("--drop-fraction", "--corrupt-fraction", "--delay-ms", "--stop-sync-after", "--encoder-glitch-at",
                "--overcurrent-at", "--heartbeat-loss-at", "--seed", "--clock", "--iface", "--interface"):  # fmt: skip
        assert opt in out


def test_overrides_reach_the_config() -> None:
    args = build_parser().parse_args(
        [
            "--interface",
            "virtual",
            "--iface",
            "x0",
            "--clock",
            "wall",
            "--drop-fraction",
            "0.01",
            "--seed",
            "3",
            "--overcurrent-at",
            "2.0",
            "--stop-sync-after",
            "500",
        ]
    )
    cfg = resolve_config(args)
    assert (cfg.bus.interface, cfg.bus.channel, cfg.emulator.clock) == ("virtual", "x0", "wall")
    f = cfg.emulator.faults
    assert (f.drop_fraction, f.seed, f.overcurrent_at, f.stop_sync_after) == (0.01, 3, 2.0, 500)


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["--config", "/nonexistent/x.yaml"], "no such file"),
        (["--drop-fraction", "1.5"], "drop_fraction"),
        (["--interface", "udp_multicast"], "not allowed"),
        (["--duration", "-1"], "--duration"),
    ],
)
def test_bad_input_is_one_line_error(argv: list[str], needle: str, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and needle in err[0]


def test_bad_eds_is_one_line_error(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    cfg = tmp_path / "c.yaml"
    cfg.write_text(f"bus:\n  drive_eds: {tmp_path / 'missing.eds'}\n")
    assert main(["--config", str(cfg), "--interface", "virtual", "--iface", "cli-eds"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("error: ") and "missing.eds" in err[-1]


def test_runs_as_a_process_and_stops_on_sigterm() -> None:
    exe = Path(sys.executable).with_name("firmware-sim")
    proc = subprocess.Popen(
        [str(exe), "--interface", "virtual", "--iface", "cli-proc"],
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert proc.stderr is not None
        banner = proc.stderr.readline()  # printed once the emulator is up
        assert "firmware-sim: drive node 2, encoder node 3 on virtual:cli-proc" in banner
        time.sleep(0.2)
        proc.send_signal(signal.SIGTERM)
        rc = proc.wait(timeout=20)
        rest = proc.stderr.read()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=5)
    assert rc == 0
    assert '"emulator"' in rest and "Traceback" not in rest
