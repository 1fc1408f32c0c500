"""firmware_sim: the other side of the bus - an emulated CiA 402 drive and CiA 406 encoder with the Acrobot behind them.

In-process use::

    from firmware_sim import Emulator
    emu = Emulator(cfg, transport)   # transport: acrobot_hil.bus.Transport
    emu.start() ... emu.stop()       # own thread; or drive process_frame()/poll()/step() yourself

Command line: ``firmware-sim --help``.
"""

from firmware_sim.emulator import Emulator, EmulatorCounters, Truth, decode_truth

__all__ = ["Emulator", "EmulatorCounters", "Truth", "decode_truth"]
