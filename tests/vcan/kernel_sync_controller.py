"""A minimal CiA-402 controller on SocketCAN whose SYNC is kernel-timed (``KernelSyncPacer``, CAN_BCM), for
test_vcan_kernel_sync.py. It selects CST, starts the network, enables operation and commands a constant
torque, one RPDO per kernel SYNC, with a heartbeat, until its end:

    python tests/vcan/kernel_sync_controller.py CHANNEL RATE_HZ TORQUE_PERMILLE OVERFLOW END

END: ``kill`` runs until SIGKILLed; ``signal`` until SIGINT/SIGTERM; ``raise:N`` raises inside the loop
after N slots. Except for ``kill``, the pacer is closed in a ``finally`` as ``CyclicLoop.run`` does, the
line ``pacer closed`` is printed, and the process then lingers with its bus still open (so a test can tell
a stopped BCM task from a closed socket) until a second signal or 60 s."""

from __future__ import annotations

import signal
import struct
import sys
import time
from types import FrameType

import can

from acrobot_hil.bus import open_transport
from acrobot_hil.cia import NmtCommand, NmtState, SdoClient, heartbeat_message, nmt_message
from acrobot_hil.runtime.kernel_sync import KernelSyncPacer, kernel_sync_support
from acrobot_hil.runtime.pacer import MonotonicClock, NoHooks

DRIVE, CONTROLLER = 2, 1
RPDO1 = struct.Struct("<Hh")  # controlword, target torque per-mille (the default RPDO1 mapping)


def main(channel: str, rate: float, torque: int, overflow: int, end: str) -> int:
    stop = {"n": 0}

    def on_signal(signum: int, _frame: FrameType | None) -> None:
        stop["n"] += 1

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    tp = open_transport("socketcan", channel)
    start = kernel_sync_support(tp)
    if start is None:
        print("error: no CAN_BCM on this bus", flush=True)
        return 2
    SdoClient(tp, DRIVE, timeout=30.0).write_int(0x6060, 0, "i8", 10)
    tp.send(nmt_message(NmtCommand.START))
    period_ns = round(1e9 / rate)
    # Answer every SYNC however late this process reads it (an emulated CPU is slow): a skipped one would
    # count toward the drive's RPDO watchdog in the healthy phase, which is not what the tests are about.
    pacer = KernelSyncPacer(tp, start, overflow, MonotonicClock(), period_ns, 30.0, max_age_ns=10**12)
    raise_at = int(end.split(":")[1]) if end.startswith("raise:") else -1
    hooks = NoHooks()
    try:
        pacer.start()
        print("pacer running", flush=True)
        k = 0
        while end == "kill" or stop["n"] == 0:
            pacer.next_slot(hooks)
            cw = (0x06, 0x07)[k] if k < 2 else 0x0F
            tp.send(can.Message(arbitration_id=0x200 + DRIVE, data=RPDO1.pack(cw, torque), is_extended_id=False))
            if k % 20 == 0:
                tp.send(heartbeat_message(CONTROLLER, NmtState.OPERATIONAL))
            k += 1
            if k == raise_at:
                raise RuntimeError(f"controller bug at slot {k}")
    except RuntimeError as err:
        print(f"loop ended: {err}", flush=True)
    finally:
        pacer.close()
        print("pacer closed" + (f" (stop failed: {pacer.stop_error})" if pacer.stop_error else ""), flush=True)
    deadline = time.monotonic() + 60.0
    seen = stop["n"]
    while time.monotonic() < deadline and stop["n"] <= seen:
        while tp.recv(0.05) is not None:  # keep the socket drained; the bus stays open meanwhile
            pass
    tp.close()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1], float(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4]), sys.argv[5]))
