"""The command side: controlword + torque in N·m → the drive's RPDO."""

from acrobot_hil.command.rpdo import RpdoEncoder
from acrobot_hil.command.torque import TorqueScale

__all__ = ["RpdoEncoder", "TorqueScale"]
