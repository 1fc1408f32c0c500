"""The region-of-attraction table of docs/findings.md, from the maps in bench/evidence/roa-150/.

    .venv/bin/python bench/evidence/roa_table.py [DIR] [--laws a,b,...]

Reads each ``roa-<law>.json`` (summary) and ``roa-<law>.csv`` (one row per start) that
``acrobot-hil roa --out DIR`` wrote, and prints one markdown row per law: converged, diverged and
helicopter counts (and percentages of the grid), how many helicopters end with the proximal link above
the horizontal (|θ_p| < 90° modulo 2π at the end), the median and largest peak |τ_a| of the converged
starts, and the sweep's wall time. A law whose files are missing is an error, not a blank row.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
DEFAULT_LAWS = ("com-pendulum", "com-pendulum-literal", "lqr", "pfl", "lqr-integral")


def row(directory: Path, law: str) -> str:
    summary = json.loads((directory / f"roa-{law}.json").read_text(encoding="utf-8"))
    with (directory / f"roa-{law}.csv").open(encoding="utf-8", newline="") as fh:
        cases = list(csv.DictReader(fh))
    n = len(cases)
    if n != summary["cases"]:
        raise ValueError(f"roa-{law}.csv has {n} rows, its summary says {summary['cases']}")
    count = {k: sum(c["outcome"] == k for c in cases) for k in ("converged", "diverged", "helicopter")}
    above = sum(
        c["outcome"] == "helicopter" and abs(math.remainder(float(c["theta_p_end_rad"]), 2.0 * math.pi)) < math.pi / 2.0
        for c in cases
    )
    peaks = sorted(float(c["peak_torque_nm"]) for c in cases if c["outcome"] == "converged")
    peak = f"{peaks[len(peaks) // 2]:.0f} / {peaks[-1]:.0f} N·m" if peaks else "—"
    cells = [f"{count[k]} ({100.0 * count[k] / n:.2f} %)" for k in ("converged", "diverged", "helicopter")]
    return f"| {law} | " + " | ".join(cells) + f" | {above} | {peak} | {summary['wall_time_s']:.0f} s |"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("directory", nargs="?", type=Path, default=REPO / "bench" / "evidence" / "roa-150")
    ap.add_argument("--laws", default=",".join(DEFAULT_LAWS))
    args = ap.parse_args(argv)
    print(
        "| controller | converged | diverged | helicopter | (of which proximal link above horizontal at the end)"
        " | peak \\|τ_a\\| of converged cases (median / max) | sweep wall time |"
    )
    print("|---|---:|---:|---:|---:|---|---:|")
    for law in (s.strip() for s in args.laws.split(",") if s.strip()):
        try:
            print(row(args.directory, law))
        except (OSError, ValueError, KeyError) as err:
            print(f"error: {law}: {err}", file=sys.stderr)
            return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
