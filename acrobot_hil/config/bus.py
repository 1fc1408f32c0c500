"""CAN bus and CANopen network settings shared by the controller and the emulator.

Units on the bus are documented in ``acrobot_hil.cia.scaling``; every value
here is joint-side (the drive applies its own gear and position factor).
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path
from typing import Annotated, Literal

from pydantic import Field, PositiveFloat, field_validator, model_validator

from acrobot_hil.cia.pdo import parse_entry_spec
from acrobot_hil.config.base import StrictModel

NodeId = Annotated[int, Field(ge=1, le=127)]
PdoSpec = tuple[str, ...]


class PdoLayout(StrictModel):
    """Mapped objects per PDO, in payload order, as ``"0xINDEX[:SUB]"`` (data types come from the EDS).

    Defaults (8 bytes at most each):
      drive RPDO1   0x6040 controlword u16 + 0x6071 target torque i16 (per-mille)        4 bytes
      drive TPDO1   0x6041 statusword u16 + 0x6064 position i32 (counts) + 0x6077 torque i16  8 bytes
      drive TPDO2   0x606C velocity i32 (counts/s) + 0x6061 mode display i8            5 bytes
      encoder TPDO1 0x6004 position u32 (counts) + 0x6030:01 speed i32 (counts/s)     8 bytes
    """

    drive_rpdo1: PdoSpec = ("0x6040", "0x6071")
    drive_tpdo1: PdoSpec = ("0x6041", "0x6064", "0x6077")
    drive_tpdo2: PdoSpec = ("0x606C", "0x6061")
    encoder_tpdo1: PdoSpec = ("0x6004", "0x6030:01")

    @field_validator("drive_rpdo1", "drive_tpdo1", "drive_tpdo2", "encoder_tpdo1")
    @classmethod
    def _specs(cls, v: PdoSpec) -> PdoSpec:
        if len(v) > 8:
            raise ValueError("a PDO maps at most 8 objects")
        for spec in v:
            parse_entry_spec(spec)
        return v


class BusConfig(StrictModel):
    interface: str = Field(default="virtual", description="python-can interface (socketcan, virtual, pcan, ...).")
    channel: str = Field(default="acrobot", description="python-can channel (vcan0, can0, PCAN_USBBUS1, ...).")
    bitrate: int | None = Field(default=1_000_000, gt=0, description="Bit rate (bit/s); ignored by virtual/socketcan.")
    wire_time: bool = Field(
        default=True,
        description="Built-in emulator: each frame takes its length in bits at bitrate on the virtual bus "
        "(acrobot-wire, arbitration by id); false = python-can's virtual bus, no wire time.",
    )
    cycle_rate: PositiveFloat = Field(default=1000.0, description="SYNC / control rate (Hz); 0x1006 = 1e6/rate µs.")
    controller_node_id: NodeId = Field(default=1, description="Node id of the controller (its heartbeat).")
    drive_node_id: NodeId = 2
    encoder_node_id: NodeId = 3
    heartbeat_producer_ms: int = Field(default=100, ge=0, le=65535, description="0x1017 of every node (ms).")
    heartbeat_consumer_ms: int = Field(
        default=300, ge=0, le=65535, description="Heartbeat timeout (ms): 0x1016 of the drive, and the controller's."
    )
    rpdo_timeout_cycles: int = Field(
        default=10, ge=1, le=65535, description="Drive faults after this many SYNC cycles without an RPDO (0x1400:05)."
    )
    sync_timeout_cycles: int = Field(
        default=50,
        ge=1,
        le=65535,
        description="Drive faults after this many cycle periods without a SYNC (wall clock).",
    )
    sync_counter_overflow: int = Field(default=0, ge=0, le=240, description="0x1019: 0 = SYNC without counter.")
    sync_source: Literal["auto", "user", "kernel"] = Field(
        default="user",
        description="Who times SYNC on a wall-clock run: kernel = CAN_BCM (socketcan only), user = the loop; "
        "auto = kernel where the interface has it. Lockstep always sends SYNC from the loop. Default user: "
        "in the qemu/TCG VM only 36-43 % of the BCM task's SYNCs arrived (docs/loop-limits.md), so kernel "
        "SYNC is opt-in until its period is measured on real hardware.",
    )
    drive_counts_per_rev: int = Field(default=131072, gt=0, description="0x6064 counts per joint revolution.")
    encoder_counts_per_rev: int = Field(default=65536, gt=0, description="Encoder 0x6001 counts per revolution.")
    rated_torque: PositiveFloat = Field(default=100.0, description="0x6076 rated torque at the joint (N·m).")
    max_torque_permille: int = Field(default=5000, ge=0, le=32767, description="0x6072 (per-mille of rated).")
    pdo: PdoLayout = PdoLayout()
    drive_eds: str | None = Field(default=None, description="Drive EDS path; None = the shipped drive.eds.")
    encoder_eds: str | None = Field(default=None, description="Encoder EDS path; None = the shipped encoder.eds.")

    @model_validator(mode="after")
    def _consistent(self) -> BusConfig:
        ids = [self.controller_node_id, self.drive_node_id, self.encoder_node_id]
        if len(set(ids)) != 3:
            raise ValueError(f"controller, drive and encoder node ids must differ, got {ids}")
        period_us = 1e6 / self.cycle_rate
        if abs(period_us - round(period_us)) > 1e-6 or round(period_us) < 1:
            raise ValueError(f"cycle period 1/{self.cycle_rate} Hz must be a whole number of µs (0x1006)")
        if self.sync_counter_overflow == 1:
            raise ValueError("sync_counter_overflow must be 0 or 2..240")
        # 0x1400:05 (the drive's RPDO event timer) is u16 ms: a longer deadline cannot be written.
        if self.rpdo_timeout_cycles * period_us > 65_535_000:
            raise ValueError(
                f"rpdo_timeout_cycles × cycle period must be at most 65535 ms (0x1400:05), "
                f"got {self.rpdo_timeout_cycles} cycles"
            )
        return self

    @property
    def cycle_period(self) -> float:
        """Communication cycle period (s)."""
        return round(1e6 / self.cycle_rate) * 1e-6

    @property
    def cycle_period_us(self) -> int:
        return round(1e6 / self.cycle_rate)

    def eds_path(self, kind: Literal["drive", "encoder"]) -> Path:
        """The EDS to load for the drive or the encoder (configured path, else the shipped file)."""
        configured = self.drive_eds if kind == "drive" else self.encoder_eds
        if configured is not None:
            return Path(configured)
        return Path(str(resources.files("acrobot_hil.cia") / "eds" / f"{kind}.eds"))
