"""The one angle wrap of the package (the loop, the sweeps, the success criterion, the laws and the sysid
excitation use it), in its three call forms.

Two roundings, on purpose: :func:`wrap_angle_exact` (floats, the scalar laws' 1 kHz path) is IEEE
``remainder``, which is exact (no rounding at all: an angle already in range comes back unchanged, bit for
bit); :func:`wrap_angle` and :func:`wrap_angle_array` are floor modulo ``(a + π) mod 2π − π``, which numpy
vectorises but which rounds ``a + π`` (an error up to ½ ulp(π) ≈ 2.2e-16 rad). Each law keeps the form it
always had, so its torques stay bit for bit; the two agree to that last bit.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

_TWO_PI = 2.0 * math.pi


def wrap_angle(a: Any) -> Any:
    """Angle(s) wrapped to [−π, π) by floor modulo: plain arithmetic, so it serves a float or a numpy array.

    Only for angles that are physically periodic (θ_p, θ_s, a controller's error): the active angle θ_a is
    judged UNWRAPPED by the success criterion (``closedloop.success``), as a full elbow turn is a failure.
    """
    return (a + math.pi) % _TWO_PI - math.pi


def wrap_angle_array(a: Any) -> np.ndarray:
    """:func:`wrap_angle` on anything array-like (a list, a scalar, an array), as a float ndarray."""
    return np.asarray(wrap_angle(np.asarray(a, dtype=float)))


def wrap_angle_exact(a: float) -> float:
    """One float wrapped to [−π, π] by IEEE remainder (exact; ties at ±π go to the even multiple of 2π)."""
    return math.remainder(a, _TWO_PI)
