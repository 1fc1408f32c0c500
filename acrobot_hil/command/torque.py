"""N·m ↔ the drive's torque unit: per mille of rated torque (CiA-402 0x6071/0x6077/0x6072).

The unit is CiA-402's, so its one implementation lives with the other bus units (``cia/scaling.py``); the
command side names it here, where the RPDO encoder and the run's checks import it from."""

from __future__ import annotations

from acrobot_hil.cia.scaling import INT16_MAX, INT16_MIN, TorqueScale

__all__ = ["INT16_MAX", "INT16_MIN", "TorqueScale"]
