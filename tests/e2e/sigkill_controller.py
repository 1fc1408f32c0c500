"""A minimal CiA-402 controller in its own process, for test_controller_sigkill.py: it connects to
the emulator over the benchmark's socket-backed bus (bench/loopback_bus.py), selects CST, starts the
network, enables operation and then commands a constant torque with SYNC and heartbeat until it is
killed. ``python tests/e2e/sigkill_controller.py CHANNEL TORQUE_PERMILLE`` (PYTHONPATH = repo root)."""

from __future__ import annotations

import struct
import sys
import time

import can

from acrobot_hil.bus import CanTransport
from acrobot_hil.cia import NmtCommand, NmtState, SdoClient, heartbeat_message, nmt_message, sync_message
from bench.loopback_bus import LoopbackBus

DRIVE, CONTROLLER = 2, 1
RPDO1 = struct.Struct("<Hh")  # controlword, target torque per-mille (the default RPDO1 mapping)


def main(channel: str, torque: int) -> int:
    tp = CanTransport(LoopbackBus(channel=channel))
    SdoClient(tp, DRIVE, timeout=10.0).write_int(0x6060, 0, "i8", 10)
    tp.send(nmt_message(NmtCommand.START))
    print("started", flush=True)
    k = 0
    while True:  # until SIGKILL: no goodbye, no NMT stop, no torque-off command
        cw = (0x06, 0x07)[k] if k < 2 else 0x0F
        tp.send(can.Message(arbitration_id=0x200 + DRIVE, data=RPDO1.pack(cw, torque), is_extended_id=False))
        tp.send(sync_message())
        if k % 20 == 0:
            tp.send(heartbeat_message(CONTROLLER, NmtState.OPERATIONAL))
        while tp.recv(0.0) is not None:  # keep the socket drained (TPDOs, truth frames)
            pass
        k += 1
        time.sleep(0.001)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1], int(sys.argv[2])))
