"""One exit-code table for both programs: the same failure gives the same code in each."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from acrobot_hil import exit_codes
from acrobot_hil.runtime import service

BIN = Path(sys.executable).parent


def test_the_runtime_uses_the_table() -> None:
    # runtime/service.py keeps its own names for the codes; they must be the table's.
    assert (service.EXIT_OK, service.EXIT_EXCEPTION, service.EXIT_USAGE, service.EXIT_BOOT, service.EXIT_SAFETY) == (
        exit_codes.OK,
        exit_codes.FAILURE,
        exit_codes.USAGE,
        exit_codes.BOOT,
        exit_codes.SAFETY,
    )
    assert len({code for code, _ in exit_codes.TABLE}) == len(exit_codes.TABLE)


def test_an_interface_that_will_not_open_gives_the_same_code_in_both_programs(tmp_path: Path) -> None:
    interface = "no-such-python-can-interface"
    runs = {
        "acrobot-hil": [str(BIN / "acrobot-hil"), "run", "--interface", interface, "--iface", "x0", "--no-status"],
        "firmware-sim": [str(BIN / "firmware-sim"), "--interface", interface, "--iface", "x0"],
    }
    for name, argv in runs.items():
        res = subprocess.run(argv, cwd=tmp_path, capture_output=True, text=True, timeout=120, check=False)
        assert res.returncode == exit_codes.BOOT, (name, res.stderr)
        lines = res.stderr.strip().splitlines()
        assert lines[0].startswith("config: ") and lines[-1].startswith("error: "), (name, lines)
        assert "Traceback" not in res.stderr


def test_firmware_sim_help_shows_the_same_table() -> None:
    res = subprocess.run([str(BIN / "firmware-sim"), "--help"], capture_output=True, text=True, timeout=60)
    assert res.returncode == 0
    assert exit_codes.table_text() in res.stdout
