"""A controller that dies mid-run (as after SIGKILL: no SYNC, no RPDO, no heartbeat, no goodbye)
always leaves the drive with torque zero, an EMCY on the bus and the 0x6007-selected state,
in both clock modes, with the emulator running in its own thread on the wall clock."""

from __future__ import annotations

import itertools
import threading
import time

import can
import pytest
from fwsim_rig import DRIVE, RPDO1_FMT, make_config

from acrobot_hil.bus import CanTransport
from acrobot_hil.cia import (
    EmcyCode,
    NmtCommand,
    NmtState,
    SdoClient,
    State,
    decode_emcy,
    heartbeat_message,
    nmt_message,
    sync_message,
)
from firmware_sim import Emulator

_ids = itertools.count()


@pytest.mark.parametrize("clock", ["lockstep", "wall"])
def test_dead_controller_ends_in_torque_zero(clock: str) -> None:
    cfg = make_config(
        # Generous cycle watchdogs so a stall of this shared machine cannot trip the healthy phase.
        bus={"heartbeat_consumer_ms": 200, "sync_timeout_cycles": 150, "rpdo_timeout_cycles": 150},
        emulator={"clock": clock, "lockstep_sync_timeout_s": 0.3, "abort_connection_option": 1},
    )
    ch = f"fwsim-death-{next(_ids)}"
    emu_tp = CanTransport(can.Bus(interface="virtual", channel=ch))
    master = CanTransport(can.Bus(interface="virtual", channel=ch))
    emu = Emulator(cfg, emu_tp)
    emcys: list[int] = []
    try:
        emu.start()
        SdoClient(master, DRIVE, timeout=2.0).write_int(0x6060, 0, "i8", 10)
        master.send(nmt_message(NmtCommand.START))
        alive = threading.Event()
        alive.set()

        def controller() -> None:
            k = 0
            while alive.is_set():
                cw = (0x06, 0x07)[k] if k < 2 else 0x0F
                master.send(can.Message(arbitration_id=0x202, data=RPDO1_FMT.pack(cw, 300), is_extended_id=False))
                master.send(sync_message())
                if k % 20 == 0:
                    master.send(heartbeat_message(1, NmtState.OPERATIONAL))
                k += 1
                time.sleep(0.001)

        t = threading.Thread(target=controller, daemon=True)
        t.start()
        deadline = time.monotonic() + 10.0
        while emu.drive.state is not State.OPERATION_ENABLED or emu.motor.torque == 0.0:
            assert time.monotonic() < deadline, "drive never enabled"
            time.sleep(0.005)
        alive.clear()  # the controller dies: nothing more from it, ever
        t.join(timeout=5.0)
        deadline = time.monotonic() + 10.0
        while emu.drive.state is not State.FAULT:
            assert time.monotonic() < deadline, f"drive still {emu.drive.state} after the controller died"
            time.sleep(0.005)
        end = time.monotonic() + 10.0
        while time.monotonic() < end:  # drain everything the drive sent (bounded)
            msg = master.recv(0.1)
            if msg is None:
                break
            if msg.arbitration_id == 0x80 + DRIVE:
                e = decode_emcy(bytes(msg.data))
                assert e is not None
                emcys.append(e.code)
        assert emu.motor.torque == 0.0 and emu.drive.demand == 0.0
        assert set(emcys) & {EmcyCode.SYNC_CONTROLLER, EmcyCode.HEARTBEAT, EmcyCode.RPDO_TIMEOUT}
        assert emu.counters.internal_errors == 0
    finally:
        emu.stop()
        emu_tp.close()
        master.close()
