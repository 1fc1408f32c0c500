"""Synchronous test rig: an Emulator and a master on one python-can virtual bus, with a manual clock.

Nothing here runs a thread: ``Rig.send`` puts a real frame on the bus, then lets the emulator
process everything pending, so every test is deterministic and its timing is counted in cycles
or in manual-clock seconds, never measured.
"""

from __future__ import annotations

import itertools
import struct
from typing import Any

import can

from acrobot_hil.bus import CanTransport, Transport
from acrobot_hil.cia import (
    CONTROLWORD,
    Command,
    NmtCommand,
    SdoClient,
    decode_emcy,
    nmt_message,
    sync_message,
)
from acrobot_hil.config.models import AcrobotConfig
from firmware_sim import Emulator
from firmware_sim.clock import WallClock
from firmware_sim.ticks import TickIntegrator

_ids = itertools.count()

DRIVE, ENCODER, MASTER = 2, 3, 1
TPDO1_FMT = struct.Struct("<Hlh")  # statusword, position counts, torque per-mille
TPDO2_FMT = struct.Struct("<lb")  # velocity counts/s, mode display
ENC_FMT = struct.Struct("<Ll")  # position counts (u32), speed counts/s
RPDO1_FMT = struct.Struct("<Hh")  # controlword, target torque per-mille


def make_config(**sections: Any) -> AcrobotConfig:
    """An AcrobotConfig with ``bus``/``emulator``/... sections given as dicts (validated)."""
    return AcrobotConfig.model_validate(sections)


class ManualClock:
    def __init__(self, t: float = 100.0) -> None:
        self.t = t

    def __call__(self) -> float:
        return self.t


class _RigTransport(Transport):
    """The master's view for ``SdoClient``: each receive first lets the emulator work."""

    def __init__(self, rig: Rig) -> None:
        super().__init__()
        self.rig = rig

    def _send(self, msg: can.Message) -> None:
        self.rig.master.send(msg)

    def _recv(self, timeout: float) -> can.Message | None:
        self.rig.pump(collect=False)
        return self.rig.master.recv(0.0)

    def _close(self) -> None:
        pass


class Rig:
    def __init__(self, cfg: AcrobotConfig | None = None, boot: bool = True, idle: bool = True) -> None:
        self.cfg = cfg or make_config()
        self.idle = idle  # False: an emulator with no idle time, so nothing is computed ahead
        self.channel = f"fwsim-test-{next(_ids)}"
        self.emu_tp = CanTransport(can.Bus(interface="virtual", channel=self.channel))
        self.master = CanTransport(can.Bus(interface="virtual", channel=self.channel))
        self.clock = ManualClock()
        self.emu = Emulator(self.cfg, self.emu_tp, clock=self.clock)
        self.rx: list[can.Message] = []
        self.boot_frames: list[can.Message] = []
        if boot:
            self.emu.boot()
            self.pump()
            self.boot_frames = self.take()

    def close(self) -> None:
        self.emu.stop()
        self.emu_tp.close()
        self.master.close()

    # ---- frames -------------------------------------------------------------------------------------------
    def pump(self, collect: bool = True) -> None:
        for _ in range(100000):  # bounded: the emulator never produces frames on its own without input
            if self.idle:
                if not self.emu.step(0.0):
                    break
            elif (msg := self.emu_tp.recv(0.0)) is not None:
                self.emu.process_frame(msg)
                self.emu.poll()
            else:
                break
        for _ in range(1_000_000 if self.idle else 0):  # idle time: the wall-clock plant computed ahead
            if not self.emu.idle(budget_s=1.0):
                break
        if collect:
            while (m := self.master.recv(0.0)) is not None:
                self.rx.append(m)

    def send(self, msg: can.Message) -> None:
        self.master.send(msg)
        self.pump()

    def raw(self, can_id: int, data: bytes, **kw: Any) -> None:
        self.send(can.Message(arbitration_id=can_id, data=data, is_extended_id=kw.pop("is_extended_id", False), **kw))

    def take(self) -> list[can.Message]:
        out, self.rx = self.rx, []
        return out

    def advance(self, dt: float, steps: int = 1) -> None:
        for _ in range(steps):
            self.clock.t += dt / steps
            self.pump()

    def sync(self, counter: int | None = None) -> list[can.Message]:
        self.send(sync_message(counter))
        return self.take()

    def nmt(self, command: NmtCommand, node: int = 0) -> list[can.Message]:
        self.send(nmt_message(command, node))
        return self.take()

    def sdo(self, node: int = DRIVE) -> SdoClient:
        return SdoClient(_RigTransport(self), node, timeout=0.05, on_other=self.rx.append)

    def rpdo(self, controlword: int, torque: int = 0) -> None:
        self.raw(0x200 + DRIVE, RPDO1_FMT.pack(controlword, torque))

    # ---- bring-up -----------------------------------------------------------------------------------------
    def enable(self) -> list[can.Message]:
        """NMT start, CST mode, shutdown → switch on → enable operation through RPDO1 + SYNC."""
        self.nmt(NmtCommand.START)
        self.sdo().write_int(0x6060, 0, "i8", 10)
        for cmd in (Command.SHUTDOWN, Command.SWITCH_ON, Command.ENABLE_OPERATION):
            self.rpdo(CONTROLWORD[cmd])
            frames = self.sync()
        return frames


def wall_ticks(emu: Emulator) -> TickIntegrator:
    """The wall clock's tick grid (a wall-mode emulator only)."""
    assert isinstance(emu.plant_clock, WallClock)
    return emu.plant_clock.ticks


def by_id(frames: list[can.Message], can_id: int) -> list[can.Message]:
    return [f for f in frames if f.arbitration_id == can_id]


def tpdo1(frames: list[can.Message]) -> tuple[int, int, int] | None:
    got = by_id(frames, 0x180 + DRIVE)
    return None if not got else tuple(TPDO1_FMT.unpack(bytes(got[-1].data)))


def emcy_codes(frames: list[can.Message], node: int = DRIVE) -> list[int]:
    out = []
    for f in by_id(frames, 0x80 + node):
        e = decode_emcy(bytes(f.data))
        assert e is not None
        out.append(e.code)
    return out
