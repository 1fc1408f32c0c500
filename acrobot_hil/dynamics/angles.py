"""The one angle wrap of the package (the loop, the sweeps, the success criterion and the sysid excitation use it)."""

from __future__ import annotations

import math
from typing import Any

_TWO_PI = 2.0 * math.pi


def wrap_angle(a: Any) -> Any:
    """Angle(s) wrapped to [−π, π) by floor modulo: plain arithmetic, so it serves a float or a numpy array.

    Only for angles that are physically periodic (θ_p, θ_s, a controller's error): the active angle θ_a is
    judged UNWRAPPED by the success criterion (``closedloop.success``), as a full elbow turn is a failure.
    """
    return (a + math.pi) % _TWO_PI - math.pi
