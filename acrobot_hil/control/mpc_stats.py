"""The MPC's solver bookkeeping, in a module of its own so reporting code needs no CasADi."""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass
class MpcStats:
    """Solver bookkeeping, so a run can say how the optimiser kept up."""

    background: bool = False  # solved in the worker thread (mpc.solve: background)
    solves: int = 0
    failed: int = 0  # non-finite result; the previous plan was kept
    skipped: int = 0  # background: a re-plan instant came while the last solve was still running
    solve_time_max: float = 0.0
    solve_times: list[float] = field(default_factory=list)
