"""The base every config section derives from, in a module of its own so that section modules
imported by ``models.py`` (lqr_integral, mpc) can use it without an import cycle."""

from __future__ import annotations

from typing import Annotated

from pydantic import BaseModel, ConfigDict, Field

NonNegFloat = Annotated[float, Field(ge=0.0)]

# Upper bounds on what a config may ask for. Each keeps the work, and the memory that grows with
# it, bounded by something a person would type: without them `runtime.duration: 1e7` sized a
# 74 GiB buffer and a huge timeout waits forever on a node that is not there.
MAX_RUN_DURATION = 86_400.0
"""Longest balance phase of `acrobot-hil run` (s): 24 h (per-cycle timing stats grow ~25 B/cycle)."""
MAX_SIM_DURATION = 3_600.0
"""Longest offline simulation (s): 1 h, as `acrobot-hil roa --duration` (every sample is kept)."""
MAX_TIMEOUT = 60.0
"""Longest wait of any one boot/SDO/state/stop timeout (s)."""
MAX_CYCLES = 65_535
"""Largest count of cycles in a timeout or ramp (the u16 range of CiA-301 counters such as 0x1400:05)."""


class StrictModel(BaseModel):
    """Base for every config section: unknown keys are errors, values are frozen.

    ``allow_inf_nan=False`` rejects NaN and ±inf in every float of every section (nested models,
    Optional, tuple items): an infinite ``limits.torque`` or a NaN gain would otherwise validate and
    silently switch a clamp or an envelope check off (every comparison with NaN is False).
    """

    model_config = ConfigDict(extra="forbid", frozen=True, validate_default=True, allow_inf_nan=False)
