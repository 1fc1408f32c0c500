"""The cyclic path's optimisations change no result: a 2 s lockstep run of the default config commands the
same torques, bit for bit, as the code path committed before them (ce8e0e1).

``DIGEST`` is the SHA-256 of the run's commanded torques (``/acrobot/command``: ``tau_a``, what the RPDO
carries, and ``tau_raw``, the law's output before the clamp, as float64 in cycle order), measured on the
committed tree (``git archive ce8e0e1``) with this test's own ``torque_digest``:

    PYTHONPATH=<that tree> .venv/bin/python -c 'import sys; sys.path.insert(0, "tests/runtime"); \
        import test_torque_series as t; print(t.torque_digest(__import__("pathlib").Path("/tmp/d.mcap")))'

The run is deterministic (lockstep, seeded twin) and every figure in it is IEEE arithmetic and libm, so the
digest moves with any change to the law, the filter, the decode or the clamp, and with nothing else. Another
libm (another platform) may move it too; then rerun the line above on both trees and compare them.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np
from rt_helpers import paper_config, run

from acrobot_hil.recorder import topics

DIGEST = "cc91060352994b8db1c00be972ada8dab381dfd3971946d000bd3ba5c3c6655d"
CYCLES = 2000


def torque_series(path: Path) -> np.ndarray:
    """(tau_a, tau_raw) per cycle of the RUN phase of a 2 s lockstep run of configs/paper.yaml."""
    cfg = paper_config(runtime={"duration": CYCLES * 1e-3})
    out, logs = run(cfg, path)
    assert out.exit_code == 0, out.message
    assert out.result is not None and out.result.run_cycles == CYCLES
    rows = [(m["tau_a"], m["tau_raw"]) for _, m in logs[topics.COMMAND]][:CYCLES]
    return np.array(rows, dtype=np.float64)


def torque_digest(path: Path) -> str:
    return hashlib.sha256(torque_series(path).tobytes()).hexdigest()


def test_lockstep_torques_are_those_of_the_committed_path(tmp_path: Path) -> None:
    series = torque_series(tmp_path / "run.mcap")
    assert series.shape == (CYCLES, 2)
    # Not a trivial series: the law drives the Acrobot up from Fig. 3's start, far from zero torque.
    assert np.all(np.isfinite(series)) and np.ptp(series[:, 0]) > 10.0
    assert hashlib.sha256(series.tobytes()).hexdigest() == DIGEST
