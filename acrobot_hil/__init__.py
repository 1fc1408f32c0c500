"""acrobot-hil: hardware-in-the-loop balance control of an Acrobot over CANopen."""

__version__ = "0.1.0"
