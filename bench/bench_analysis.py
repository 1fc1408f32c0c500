"""Benchmark: `acrobot-hil analyze` on a one-hour 1 kHz log.

Generates (once, in a temp dir unless --log is given) a one-hour log shaped like
the offline simulator's: /acrobot/state, /acrobot/command, /acrobot/com and
/acrobot/disturbance at 1 kHz (14.4 M messages). The motion is one minute of a
real simulation (LQR balance + a 20 Hz torque + a slow tip push) repeated 60
times. Then it runs `acrobot-hil analyze` as a subprocess several times and
reports the median wall time and the peak RSS (ru_maxrss of the children).

The whole command has no like-for-like baseline, so its reference is the target (30 s for
the hour). Its read phase, which dominates, does: ``read_columns`` on the fields `analyze`
needs is timed beside what one would write with the mcap library alone (``make_reader`` →
``iter_messages`` → ``json.loads`` per message, fields appended to lists, then numpy
arrays), each in a fresh subprocess, interleaved, median of ``--runs``; ``--no-baseline``
skips the naive reader, which takes about ten times as long as ``read_columns``.

    .venv/bin/python bench/bench_analysis.py [--runs 3] [--seconds 3600] [--log PATH] [--keep]
        [--no-baseline] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
from mcap.writer import CompressionType, Writer

from acrobot_hil.analysis.data import WANTED
from acrobot_hil.config import AcrobotConfig, dump_config
from acrobot_hil.control.lqr import LqrController
from acrobot_hil.dynamics import AcrobotModel, JointState, advance, com_state
from acrobot_hil.recorder import RunMetadata, topics
from acrobot_hil.recorder.columns import read_columns
from acrobot_hil.recorder.writer import encode

RATE = 1000
TARGET_S_PER_HOUR = 30.0
READERS = ("columns", "naive")


def _segment(cfg: AcrobotConfig, seconds: int) -> list[tuple[bytes, bytes, bytes, bytes]]:
    model = AcrobotModel.from_params(cfg.plant)
    # The package's LQR plus a known 20 Hz, 20 N·m forcing: content for the analysis to chew on.
    lqr = LqrController(cfg)

    def law(s: JointState, t: float) -> float:
        return lqr.torque(s, t) + 20.0 * math.sin(2.0 * math.pi * 20.0 * t)

    s = JointState(0.01, 0.0, 0.0, 0.0)
    out = []
    for i in range(seconds * RATE):
        t = i / RATE
        tau = law(s, t)
        fx = 0.2 * math.sin(2 * math.pi * 0.1 * t)
        c = com_state(model, *s)
        out.append(
            (
                encode({"theta_p": s[0], "theta_a": s[1], "omega_p": s[2], "omega_a": s[3]}),
                encode({"tau_a": tau, "tau_raw": tau}),
                encode(
                    {
                        "theta_s": c.theta_s,
                        "r_s": c.r_s,
                        "omega_s": c.omega_s,
                        "r_dot": c.r_dot,
                        "T_s": None,
                        "R_s": None,
                    }
                ),
                encode({"fx": fx, "fy": 0.0}),
            )
        )
        s = advance(model, s, tau, 1.0 / RATE, 1.0 / RATE, fx, 0.0)
    return out


def generate(path: Path, seconds: int = 3600, segment_s: int = 60) -> None:
    cfg = AcrobotConfig()
    seg = _segment(cfg, min(segment_s, seconds))  # a short (smoke-test) log needs no whole minute
    meta = RunMetadata.collect(command="bench")
    names = (topics.STATE, topics.COMMAND, topics.COM, topics.DISTURBANCE)
    with open(path, "wb") as f:
        w = Writer(f, compression=CompressionType.ZSTD)
        w.start(library="acrobot-hil bench")
        ids = []
        for name in names:
            spec = topics.SPECS[name]
            sid = w.register_schema(spec.schema_name, "jsonschema", spec.schema_bytes())
            ids.append(w.register_channel(name, "json", sid))
        w.add_metadata("run", meta.to_mcap())
        w.add_metadata("config", {"format": "yaml", "yaml": dump_config(cfg)})
        add = w.add_message
        n = len(seg)
        for i in range(seconds * RATE):
            lt = meta.start_ns + i * 1_000_000
            row = seg[i % n]
            for cid, data in zip(ids, row, strict=True):
                add(cid, lt, data, lt)
        w.finish()  # type: ignore[no-untyped-call]


def naive_read(log: Path) -> int:
    """The baseline read: the mcap library's own reader and one ``json.loads`` per message."""
    from mcap.reader import make_reader

    times: dict[str, list[int]] = {topic: [] for topic in WANTED}
    cols: dict[str, dict[str, list[float]]] = {topic: {name: [] for name in names} for topic, names in WANTED.items()}
    with open(log, "rb") as f:
        for _schema, channel, message in make_reader(f).iter_messages(topics=list(WANTED)):
            record = json.loads(message.data)
            times[channel.topic].append(message.log_time)
            for name, values in cols[channel.topic].items():
                v = record.get(name)
                values.append(math.nan if v is None else float(v))
    arrays = {topic: {name: np.asarray(v) for name, v in fields.items()} for topic, fields in cols.items()}
    return sum(len(next(iter(a.values()), ())) for a in arrays.values())


