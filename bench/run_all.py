"""Run every benchmark of the project in one go; write bench/results.json and bench/results.md.

Usage: .venv/bin/python bench/run_all.py [--only NAME ...] [--extra NAME='ARGS'] [--timeout S] [--render]
       .venv/bin/python bench/run_all.py --quick [--out DIR]     # smoke run, tiny durations, into bench/out/quick

The full run regenerates every figure of the README's benchmark table in one run (about 30 minutes
on the project's 2-core VM, most of it bench_analysis.py's one-hour log); run it on a quiet machine.
``--quick`` runs each script in its quickest mode (a few seconds each): it checks that everything
runs and writes its keys, and its figures mean nothing (results.md says so).

Each benchmark is its own script, run as a subprocess (a fresh interpreter, so one cannot warm
or slow another) with ``--json FILE``; a script without that option is rerun without it and
its last JSON object on stdout is taken. Each script reports medians over repeated runs and
its own baseline measured in the same run; this file only collects them, adds the machine
(CPU, cores, load average before and after: the machine may be shared) and renders one table,
each row a median beside its baseline and ``baseline ÷ median``; settings and figures without
a baseline are listed under it. ``--only`` reruns some benchmarks and keeps the others'
earlier results (each tagged with its run's time); ``--render`` redraws results.md from
results.json, also for results saved before a script wrote its own rows.
"""

from __future__ import annotations

import argparse
import datetime as dt
import importlib.util
import json
import os
import platform
import shlex
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent
BENCHES: dict[str, tuple[str, str]] = {
    "floor": ("bench_floor.py", "the machine's own wake-up floor for a 1 kHz loop, 60 s"),
    "control": ("bench_control.py", "control-law evaluation time"),
    "batch": ("bench_batch.py", "batch simulation vs the scalar RK4 loop and solve_ivp"),
    "loop": ("bench_loop.py", "loop jitter and latency at 500 Hz and 1 kHz, beside the host floor"),
    "loop60": ("bench_loop.py", "the 60 s 1 kHz target run, beside the host floor"),
    "logging": ("bench_logging.py", "logging overhead"),
    "analysis": ("bench_analysis.py", "analysis speed"),
}
# Arguments of the full run (what the README's table is), then of --quick (seconds, not minutes).
ARGS: dict[str, list[str]] = {"loop60": ["--duration", "60", "--repeats", "1", "--rates", "1000"]}
QUICK: dict[str, list[str]] = {
    "floor": ["--duration", "0.2"],
    "control": ["--rounds", "3"],
    "batch": ["--cases", "8", "--duration", "0.005", "--repeats", "1", "--no-full-sweep"],
    "loop": ["--duration", "0.1", "--repeats", "1", "--rates", "500"],
    "loop60": ["--duration", "0.1", "--repeats", "1", "--rates", "1000", "--emulator", "thread"],
    "logging": ["--seconds", "0.2", "--repeats", "1"],
    "analysis": ["--seconds", "4", "--runs", "1", "--baseline-runs", "1"],
}
QUICK_NOTE = "QUICK SMOKE RUN (run_all.py --quick): tiny durations, the figures mean nothing"


def machine() -> dict[str, Any]:
    model = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    import numpy

    return {
        "cpu": model,
        "cores": os.cpu_count(),
        "os": f"{platform.system()} {platform.release()}",
        "python": sys.version.split()[0],
        "numpy": numpy.__version__,
    }


PAIRS = (("ours", "baseline"), ("on", "off"), ("batch", "baseline"))


def last_json(text: str) -> Any:
    """The last top-level JSON object printed on stdout."""
    for start in [i for i, ch in enumerate(text) if ch == "{" and (i == 0 or text[i - 1] == "\n")][::-1]:
        try:
            return json.loads(text[start:])
        except json.JSONDecodeError:
            continue
    raise ValueError("no JSON object on stdout")


def run_one(script: Path, extra: list[str], timeout: float) -> dict[str, Any]:
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "out.json"
        t0 = time.perf_counter()
        cmd = [sys.executable, str(script), *extra]
        try:
            res = subprocess.run([*cmd, "--json", str(out)], capture_output=True, text=True, timeout=timeout)
            if res.returncode == 2 and "unrecognized arguments: --json" in res.stderr:
                res = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
        except subprocess.TimeoutExpired:
            return {"status": "timeout", "wall_s": time.perf_counter() - t0}
        wall = time.perf_counter() - t0
        if res.returncode != 0:
            tail = (res.stderr or res.stdout).strip().splitlines()[-1:] or [""]
            return {"status": f"failed (exit {res.returncode})", "error": tail[0], "wall_s": wall}
        try:
            result = json.loads(out.read_text()) if out.exists() else last_json(res.stdout)
        except (ValueError, OSError) as err:
            return {"status": "no result", "error": str(err), "wall_s": wall}
        return {"status": "ok", "wall_s": wall, "result": result, "stdout": res.stdout[-4000:]}


