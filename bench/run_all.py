"""Run every benchmark of the project in one go; write bench/results.json and bench/results.md.

Usage: .venv/bin/python bench/run_all.py [--only NAME ...] [--extra NAME='ARGS'] [--timeout S]

Each benchmark is its own script, run as a subprocess (a fresh interpreter, so one cannot warm
or slow another) with ``--json FILE``; a script without that option is rerun without it and
its last JSON object on stdout is taken. Each script reports medians over repeated runs and
its own baseline measured in the same run; this file only collects them, adds the machine
(CPU, cores, load average before and after: the machine may be shared) and renders one table.
"""

from __future__ import annotations

import argparse
import datetime as dt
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
    "control": ("bench_control.py", "control-law evaluation time"),
    "batch": ("bench_batch.py", "batch simulation vs solve_ivp"),
    "loop": ("bench_loop.py", "loop jitter and latency at 500 Hz and 1 kHz"),
    "logging": ("bench_logging.py", "logging overhead"),
    "analysis": ("bench_analysis.py", "analysis speed"),
}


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


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


PAIRS = (("ours", "baseline"), ("on", "off"), ("batch", "baseline"))
SKIP = {"rows", "stdout", "python", "machine", "runs", "cycles"}


def rows_of(result: Any, prefix: str = "", depth: int = 0) -> list[tuple[str, str, str, str]]:
    """(metric, value, baseline, ratio) rows.

    A script's own ``rows`` are used as they are; a dict holding a measured/baseline pair
    (``ours``/``baseline``, ``on``/``off``) becomes one row per shared leaf, side by side;
    anything else numeric becomes a row of its own.
    """
    if isinstance(result, dict) and isinstance(result.get("rows"), list):
        out = []
        for r in result["rows"]:
            unit = f" {r['unit']}" if r.get("unit") else ""
            base = f"{r.get('baseline', '')}: {_fmt(r.get('baseline_value'))}{unit}" if "baseline" in r else ""
            out.append((str(r["metric"]), f"{_fmt(r['value'])}{unit}", base, _fmt(r.get("ratio", ""))))
        return out
    out = []
    if isinstance(result, dict) and depth < 5:
        for ours, base in PAIRS:
            a, b = result.get(ours), result.get(base)
            if isinstance(a, dict) and isinstance(b, dict):
                for k, v in a.items():
                    w = b.get(k)
                    if k in SKIP or not isinstance(v, int | float) or not isinstance(w, int | float):
                        continue
                    ratio = _fmt(v / w) if w else ""
                    out.append((f"{prefix}{k}", _fmt(v), f"{base}: {_fmt(w)}", ratio))
                rest = {k: v for k, v in result.items() if k not in (ours, base)}
                return out + rows_of(rest, prefix, depth + 1)
        for k, v in result.items():
            if k in SKIP:
                continue
            out += rows_of(v, f"{prefix}{k} ", depth + 1)
    elif isinstance(result, int | float) and not isinstance(result, bool):
        out.append((prefix.strip(), _fmt(result), "", ""))
    return out


def markdown(report: dict[str, Any]) -> str:
    m = report["machine"]
    lines = [
        f"Benchmarks run {report['started_utc']} on {m['cpu']}, {m['cores']} cores, {m['os']}, "
        f"Python {m['python']}, numpy {m['numpy']}; load average {report['load_before'][0]:.2f} before, "
        f"{report['load_after'][0]:.2f} after (the machine may be shared).",
        "",
        "| benchmark | metric | median | baseline (same run) | ratio |",
        "|---|---|---:|---|---:|",
    ]
    for name, b in report["benches"].items():
        if b["status"] != "ok":
            lines.append(f"| {name} | {BENCHES[name][1]} | {b['status']} | | |")
            continue
        for metric, value, base, ratio in rows_of(b["result"]):
            lines.append(f"| {name} | {metric} | {value} | {base} | {ratio} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", nargs="*", choices=list(BENCHES), default=None)
    ap.add_argument("--extra", action="append", default=[], help="NAME='ARGS' passed to one benchmark")
    ap.add_argument("--timeout", type=float, default=1800.0, help="per benchmark (s)")
    ap.add_argument("--out", type=Path, default=HERE)
    ap.add_argument("--render", action="store_true", help="only re-render results.md from results.json")
    args = ap.parse_args(argv)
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
        "benches": {},
    }
    for name in args.only or list(BENCHES):
        script = HERE / BENCHES[name][0]
        if not script.exists():
            report["benches"][name] = {"status": "missing", "script": script.name}
            print(f"{name}: {script.name} missing", flush=True)
            continue
        print(f"{name}: running {script.name} {' '.join(extra.get(name, []))}", flush=True)
        report["benches"][name] = run_one(script, extra.get(name, []), args.timeout)
        print(f"{name}: {report['benches'][name]['status']} in {report['benches'][name]['wall_s']:.0f} s", flush=True)
    report["load_after"] = os.getloadavg()
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "results.json").write_text(json.dumps(report, indent=2) + "\n")
    md = markdown(report)
    (args.out / "results.md").write_text(md)
    print(md)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
