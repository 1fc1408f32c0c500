"""The measurement pipeline between the true plant and the controller: quantise, difference, filter, noise, delay.

Written once for a scalar (``xp=math``, floats) or a batch (``xp=numpy``, one array element per case), like
``acrobot_hil.dynamics.model``: the arithmetic is the same expression in both cases, so a batch of one case
reproduces the scalar path bit for bit (``tests/closedloop/test_sensing.py``).

Counts are carried as integer-valued floats (float64 holds every count below 2**53 exactly), so the scalar and
the batch path do the same float arithmetic; the bus codecs turn them into INTEGER32 where frames are built.
"""

from __future__ import annotations

import math
from types import ModuleType
from typing import Any

import numpy as np

# ``Any`` stands for "float, or numpy array of floats", as in dynamics.model.
Num = Any

_TWO_PI = 2.0 * math.pi


def rint(x: Num, xp: ModuleType = math) -> Num:
    """Round half to even, as a float: numpy's ``rint`` for arrays, Python's ``round`` for floats (same rule)."""
    if xp is math:
        return float(round(x))
    return xp.rint(x)


def count_quantum(counts_per_rev: Num) -> Num:
    """One count in radians."""
    return _TWO_PI / counts_per_rev


def quantise(angle: Num, counts_per_rev: Num, xp: ModuleType = math) -> Num:
    """Angle (rad) → integer-valued counts, round half to even (unwrapped: no modulo of the turn)."""
    return rint(angle / count_quantum(counts_per_rev), xp)


def counts_to_angle(counts: Num, counts_per_rev: Num) -> Num:
    """Counts → angle (rad). ``counts_to_angle(quantise(a, n), n)`` is within half a count of ``a``."""
    return counts * count_quantum(counts_per_rev)


def lowpass_coefficient(sample_time: float, tau: float) -> float:
    """``a = exp(−T/τ)`` of the exact discretisation of a first-order low-pass; τ = 0 → 0 (no filter)."""
    if sample_time <= 0.0 or not math.isfinite(sample_time):
        raise ValueError(f"sample time must be a positive finite number of seconds, got {sample_time}")
    if tau < 0.0 or not math.isfinite(tau):
        raise ValueError(f"filter time constant must be a finite number of seconds ≥ 0, got {tau}")
    return math.exp(-sample_time / tau) if tau > 0.0 else 0.0


class DifferenceVelocity:
    """The velocity a drive's firmware reports: the difference of quantised positions over its sample time,
    ``(counts_k − counts_{k−1})·2π/(counts_per_rev·T)``, through a first-order low-pass with ``a = exp(−T/τ)``
    (τ = 0: the raw difference). Its output moves in steps of ``2π/(counts_per_rev·T)`` (raw) and is never
    the true velocity.

    ``update`` must be called once per sample time ``T``. ``counts`` are floats or arrays (one per case);
    the state is copied, so a caller may reuse its arrays.
    """

    def __init__(self, counts_per_rev: Num, sample_time: float, tau: float, xp: ModuleType = math) -> None:
        # ``counts_per_rev`` is an int, or (batch) an int array with one resolution per case.
        if np.any(np.asarray(counts_per_rev) <= 0):
            raise ValueError(f"counts per revolution must be positive, got {counts_per_rev}")
        self.counts_per_rev = counts_per_rev
        self.sample_time = sample_time
        self.tau = tau
        self.xp = xp
        self.a = lowpass_coefficient(sample_time, tau)
        self.gain = _TWO_PI / (counts_per_rev * sample_time)  # rad/s per count of difference: the step size
        self._prev: Num = 0.0
        self._y: Num = 0.0

    @property
    def velocity(self) -> Num:
        """The last output (rad/s)."""
        return self._y

    def reset(self, counts: Num, velocity: Num = 0.0) -> None:
        """Start from ``counts`` with the filter at ``velocity`` (rad/s; a drive powers up at rest)."""
        self._prev = counts + 0.0  # ``+ 0.0`` copies an array (and keeps a float a float)
        self._y = velocity + 0.0 * counts

    def update(self, counts: Num) -> Num:
        """Take the counts sampled now; return the velocity (rad/s)."""
        raw = (counts - self._prev) * self.gain
        self._prev = counts + 0.0
        # y ← a·y + (1 − a)·raw, written as y + (1 − a)(raw − y); a = 0 gives raw exactly.
        self._y = raw if self.a == 0.0 else self._y + (1.0 - self.a) * (raw - self._y)
        return self._y


class DelayLine:
    """Delays whatever is pushed by ``delay`` pushes: ``push(x_k)`` returns ``x_{k−delay}`` (the initial value
    before there was one). ``delay`` is an int, or an int array with one delay per case when values are arrays
    whose LAST axis is the case axis (the batch sweeps vary delays per case).

    Used for the measurement delay (pushed every plant step) and, through ``actuation``, the command delay.
    """

    def __init__(self, delay: int | np.ndarray, initial: Any) -> None:
        d = np.asarray(delay, dtype=np.int64)
        if np.any(d < 0):
            raise ValueError("a delay cannot be negative")
        self._per_case = d.ndim > 0
        self._delay = d
        self._len = int(d.max(initial=0)) + 1
        self.reset(initial)

    def reset(self, initial: Any) -> None:
        self._k = 0
        if self._per_case:
            v = np.asarray(initial, dtype=float)
            self._buf: Any = np.empty((self._len, *v.shape))
            self._buf[:] = v[None]
            self._cases = np.arange(v.shape[-1])
        else:
            self._buf = [initial] * self._len

    def push(self, value: Any) -> Any:
        k = self._k
        self._k = k + 1
        if self._len == 1:
            return value
        if self._per_case:
            self._buf[k % self._len] = value
            rows = (k - self._delay) % self._len
            # Advanced indices on the first and last axes put the case axis first: move it back.
            return np.moveaxis(self._buf[rows, ..., self._cases], 0, -1)
        self._buf[k % self._len] = value
        return self._buf[(k - int(self._delay)) % self._len]


def add_noise(x: Num, std: Num, rng: np.random.Generator | None, xp: ModuleType = math, *, always: bool = False) -> Num:
    """``x`` plus seeded Gaussian noise of standard deviation ``std`` (per case for arrays). Without ``always``
    there is no draw when the noise is off, so switching one source off leaves the others' streams unchanged;
    ``always`` draws anyway (the batch sweeps draw every channel once any is noisy, as they always have)."""
    if rng is None or not (always or np.any(std)):
        return x
    if xp is math:
        return x + std * float(rng.standard_normal())
    return x + std * rng.standard_normal(np.shape(x))