RATIO = (
    "ratio = baseline ÷ median. Every figure is a cost (time, jitter, latency, misses), so above 1 the "
    "measured code beats its baseline; where the baseline is a target, above 1 the target is met; where it "
    "is the host floor (a loop that only sleeps, same run), 1 is as good as this host allows and 0 means the "
    "floor had none (of misses) where the loop had some. Blank or n/a: the median is 0."
)
LOOP_BASELINE = "canopen Network + PDO callback + time.sleep"
LOOP_LABELS = {
    "jitter": ("wake-up jitter", "µs"),
    "latency": ("SYNC→RPDO latency", "µs"),
    "misses": ("deadline misses", ""),
    "host": ("last TPDO in→RPDO out (the controller host's share)", "µs"),
}
# Bookkeeping of a result dict: settings and metadata, never rows of the table.
SKIP = {"rows", "notes", "stdout", "python", "machine", "runs", "cycles"}

Row = tuple[str, str, str, str]


def _fmt(v: Any) -> str:
    if v is None:
        return "n/a"
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def _ratio(base: Any, value: Any) -> str:
    if isinstance(base, int | float) and isinstance(value, int | float) and value:
        return _fmt(base / value)
    return ""


def _script_rows(name: str, result: dict[str, Any]) -> list[dict[str, Any]] | None:
    """Rows from the benchmark script's own ``table_rows``: re-renders results saved before the script wrote rows."""
    script = HERE / BENCHES[name][0]
    if not script.exists():
        return None
    spec = importlib.util.spec_from_file_location(f"_bench_{name}", script)
    if spec is None or spec.loader is None:
        return None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    fn = getattr(module, "table_rows", None)
    if fn is None:
        return None
    try:
        rows: list[dict[str, Any]] = fn(result)
    except (KeyError, TypeError, ValueError, ZeroDivisionError):
        return None
    return rows


def _explicit(rows: list[dict[str, Any]]) -> list[Row]:
    out = []
    for r in rows:
        unit = f" {r['unit']}" if r.get("unit") else ""
        base = f"{r['baseline']}: {_fmt(r.get('baseline_value'))}{unit}" if "baseline" in r else ""
        ratio = r.get("ratio")
        out.append((str(r["metric"]), f"{_fmt(r['value'])}{unit}", base, "" if ratio is None else _fmt(ratio)))
    return out


def _loop_rows(result: dict[str, Any]) -> list[Row]:
    """bench_loop.py's ``rates → {ours, baseline}`` medians, one row per shared figure."""
    out = []
    for rate, pair in result["rates"].items():
        ours, base = pair.get("ours", {}), pair.get("baseline", {})
        for key, v in ours.items():
            w = base.get(key)
            if key in SKIP or not isinstance(v, int | float) or not isinstance(w, int | float):
                continue
            kind, _, stat = key.partition("_")
            label, unit = LOOP_LABELS.get(kind, (kind, ""))
            stat = stat.removesuffix("_us")
            metric = f"{rate} Hz loop, {label}{' ' + stat if stat else ''}"
            u = f" {unit}" if unit else ""
            out.append((metric, f"{_fmt(v)}{u}", f"{LOOP_BASELINE}: {_fmt(w)}{u}", _ratio(w, v)))
    return out


def _paired_rows(result: Any, prefix: str = "", depth: int = 0) -> list[Row]:
    """Any dict holding a measured/baseline pair (``ours``/``baseline``, ``on``/``off``), side by side."""
    out: list[Row] = []
    if not isinstance(result, dict) or depth >= 5:
        return out
    for ours, base in PAIRS:
        a, b = result.get(ours), result.get(base)
        if isinstance(a, dict) and isinstance(b, dict):
            for k, v in a.items():
                w = b.get(k)
                if k in SKIP or not isinstance(v, int | float) or not isinstance(w, int | float):
                    continue
                out.append((f"{prefix}{k}", _fmt(v), f"{base}: {_fmt(w)}", _ratio(w, v)))
            return out
    for k, v in result.items():
        if k not in SKIP:
            out += _paired_rows(v, f"{prefix}{k} ", depth + 1)
    return out


def _settings(result: dict[str, Any]) -> str:
    """The top-level scalar settings of a result (duration, repeats, ...): a note, not a row."""
    items = [f"{k} {_fmt(v)}" for k, v in result.items() if k not in SKIP and isinstance(v, int | float | str)]
    return ", ".join(items)


def rows_of(name: str, result: Any) -> list[Row]:
    """(metric, value, baseline, ratio) rows; every row has its baseline measured in the same run.

    A script's own ``rows`` are used as they are; otherwise its ``table_rows(result)`` (older
    results), the loop benchmark's ``rates`` pairs, or any ``ours``/``baseline`` pair found.
    Numbers without a baseline (settings, counts) are notes, not rows.
    """
    if not isinstance(result, dict):
        return []
    if isinstance(result.get("rows"), list):
        return _explicit(result["rows"])
    if name in ("loop", "loop60") and isinstance(result.get("rates"), dict):
        return _loop_rows(result)
    rows = _script_rows(name, result) if name in BENCHES else None
    if rows is not None:
        return _explicit(rows)
    return _paired_rows(result)