def columns_read(log: Path) -> int:
    """The project's read: what `analyze` calls (``load_run`` → ``read_columns``)."""
    cols, _info = read_columns(log, WANTED)
    return sum(len(c) for c in cols.values())


def read_once(reader: str, log: Path) -> dict[str, Any]:
    """Time one read in a fresh interpreter (so neither warms the other's caches or memory)."""
    res = subprocess.run(
        [sys.executable, __file__, "--read-phase", reader, "--log", str(log)],
        capture_output=True,
        text=True,
        timeout=1800,
        check=False,
    )
    if res.returncode != 0:
        sys.exit(f"{reader} read failed: {(res.stderr or res.stdout).strip().splitlines()[-1:]}")
    out: dict[str, Any] = json.loads(res.stdout.strip().splitlines()[-1])
    return out


def table_rows(result: dict[str, Any]) -> list[dict[str, Any]]:
    """Rows beside their baselines; ratio = baseline ÷ value (> 1: ours faster / under target)."""
    hours = result["log_seconds"] / 3600
    target = result.get("target_s", TARGET_S_PER_HOUR * hours)
    mb = result["log_bytes"] / 1e6
    secs = result["log_seconds"]
    length = "one-hour" if secs == 3600 else f"{secs / 3600:g} h" if secs % 3600 == 0 else f"{secs:g} s"
    rows = [
        {
            "metric": f"`analyze` of a {length} 1 kHz log ({mb:.0f} MB), wall",
            "value": result["median_s"],
            "unit": "s",
            "baseline": "target" if result["log_seconds"] == 3600 else "target, 30 s per hour pro rata",
            "baseline_value": target,
            "ratio": target / result["median_s"],
        }
    ]
    cols, naive = result.get("read_columns_s"), result.get("naive_read_s")
    if cols and naive:
        rows.append(
            {
                "metric": "read phase: fields `analyze` needs (read_columns)",
                "value": cols["median"],
                "unit": "s",
                "baseline": "mcap make_reader + json.loads per message",
                "baseline_value": naive["median"],
                "ratio": naive["median"] / cols["median"],
            }
        )
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--seconds", type=int, default=3600, help="log length (s)")
    ap.add_argument("--log", type=Path, help="reuse (or create) this log instead of a temp file")
    ap.add_argument("--keep", action="store_true", help="keep the generated log")
    ap.add_argument("--no-baseline", action="store_true", help="skip the naive mcap reader")
    ap.add_argument("--baseline-runs", type=int, default=None, help="read-phase runs (default: --runs)")
    ap.add_argument("--json", type=Path, default=None, help="also write the results here as JSON")
    ap.add_argument("--read-phase", choices=READERS, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if not (1 <= args.seconds <= 36000 and 1 <= args.runs <= 100) or (args.baseline_runs or 1) < 1:
        sys.exit("error: --seconds must be in [1, 36000], --runs in [1, 100], --baseline-runs at least 1")
    if args.read_phase:  # child mode of read_once
        fn = columns_read if args.read_phase == "columns" else naive_read
        t0 = time.perf_counter()
        n = fn(args.log)
        wall = time.perf_counter() - t0
        rss = max(resource.getrusage(who).ru_maxrss for who in (resource.RUSAGE_SELF, resource.RUSAGE_CHILDREN))
        print(json.dumps({"seconds": wall, "messages": n, "peak_rss_mb": rss / 1024}))
        return
    tmp = Path(tempfile.mkdtemp(prefix="bench-analysis-"))
    log = args.log or tmp / "one_hour.mcap"
    if not log.exists():
        t0 = time.perf_counter()
        generate(log, args.seconds)
        print(f"generated {log} ({log.stat().st_size / 1e6:.0f} MB) in {time.perf_counter() - t0:.0f} s", flush=True)
    exe = Path(sys.executable).with_name("acrobot-hil")
    times = []
    for run in range(args.runs):
        t0 = time.perf_counter()
        res = subprocess.run(
            [str(exe), "analyze", str(log), "--out", str(tmp / f"out{run}"), "--json"],
            capture_output=True,
            text=True,
            timeout=600,
            check=False,
        )
        times.append(time.perf_counter() - t0)
        if res.returncode != 0:
            print(res.stderr, file=sys.stderr)
            sys.exit(f"analyze failed with exit code {res.returncode}")
        verdict = json.loads(res.stdout)["kapitza"]["verdict"]
        print(f"run {run + 1}: {times[-1]:.1f} s — {verdict}", flush=True)
    # Read before the read-phase children run: ru_maxrss of the children is a maximum over all of them.
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    rss_mb = usage.ru_maxrss / 1024
    cpu_per_run = (usage.ru_utime + usage.ru_stime) / max(1, args.runs)
    reads: dict[str, list[dict[str, Any]]] = {r: [] for r in READERS if r == "columns" or not args.no_baseline}
    read_runs = args.runs if args.baseline_runs is None else max(1, args.baseline_runs)
    for run in range(read_runs):
        for reader in reads:  # interleaved, so both see the same machine load
            reads[reader].append(read_once(reader, log))
        print(f"read {run + 1}: " + ", ".join(f"{r} {v[-1]['seconds']:.1f} s" for r, v in reads.items()), flush=True)
    load = os.getloadavg()[0]
    result: dict[str, Any] = {
        "log_seconds": args.seconds,
        "log_bytes": log.stat().st_size,
        "runs": args.runs,
        "median_s": statistics.median(times),
        "min_s": min(times),
        "max_s": max(times),
        "peak_rss_mb": rss_mb,
        "cpu_s_per_run": cpu_per_run,
        "cpus": os.cpu_count(),
        "load_avg_1min_at_end": load,
        "target_s": TARGET_S_PER_HOUR * args.seconds / 3600,
    }
    for reader, key in (("columns", "read_columns_s"), ("naive", "naive_read_s")):
        if reader in reads:
            v = reads[reader]
            result[key] = {
                "median": statistics.median(r["seconds"] for r in v),
                "runs": [r["seconds"] for r in v],
                "messages": v[0]["messages"],
                "peak_rss_mb": max(r["peak_rss_mb"] for r in v),
            }
    if "naive_read_s" in result:
        result["read_ratio"] = result["naive_read_s"]["median"] / result["read_columns_s"]["median"]
    result["rows"] = table_rows(result)
    result["notes"] = [
        f"{args.runs} `analyze` runs, {read_runs} read-phase runs per reader",
        f"log {result['log_bytes'] / 1e6:.0f} MB ({args.seconds} s at 1 kHz, 4 topics)",
        f"`analyze` peak RSS {rss_mb:.0f} MB, CPU {cpu_per_run:.1f} s per run on {os.cpu_count()} CPUs",
    ]
    text = json.dumps(result, indent=2)
    print(text)
    if args.json:
        args.json.write_text(text + "\n")
    if not args.keep and args.log is None:
        log.unlink()
    if not args.keep:
        shutil.rmtree(tmp, ignore_errors=True)  # the analyze outputs (plots, reports) of each run


if __name__ == "__main__":
    main()
