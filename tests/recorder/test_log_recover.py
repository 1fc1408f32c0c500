"""`log recover` creates its output safely: planted symlinks are never followed, their targets never written."""

from __future__ import annotations

import os
from pathlib import Path

from typer.testing import CliRunner

from acrobot_hil.cli.app import app
from acrobot_hil.recorder import Recorder, RunMetadata, topics
from acrobot_hil.recorder.reader import scan

VICTIM_TEXT = b"precious, not a log\n"


def _cut_log(tmp_path: Path) -> Path:
    src = tmp_path / "good.mcap"
    with Recorder.open(src, RunMetadata.collect(command="run"), None, chunk_size=2048) as rec:
        for i in range(300):
            rec.log(topics.STATE, i * 1e-3, {"theta_p": 0.0, "theta_a": 0.0, "omega_p": 0.0, "omega_a": 0.0})
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(src.read_bytes()[: src.stat().st_size // 2])
    return cut


def _recover(src: Path, dst: Path) -> tuple[int, str]:
    res = CliRunner().invoke(app, ["log", "recover", str(src), str(dst)])
    assert res.exception is None or isinstance(res.exception, SystemExit), repr(res.exception)
    return res.exit_code, res.output


def test_planted_partial_symlink_is_not_followed(tmp_path: Path) -> None:
    cut = _cut_log(tmp_path)
    victim = tmp_path / "victim.txt"
    victim.write_bytes(VICTIM_TEXT)
    dst = tmp_path / "fixed.mcap"
    planted = tmp_path / "fixed.mcap.partial"
    planted.symlink_to(victim)
    code, out = _recover(cut, dst)
    assert code == 0, out
    assert victim.read_bytes() == VICTIM_TEXT
    assert dst.is_file() and not dst.is_symlink()
    info = scan(dst)
    assert info.complete and not info.truncated


def test_symlink_at_the_destination_is_replaced_not_written_through(tmp_path: Path) -> None:
    cut = _cut_log(tmp_path)
    victim = tmp_path / "victim.txt"
    victim.write_bytes(VICTIM_TEXT)
    dst = tmp_path / "fixed.mcap"
    dst.symlink_to(victim)
    code, out = _recover(cut, dst)
    assert code == 0, out
    assert victim.read_bytes() == VICTIM_TEXT
    assert not dst.is_symlink() and scan(dst).complete
    assert not [p for p in os.listdir(tmp_path) if p.endswith(".partial")]  # no temporary file left behind


def test_recover_refuses_to_overwrite_its_input_and_reports_unwritable_places(tmp_path: Path) -> None:
    cut = _cut_log(tmp_path)
    before = cut.read_bytes()
    code, out = _recover(cut, cut)
    assert code == 2 and out.startswith("error: ") and "refusing to overwrite the input" in out
    assert cut.read_bytes() == before
    code, out = _recover(cut, tmp_path / "no" / "such" / "dir" / "x.mcap")
    assert code == 2 and out.startswith("error: ") and "cannot write" in out
