"""Scenarios whose bus frames pin the perfect twin (``emulator.twin.kind: perfect``) bit for bit.

``data/perfect_frames.json`` was recorded by ``python tests/firmware_sim/perfect_scenarios.py`` from the
emulator as it was before the realistic twin existed (git c414f7c), where every emulator was "perfect":
the true plant = the config's plant, exact velocities, ideal motor unless configured. Each scenario is
a fixed command sequence on the manual-clock rig; what is pinned is a digest of every frame the master
received at each SYNC (COB-ID and data), so a mismatch names the first cycle that differs.
"""

from __future__ import annotations

import hashlib
import json
import math
from pathlib import Path
from typing import Any

import can
from fwsim_rig import Rig, make_config

DATA = Path(__file__).parent / "data" / "perfect_frames.json"
CYCLES = 300

_PLANT = {
    "l_p": 0.75,
    "l_a": 0.5,
    "m_p": 7.0,
    "m_a": 8.0,
    "com_p": 0.7,
    "inertia_a": 0.01,
    "friction": {"viscous_p": 0.05, "viscous_a": 0.1, "coulomb_a": 0.2},
}
_COMMON: dict[str, Any] = {
    "plant": _PLANT,
    "bus": {"rpdo_timeout_cycles": 1000},
    "sim": {"initial": {"theta_p": 0.1, "theta_a": -0.2, "omega_p": 0.3}},
}
SCENARIOS: dict[str, dict[str, Any]] = {
    # lockstep, ideal motor, a tip push in the middle: the path through dynamics.advance and the pushed path
    "lockstep": _COMMON
    | {"emulator": {"twin": {"kind": "perfect"}, "disturbances": [{"t_start": 0.1, "t_end": 0.15, "fx": 20.0}]}},
    # lockstep with an explicit motor lag and current limit: the per-sub-step motor path
    "lockstep_lag": _COMMON
    | {"emulator": {"twin": {"kind": "perfect"}, "motor": {"torque_time_constant": 0.002, "current_limit": 30.0}}},
    # wall clock on the manual clock, SYNCs jittered around 1 ms: the tick grid computed ahead
    "wall": _COMMON | {"emulator": {"twin": {"kind": "perfect"}, "clock": "wall"}},
}


def _digest(frames: list[can.Message]) -> str:
    h = hashlib.sha256()
    for f in frames:
        h.update(f.arbitration_id.to_bytes(2, "little") + bytes([len(f.data)]) + bytes(f.data))
    return h.hexdigest()[:16]


def run_scenario(sections: dict[str, Any]) -> list[str]:
    """Per-SYNC digests of the frames the master receives over ``CYCLES`` cycles after enabling."""
    cfg = make_config(**sections)
    rig = Rig(cfg)
    out = []
    try:
        rig.enable()
        wall = cfg.emulator.clock == "wall"
        for k in range(CYCLES):
            raw = round(400 * math.sin(0.05 * k) + 100 * math.cos(0.31 * k))  # per-mille; fixed sequence
            rig.rpdo(0x0F, raw)
            if wall:
                rig.advance(0.001 + 1e-4 * math.sin(0.7 * k))  # jittered arrival of the next SYNC
            out.append(_digest(rig.sync()))
    finally:
        rig.close()
    return out


def record() -> None:
    DATA.write_text(json.dumps({name: run_scenario(s) for name, s in SCENARIOS.items()}, indent=0) + "\n")


if __name__ == "__main__":
    record()
