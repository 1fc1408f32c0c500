"""Settings of the real-time controller service (`acrobot-hil run`).

Bus-level facts (node ids, PDO layout, counts per revolution, rated torque,
heartbeat times) live in the bus section; this section holds what only the
controller side decides: pacing, boot timeouts, safety reaction timing, joint
calibration and real-time scheduling.
"""

from __future__ import annotations

import math
from typing import Literal

from pydantic import Field, PositiveFloat, model_validator

from acrobot_hil.config.base import MAX_CYCLES, MAX_RUN_DURATION, MAX_TIMEOUT, StrictModel


class JointCalibration(StrictModel):
    """Maps one encoder's counts to the model's joint angle.

    θ = sign · counts · 2π / counts_per_rev − offset, ω = sign · counts_per_s · 2π / counts_per_rev.
    ``offset`` is what the (signed) encoder reads when the joint is at the model's zero,
    which is exactly the number `acrobot-hil run --dry-run` shows at the upright.
    """

    sign: Literal[1, -1] = 1
    offset: float = Field(default=0.0, description="Signed encoder reading at the joint's zero (rad).")
    offset_deg: float | None = Field(default=None, description="Same as offset, in degrees.")

    @model_validator(mode="after")
    def _resolve_degrees(self) -> JointCalibration:
        if self.offset_deg is not None:
            object.__setattr__(self, "offset", math.radians(self.offset_deg))
            object.__setattr__(self, "offset_deg", None)
        return self


class Scheduling(StrictModel):
    """Real-time setup of the loop thread; each part falls back with one warning when not permitted."""

    realtime: bool = Field(default=True, description="Try SCHED_FIFO, mlockall, a frozen GC and CPU affinity.")
    priority: int = Field(default=80, ge=1, le=99, description="SCHED_FIFO priority of the loop thread.")
    cpu: int | None = Field(default=None, ge=0, description="CPU to pin the loop thread to; None = leave as is.")
    lock_memory: bool = True
    freeze_gc: bool = True
    spin: float = Field(
        default=0.0,
        ge=0.0,
        le=0.001,
        description="Busy-wait this long (s) before each deadline instead of sleeping (costs CPU).",
    )
    poll_tpdos: bool = Field(
        default=False,
        description="Busy-poll the bus for the cycle's TPDOs instead of blocking in the kernel: saves the "
        "thread's wake-up (tens of µs) but spins a core for the wait; for a loop pinned to its own CPU.",
    )


class RuntimeConfig(StrictModel):
    duration: float = Field(
        default=10.0, gt=0.0, le=MAX_RUN_DURATION, description="Length of the balance phase (s), at most 24 h."
    )
    pacing: Literal["auto", "wall", "lockstep"] = Field(
        default="auto",
        description="auto: the built-in emulator's clock (emulator.clock), wall clock on a real bus; "
        "lockstep: one cycle as soon as the previous one's TPDOs are in (emulator in lockstep only).",
    )
    boot_timeout: float = Field(default=2.0, gt=0.0, le=MAX_TIMEOUT, description="Wait for each node's boot-up (s).")
    sdo_timeout: float = Field(default=0.5, gt=0.0, le=MAX_TIMEOUT, description="Wait for each SDO response (s).")
    state_timeout: float = Field(
        default=1.0, gt=0.0, le=MAX_TIMEOUT, description="Wait for each CiA-402 transition (s)."
    )
    tpdo_wait: float = Field(
        default=0.6,
        gt=0.0,
        lt=1.0,
        description="Wall clock: fraction of the period to wait for the TPDOs after SYNC.",
    )
    lockstep_tpdo_wait: float = Field(
        default=1.0,
        gt=0.0,
        le=MAX_TIMEOUT,
        description="Lockstep: wait for the first TPDO after SYNC (s); also the wait while stopping.",
    )
    lockstep_tpdo_gap: float = Field(
        default=0.5,
        gt=0.0,
        le=MAX_TIMEOUT,
        description="Lockstep: once one TPDO of a SYNC is in, wait at most this long (s) for the others "
        "(the nodes send them in one burst, so a longer gap means a lost frame). Long enough to ride "
        "out a stall of a loaded machine, which would otherwise break lockstep's determinism.",
    )
    max_angle_step: PositiveFloat = Field(
        default=0.05,
        description="Plausibility: largest change (rad) of a joint angle in one cycle beyond what its rate "
        "explains; a larger jump is an encoder glitch, and the sample is not used.",
    )
    tpdo_timeout_cycles: int = Field(
        default=3,
        ge=1,
        description="Consecutive cycles without a fresh TPDO from a node before a quick stop.",
    )
    max_consecutive_misses: int = Field(
        default=50, ge=1, description="Consecutive missed deadlines before a quick stop."
    )
    torque_off_cycles: int = Field(
        # Bounded: the run only ends after these cycles, and the loop's buffers grow with them.
        default=5,
        ge=1,
        le=MAX_CYCLES,
        description="Cycles of zero torque before the quick stop.",
    )
    stop_timeout: float = Field(
        default=0.5, gt=0.0, le=MAX_TIMEOUT, description="Wait for the drive to leave Operation enabled (s)."
    )
    proximal: JointCalibration = JointCalibration()
    active: JointCalibration = JointCalibration()
    scheduling: Scheduling = Scheduling()
    status_rate_hz: PositiveFloat = Field(default=10.0, description="Refresh rate of the live status line.")
    log_frames: bool = Field(default=True, description="Log every CAN frame to /can/frames.")
