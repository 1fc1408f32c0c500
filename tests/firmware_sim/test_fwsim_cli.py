"""``firmware-sim`` command line: help, one-line errors, a real process run and clean shutdown."""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from acrobot_hil import __version__, exit_codes
from acrobot_hil.config import load_config
from acrobot_hil.config.defaults import packaged_default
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
        (["--duration", "-1"], "--duration"),
        (["--duration", "abc"], "'abc' is not a number"),
        (["--duration", "nan"], "'nan' is not a finite number"),
        (["--drop-fraction", "inf"], "'inf' is not a finite number"),
        (["--seed", "1.5"], "'1.5' is not an integer"),
        (["--bogus"], "unrecognized arguments: --bogus"),
        (["--clock", "sundial"], "invalid choice: 'sundial'"),
    ],
)
def test_bad_input_is_one_line_error(argv: list[str], needle: str, capsys: pytest.CaptureFixture[str]) -> None:
    try:
        code = main(argv)
    except SystemExit as exit_:  # argparse's own checks (types, choices) exit from parse_args
        code = exit_.code
    assert code == exit_codes.USAGE == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and needle in err[0], err


@pytest.mark.parametrize(
    ("interface", "needle"), [("udp_multicast", "not allowed"), ("no-such-python-can-interface", "cannot open")]
)
def test_an_interface_that_will_not_open_exits_3(
    interface: str, needle: str, capsys: pytest.CaptureFixture[str]
) -> None:
    # The same code as `acrobot-hil run` (tests/cli/test_exit_codes.py runs both programs).
    assert main(["--interface", interface, "--iface", "x0"]) == exit_codes.BOOT == 3
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("error: ") and needle in err[-1]
    assert all(line.startswith(("config: ", "error: ")) for line in err), err


def test_version(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exit_:
        main(["--version"])
    assert exit_.value.code == 0
    assert capsys.readouterr().out.strip() == f"firmware-sim {__version__}"


def test_help_prints_the_exit_code_table(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        main(["--help"])
    out = capsys.readouterr().out
    for code, meaning in exit_codes.TABLE:
        assert f"{code:>3}  {meaning}" in out


def test_default_config_is_looked_up_like_acrobot_hil(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.chdir(tmp_path)  # no configs/paper.yaml here: the packaged copy
    assert resolve_config(build_parser().parse_args([])) == load_config(packaged_default())
    (tmp_path / "configs").mkdir()
    (tmp_path / "configs" / "paper.yaml").write_text("bus:\n  drive_node_id: 9\n")
    assert resolve_config(build_parser().parse_args([])).bus.drive_node_id == 9
    assert main(["--interface", "no-such-python-can-interface"]) == exit_codes.BOOT
    err = capsys.readouterr().err.splitlines()
    assert err[0] == "config: configs/paper.yaml (default: found in this folder)"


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
        config_line = proc.stderr.readline()
        assert config_line.startswith("config: ")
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
