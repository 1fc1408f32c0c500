"""Every bench script runs in its quickest mode (run_all's --quick arguments) and writes its keys.

Smoke tests only: tiny durations, so the figures mean nothing and nothing here asserts on a
time (speed targets live in bench/, and this machine may be busy). They assert on the structure
of the results, on the like-for-like checks the scripts make (the term-by-term law and the scalar
RK4 loop agree with what they are compared with), and on one-line errors for bad input.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
from bench_support import BENCH, REPO, load

run_all = load("run_all")

# Generous: a busy 2-core CI machine; a hang fails instead of blocking the suite.
TIMEOUT_S = 300


def run_script(name: str, tmp_path: Path) -> dict[str, Any]:
    script, _ = run_all.BENCHES[name]
    out = tmp_path / f"{name}.json"
    cmd = [sys.executable, str(BENCH / script), *run_all.QUICK[name], "--json", str(out)]
    res = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=TIMEOUT_S, check=False)
    assert res.returncode == 0, res.stderr[-2000:]
    assert "Traceback" not in res.stderr
    result: dict[str, Any] = json.loads(out.read_text())
    return result


def test_every_benchmark_has_quick_arguments() -> None:
    assert set(run_all.QUICK) == set(run_all.BENCHES)


@pytest.mark.slow
def test_floor(tmp_path: Path) -> None:
    r = run_script("floor", tmp_path)
    for key in ("lateness_p50_us", "lateness_p99_us", "lateness_max_us", "later_than_one_period", "misses"):
        assert isinstance(r[key], int | float) and math.isfinite(r[key]), key
    assert r["misses"] == r["later_than_one_period"]
    assert r["lateness_p50_us"] <= r["lateness_p99_us"] <= r["lateness_max_us"]


@pytest.mark.slow
def test_control(tmp_path: Path) -> None:
    r = run_script("control", tmp_path)
    med = r["median_us"]
    for cand, base, _label in load("bench_control").PAIRS:
        assert med[cand] > 0 and med[base] > 0
    # The baseline is the same law: the script checked it on the timed states and says by how much.
    assert set(r["max_torque_difference_nm"]) == {"kapitza", "kapitza-literal"}
    assert max(r["max_torque_difference_nm"].values()) < 1e-9
    bases = {row["baseline"] for row in r["rows"]}
    assert "same law term by term, scalar math" in bases
    assert not any("numpy implementation" in b for b in bases)


@pytest.mark.slow
def test_batch(tmp_path: Path) -> None:
    r = run_script("batch", tmp_path)
    for key in ("scalar_rk4_s", "solve_ivp_zoh_s", "solve_ivp_continuous_s", "batch_s"):
        assert r[key]["median"] > 0, key
    first = r["rows"][0]
    assert "target ≥ 50×" in first["metric"] and "scalar loop" in first["baseline"]
    assert first["baseline_value"] == r["scalar_rk4_s"]["median"]
    assert any("solve_ivp" in row["baseline"] for row in r["rows"][1:])
    # Same integrator, same steps: only round-off separates the batch from the scalar loop.
    assert r["max_final_difference_scalar_rk4"] < 1e-9


@pytest.mark.slow
@pytest.mark.parametrize("name", ["loop", "loop60"])
def test_loop(tmp_path: Path, name: str) -> None:
    r = run_script(name, tmp_path)
    rate = run_all.QUICK[name][run_all.QUICK[name].index("--rates") + 1]
    per_rate = r["rates"][rate]
    for side in ("ours", "baseline"):
        for key in ("host_p99_us", "latency_p99_us", "jitter_p99_us", "misses", "cycles"):
            assert key in per_rate[side], (side, key)
        assert per_rate[side]["cycles"] >= 1
        assert set(per_rate["vs_floor"][side]) == {"misses_x_floor", "lateness_p99_x_floor", "latency_p99_x_floor"}
    assert isinstance(per_rate["floor"]["misses"], int | float)
    assert per_rate["floor"]["lateness_p99_us"] > 0
    assert any(row["baseline"].startswith("host floor") for row in r["rows"])


@pytest.mark.slow
def test_logging(tmp_path: Path) -> None:
    r = run_script("logging", tmp_path)
    assert r["rows"] and all("metric" in row and "value" in row for row in r["rows"])


@pytest.mark.slow
def test_analysis(tmp_path: Path) -> None:
    r = run_script("analysis", tmp_path)
    assert r["log_seconds"] == 4 and r["median_s"] > 0
    assert r["read_columns_s"]["messages"] == r["naive_read_s"]["messages"] > 0
    assert [row["metric"].split(":")[0] for row in r["rows"]][1] == "read phase"


@pytest.mark.slow
def test_run_all_quick_writes_a_labelled_table(tmp_path: Path) -> None:
    cmd = [sys.executable, str(BENCH / "run_all.py"), "--quick", "--only", "control", "floor", "--out", str(tmp_path)]
    res = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=TIMEOUT_S, check=False)
    assert res.returncode == 0, res.stderr[-2000:]
    report = json.loads((tmp_path / "results.json").read_text())
    assert report["quick"] is True
    assert {n: b["status"] for n, b in report["benches"].items()} == {"control": "ok", "floor": "ok"}
    md = (tmp_path / "results.md").read_text()
    assert md.startswith("**QUICK SMOKE RUN")
    assert "| control | kapitza fast (scalar math), per evaluation |" in md
    assert "`bench/bench_floor.py --duration 0.2`" in md


@pytest.mark.parametrize(
    ("script", "args", "needle"),
    [
        ("bench_loop", ["--rates", "nan"], "--rates"),
        ("bench_loop", ["--duration", "0"], "--duration"),
        ("bench_loop", ["--cpus", "x,1"], "--cpus"),
        ("bench_loop", ["--cpus", "0,999"], "--cpus"),
        ("bench_floor", ["--duration", "nan"], "--duration"),
        ("bench_control", ["--rounds", "0"], "--rounds"),
        ("bench_batch", ["--cases", "0"], "--cases"),
    ],
)
def test_bad_input_is_one_error_line(
    script: str, args: list[str], needle: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # In process (the scripts' main takes argv): the same code path, without an interpreter start each.
    assert load(script).main([*args, "--json", str(tmp_path / "x.json")]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and needle in lines[0], lines
    assert not (tmp_path / "x.json").exists()
