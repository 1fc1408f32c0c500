"""Ground-truth frames: the one codec of the emulator's truth, used by both ends of the bus.

After the TPDOs of each SYNC the emulator (``firmware_sim``) sends the TRUE plant state, never the
measurement, on three COB-IDs outside the CANopen ranges this network uses:

  0x7A0  θ_p, θ_a            float32, float32 (rad)
  0x7A1  ω_p, ω_a            float32, float32 (rad/s)
  0x7A2  τ applied, SYNC k   float32 (N·m, at the joint), uint32 (SYNCs received, mod 2^32)

The controller never feeds them to its control law (``runtime.feedback`` routes them to the log
only); the capture importer and the tests decode them with the same structs. ``Truth`` is the one type of a
SYNC's ground truth at both ends: the emulator builds one per SYNC, the controller's frame router fills
one from the frames.
"""

from __future__ import annotations

import struct
from collections.abc import Mapping
from dataclasses import dataclass

from acrobot_hil.cia.cob import TRUTH_COB_ID_BASE

TRUTH_ANGLES_COB_ID = TRUTH_COB_ID_BASE
TRUTH_RATES_COB_ID = TRUTH_COB_ID_BASE + 1
TRUTH_TAU_COB_ID = TRUTH_COB_ID_BASE + 2
TRUTH_PAIR = struct.Struct("<ff")  # 0x7A0 and 0x7A1: two float32
TRUTH_TAU = struct.Struct("<fL")  # 0x7A2: float32 torque, uint32 SYNC count


@dataclass(slots=True)
class Truth:
    """One SYNC's ground truth: joint state (rad, rad/s), the torque applied over the cycle that ended at
    the SYNC (N·m at the joint, ripple included), the SYNC count, and the plant time (s).

    Mutable, because the controller's router completes one in place, frame by frame (no allocation per
    cycle); the emulator makes a new one per SYNC. From the frames the values have float32 precision, the
    count is mod 2^32, and ``t`` is None: the frames do not carry the plant time.
    """

    theta_p: float = 0.0
    theta_a: float = 0.0
    omega_p: float = 0.0
    omega_a: float = 0.0
    tau: float = 0.0
    sync_count: int = 0
    t: float | None = None


def is_truth_cob_id(cob_id: int) -> bool:
    return TRUTH_ANGLES_COB_ID <= cob_id <= TRUTH_TAU_COB_ID


def encode_truth(
    theta_p: float, theta_a: float, omega_p: float, omega_a: float, tau: float, sync: int
) -> tuple[tuple[int, bytes], tuple[int, bytes], tuple[int, bytes]]:
    """The three (COB-ID, payload) pairs of one SYNC's truth, in the order they are sent."""
    return (
        (TRUTH_ANGLES_COB_ID, TRUTH_PAIR.pack(theta_p, theta_a)),
        (TRUTH_RATES_COB_ID, TRUTH_PAIR.pack(omega_p, omega_a)),
        (TRUTH_TAU_COB_ID, TRUTH_TAU.pack(tau, sync & 0xFFFFFFFF)),
    )


def decode_truth(frames: Mapping[int, bytes]) -> Truth | None:
    """The truth from its three frames keyed by COB-ID; None if one is missing or has the wrong length."""
    try:
        tp, ta = TRUTH_PAIR.unpack(frames[TRUTH_ANGLES_COB_ID])
        wp, wa = TRUTH_PAIR.unpack(frames[TRUTH_RATES_COB_ID])
        tau, sync = TRUTH_TAU.unpack(frames[TRUTH_TAU_COB_ID])
    except (KeyError, struct.error):
        return None
    return Truth(tp, ta, wp, wa, tau, sync)
