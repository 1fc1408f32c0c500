"""Benchmark: `acrobot-hil analyze` on a one-hour 1 kHz log.

Generates (once, in a temp dir unless --log is given) a one-hour log shaped like
the offline simulator's: /acrobot/state, /acrobot/command, /acrobot/com and
/acrobot/disturbance at 1 kHz (14.4 M messages). The motion is one minute of a
real simulation (LQR balance + a 20 Hz torque + a slow tip push) repeated 60
times. Then it runs `acrobot-hil analyze` as a subprocess several times and
reports the median wall time and the peak RSS (ru_maxrss of the children).

    .venv/bin/python bench/bench_analysis.py [--runs 3] [--log PATH] [--keep]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from mcap.writer import CompressionType, Writer

from acrobot_hil.analysis.synthetic import lqr_law, sine_torque
from acrobot_hil.config import AcrobotConfig, dump_config
from acrobot_hil.dynamics import AcrobotModel, JointState, advance, com_state
from acrobot_hil.recorder import RunMetadata, topics
from acrobot_hil.recorder.writer import encode

RATE = 1000


def _segment(cfg: AcrobotConfig, seconds: int) -> list[tuple[bytes, bytes, bytes, bytes]]:
    model = AcrobotModel.from_params(cfg.plant)
    law = sine_torque(20.0, 20.0, lqr_law(model))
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
    seg = _segment(cfg, segment_s)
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


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--seconds", type=int, default=3600, help="log length (s)")
    ap.add_argument("--log", type=Path, help="reuse (or create) this log instead of a temp file")
    ap.add_argument("--keep", action="store_true", help="keep the generated log")
    args = ap.parse_args()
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
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    rss_mb = usage.ru_maxrss / 1024
    cpu_per_run = (usage.ru_utime + usage.ru_stime) / max(1, args.runs)
    load = os.getloadavg()[0]
    print(
        json.dumps(
            {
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
                "target_s": 30.0,
            },
            indent=2,
        )
    )
    if not args.keep and args.log is None:
        log.unlink()


if __name__ == "__main__":
    main()