def notes_of(result: Any) -> list[str]:
    if not isinstance(result, dict):
        return []
    if isinstance(result.get("notes"), list):
        return [str(n) for n in result["notes"]]
    settings = _settings(result)
    return [settings] if settings else []


def markdown(report: dict[str, Any]) -> str:
    m = report["machine"]
    lines = [f"**{QUICK_NOTE}.**", ""] if report.get("quick") else []
    lines += [
        f"Benchmarks run {report['started_utc']} on {m['cpu']}, {m['cores']} cores, {m['os']}, "
        f"Python {m['python']}, numpy {m['numpy']}; load average {report['load_before'][0]:.2f} before, "
        f"{report['load_after'][0]:.2f} after (the machine may be shared).",
        "",
        "| benchmark | metric | median | baseline (same run) | ratio |",
        "|---|---|---:|---|---:|",
    ]
    notes = [
        f"- {name}: from an earlier run, {b['run_utc']}"
        for name, b in report["benches"].items()
        if b.get("run_utc", report["started_utc"]) != report["started_utc"]
    ]
    for name, b in report["benches"].items():
        if b["status"] != "ok":
            lines.append(f"| {name} | {BENCHES[name][1]} | {b['status']} | | |")
            continue
        for metric, value, base, ratio in rows_of(name, b["result"]):
            lines.append(f"| {name} | {metric} | {value} | {base} | {ratio} |")
        if "args" in b:
            notes.append(f"- {name}: `bench/{BENCHES[name][0]} {' '.join(b['args'])}`, {b['wall_s']:.0f} s")
        notes += [f"- {name}: {n}" for n in notes_of(b["result"])]
    lines += ["", RATIO]
    if notes:
        lines += ["", "Settings and figures without a baseline:", "", *notes]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", nargs="*", choices=list(BENCHES), default=None)
    ap.add_argument("--extra", action="append", default=[], help="NAME='ARGS' passed to one benchmark")
    ap.add_argument("--timeout", type=float, default=1800.0, help="per benchmark (s)")
    ap.add_argument("--out", type=Path, default=None, help="where results.json/.md go (default bench/)")
    ap.add_argument("--render", action="store_true", help="only re-render results.md from results.json")
    ap.add_argument("--quick", action="store_true", help="smoke run: each script in its quickest mode")
    args = ap.parse_args(argv)
    if not (args.timeout > 0):  # NaN too
        ap.error("--timeout must be a positive number of seconds")
    if args.out is None:
        # A smoke run must never overwrite the real results.
        args.out = HERE / "out" / "quick" if args.quick else HERE
    if args.render:
        md = markdown(json.loads((args.out / "results.json").read_text()))
        (args.out / "results.md").write_text(md)
        print(md)
        return 0
    extra: dict[str, list[str]] = {}
    for item in args.extra:
        name, _, rest = item.partition("=")
        if name not in BENCHES:
            ap.error(f"--extra: unknown benchmark {name!r}")
        extra[name] = shlex.split(rest)
    report: dict[str, Any] = {
        "started_utc": dt.datetime.now(dt.UTC).strftime("%Y-%m-%d %H:%M UTC"),
        "machine": machine(),
        "load_before": os.getloadavg(),
        "quick": args.quick,
        "benches": {},
    }
    previous = args.out / "results.json"
    if args.only and previous.exists() and not args.quick:
        # --only refreshes some benchmarks: the others keep their results, tagged with their own run.
        try:
            old = json.loads(previous.read_text())
            for name, bench in old.get("benches", {}).items():
                if name in BENCHES and name not in args.only:
                    bench.setdefault("run_utc", old.get("started_utc", "?"))
                    report["benches"][name] = bench
        except (OSError, ValueError, AttributeError) as err:
            print(f"note: {previous} not merged ({err})", flush=True)
    for name in args.only or list(BENCHES):
        script = HERE / BENCHES[name][0]
        if not script.exists():
            report["benches"][name] = {"status": "missing", "script": script.name}
            print(f"{name}: {script.name} missing", flush=True)
            continue
        bench_args = (QUICK if args.quick else ARGS).get(name, []) + extra.get(name, [])
        print(f"{name}: running {script.name} {' '.join(bench_args)}", flush=True)
        report["benches"][name] = run_one(script, bench_args, args.timeout)
        report["benches"][name]["args"] = bench_args
        report["benches"][name]["run_utc"] = report["started_utc"]
        print(f"{name}: {report['benches'][name]['status']} in {report['benches'][name]['wall_s']:.0f} s", flush=True)
    report["load_after"] = os.getloadavg()
    report["wall_s"] = sum(b.get("wall_s", 0.0) for n, b in report["benches"].items() if n in (args.only or BENCHES))
    report["ratio_definition"] = RATIO
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "results.json").write_text(json.dumps(report, indent=2) + "\n")
    md = markdown(report)
    (args.out / "results.md").write_text(md)
    print(md)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
