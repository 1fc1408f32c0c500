"""The controlled stop, run inside the cyclic loop: zero torque → quick stop → disable.

SYNC keeps running while the drive stops, so the drive's own watchdogs never
fire during an orderly stop. Each phase waits for the statusword to confirm it,
but never longer than ``stop_timeout``: a drive that no longer answers is still
sent the whole sequence. The caller then sends NMT pre-operational.
"""

from __future__ import annotations

import math
from enum import Enum

from acrobot_hil.cia import CONTROLWORD, Command, State

CW_ENABLE = CONTROLWORD[Command.ENABLE_OPERATION]
CW_QUICK_STOP = CONTROLWORD[Command.QUICK_STOP]
CW_DISABLE = CONTROLWORD[Command.DISABLE_VOLTAGE]


class Phase(Enum):
    RUN = "run"
    TORQUE_OFF = "torque_off"
    QUICK_STOP = "quick_stop"
    DISABLE = "disable"
    DONE = "done"


_QUICK_STOP_DONE = (State.QUICK_STOP_ACTIVE, State.SWITCH_ON_DISABLED, State.FAULT)
_DISABLED = (State.SWITCH_ON_DISABLED, State.FAULT, State.NOT_READY_TO_SWITCH_ON)


class StopSequence:
    """Yields (controlword, torque) per cycle until the drive is disabled."""

    def __init__(self, torque_off_cycles: int, timeout_cycles: int) -> None:
        self.torque_off_cycles = torque_off_cycles
        self.timeout_cycles = max(1, timeout_cycles)
        self.phase = Phase.RUN
        self._n = 0
        self.history: list[tuple[Phase, int]] = []  # (phase entered, cycle)

    def begin(self, cycle: int, drive_state: State | None, urgent: bool = False) -> None:
        if self.phase is not Phase.RUN:
            return
        faulted = drive_state in (State.FAULT, State.FAULT_REACTION_ACTIVE)
        # A faulted drive has already removed the torque itself: go straight to disabling it.
        self._enter(Phase.DISABLE if faulted else Phase.TORQUE_OFF, cycle)
        if urgent:
            self.timeout_cycles = 1

    def _enter(self, phase: Phase, cycle: int) -> None:
        self.phase = phase
        self._n = 0
        self.history.append((phase, cycle))

    def step(self, cycle: int, drive_state: State | None, urgent: bool = False) -> tuple[int, float]:
        """The command for this cycle; advances the phase from what the drive last reported."""
        if urgent:
            self.timeout_cycles = 1
            self.torque_off_cycles = min(self.torque_off_cycles, 1)
        self._n += 1
        if self.phase is Phase.TORQUE_OFF:
            if self._n >= self.torque_off_cycles:
                self._enter(Phase.QUICK_STOP, cycle + 1)
            return CW_ENABLE, 0.0
        if self.phase is Phase.QUICK_STOP:
            if drive_state in _QUICK_STOP_DONE or self._n >= self.timeout_cycles:
                self._enter(Phase.DISABLE, cycle + 1)
            return CW_QUICK_STOP, 0.0
        if self.phase is Phase.DISABLE:
            if (drive_state in _DISABLED and self._n >= 2) or self._n >= self.timeout_cycles:
                self._enter(Phase.DONE, cycle + 1)
            return CW_DISABLE, 0.0
        return CW_DISABLE, 0.0

    @staticmethod
    def cycles_for(seconds: float, period: float) -> int:
        return max(1, math.ceil(seconds / period))
