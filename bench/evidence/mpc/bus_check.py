"""The Fig. 4 run over the bus, judged from its MCAP by the true plant (``/emulator/truth``): docs/mpc.md.

    acrobot-hil run --config bench/evidence/mpc/fig4-bus.yaml --pacing lockstep --out fig4.mcap
    .venv/bin/python bench/evidence/mpc/bus_check.py fig4.mcap

Prints the largest |θ_a| (as the emulator integrates it, unwrapped), the final state, the last second's
largest |θ_a| and |θ̇_a|, whether that last second is inside the success band of ``closedloop.success``
(2°, 0.1 rad/s; θ_p wrapped, θ_a not) and the largest torque the controller asked for (``tau_raw``).
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np
from mcap.exceptions import McapError
from mcap.reader import make_reader

from acrobot_hil.closedloop.success import CONVERGE_ANGLE, CONVERGE_RATE, CONVERGE_WINDOW


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    if len(args) != 1:
        print("error: usage: bus_check.py LOG.mcap", file=sys.stderr)
        return 2
    path = Path(args[0])
    truth: list[list[float]] = []
    raw: list[float] = []
    try:
        with path.open("rb") as f:
            for _, channel, message in make_reader(f).iter_messages(topics=["/emulator/truth", "/acrobot/command"]):
                d = json.loads(message.data)
                if channel.topic == "/emulator/truth":
                    truth.append([float(d[k]) for k in ("theta_p", "theta_a", "omega_p", "omega_a")])
                else:
                    raw.append(abs(float(d["tau_raw"])))
    except (OSError, ValueError, KeyError, TypeError, McapError) as exc:
        print(f"error: {path}: {str(exc).splitlines()[0] if str(exc) else type(exc).__name__}", file=sys.stderr)
        return 2
    if not truth or not raw:
        print(f"error: {path}: no /emulator/truth or /acrobot/command messages", file=sys.stderr)
        return 2
    x = np.asarray(truth)
    if not np.isfinite(x).all():
        print(f"error: {path}: non-finite ground truth", file=sys.stderr)
        return 2
    # One truth sample per SYNC (fig4-bus.yaml: 1 kHz); the few stopping cycles at the end are included.
    tail = x[-max(1, int(CONVERGE_WINDOW * 1000.0)) :]
    tp = (tail[:, 0] + math.pi) % (2.0 * math.pi) - math.pi
    inside = (np.abs(tp) <= CONVERGE_ANGLE) & (np.abs(tail[:, 1]) <= CONVERGE_ANGLE)
    inside &= (np.abs(tail[:, 2]) <= CONVERGE_RATE) & (np.abs(tail[:, 3]) <= CONVERGE_RATE)
    print(
        f"samples {len(x)}; max |θ_a| {np.abs(x[:, 1]).max():.3f} rad; "
        f"final θ_p {x[-1, 0]:+.4f}, θ_a {x[-1, 1]:+.4f} rad; "
        f"last second max |θ_a| {np.abs(tail[:, 1]).max():.4f} rad, max |θ̇_a| {np.abs(tail[:, 3]).max():.3f} rad/s; "
        f"inside the band over the last second: {'yes' if inside.all() else 'no'}; raw peak {max(raw):.1f} N·m"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
