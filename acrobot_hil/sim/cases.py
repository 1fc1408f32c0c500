"""What a batch simulates: the settings every case shares and the per-case arrays (SI units).

:class:`BatchSettings` holds what is common to a batch (duration, step, control rate, the success bands,
pulses); :class:`CaseParams` holds what varies per case (torque limit, noise levels, delays, plant friction,
sensor resolution), as arrays sliced with the initial states, so a whole robustness category can run as one
batch. :func:`pulse_schedule` draws the seeded passive-joint torque pulses.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, fields

import numpy as np
from numpy.typing import NDArray

from acrobot_hil.closedloop.success import CONVERGE_ANGLE, CONVERGE_RATE, CONVERGE_WINDOW
from acrobot_hil.config.models import PlantParams, TipForce

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class BatchSettings:
    """Settings shared by every case of a batch (SI units)."""

    duration: float = 10.0
    step: float = 1e-3
    control_rate: float = 1000.0
    disturbances: tuple[TipForce, ...] = ()
    seed: int = 0
    chunk_size: int = 1024
    converge_angle: float = CONVERGE_ANGLE
    converge_rate: float = CONVERGE_RATE
    converge_window: float = CONVERGE_WINDOW
    helicopter_window: float = 2.0
    pulse_count: int = 0
    pulse_duration: float = 0.1
    pulse_window: tuple[float, float] = (1.0, 5.0)
    max_rate: float = 200.0
    record_every: int = 0
    velocity_sample_time: float | None = None  # differenced velocity (cases that ask): None = one control period
    velocity_filter_tau: float = 0.0  # its low-pass (s); 0 = the raw difference

    @property
    def velocity_sample_steps(self) -> int:
        t_s = 1.0 / self.control_rate if self.velocity_sample_time is None else self.velocity_sample_time
        ratio = t_s / self.step
        n = round(ratio)
        if n < 1 or abs(ratio - n) > 1e-6 * max(1.0, ratio):
            raise ValueError(f"velocity sample time {t_s} s is not a whole number of {self.step} s steps")
        return n

    @property
    def steps_per_control(self) -> int:
        ratio = 1.0 / (self.control_rate * self.step)
        n = round(ratio)
        if n < 1 or abs(ratio - n) > 1e-6:
            raise ValueError(f"control period 1/{self.control_rate} Hz is not a whole number of {self.step} s steps")
        return n

    @property
    def total_steps(self) -> int:
        return round(self.duration / self.step)


@dataclass(frozen=True)
class CaseParams:
    """Per-case arrays (length N). ``uniform`` builds them from scalars."""

    torque_limit: FloatArray
    angle_noise_std: FloatArray
    velocity_noise_std: FloatArray
    torque_noise_std: FloatArray
    measurement_delay_steps: NDArray[np.int64]  # plant steps
    command_delay_periods: NDArray[np.int64]  # control periods (the drive applies a command whole cycles late)
    viscous_p: FloatArray
    viscous_a: FloatArray
    coulomb_p: FloatArray
    coulomb_a: FloatArray
    pulse_amplitude: FloatArray
    counts_per_rev: NDArray[np.int64]  # both joints' angles quantised to this many counts; 0 = exact
    difference_velocity: NDArray[np.bool_]  # velocity differenced from those counts (firmware), else exact

    @classmethod
    def uniform(
        cls,
        n: int,
        plant: PlantParams,
        settings: BatchSettings,
        *,
        torque_limit: float | None = None,
        angle_noise_std: float = 0.0,
        velocity_noise_std: float = 0.0,
        torque_noise_std: float = 0.0,
        measurement_delay: float = 0.0,
        command_delay: float = 0.0,
        pulse_amplitude: float = 0.0,
        counts_per_rev: int = 0,
        difference_velocity: bool = False,
    ) -> CaseParams:
        f = plant.friction

        def full(v: float) -> FloatArray:
            return np.full(n, float(v))

        return cls(
            torque_limit=full(math.inf if torque_limit is None else torque_limit),
            angle_noise_std=full(angle_noise_std),
            velocity_noise_std=full(velocity_noise_std),
            torque_noise_std=full(torque_noise_std),
            measurement_delay_steps=np.full(n, round(measurement_delay / settings.step), dtype=np.int64),
            command_delay_periods=np.full(n, round(command_delay * settings.control_rate), dtype=np.int64),
            viscous_p=full(f.viscous_p),
            viscous_a=full(f.viscous_a),
            coulomb_p=full(f.coulomb_p),
            coulomb_a=full(f.coulomb_a),
            pulse_amplitude=full(pulse_amplitude),
            counts_per_rev=np.full(n, counts_per_rev, dtype=np.int64),
            difference_velocity=np.full(n, difference_velocity, dtype=np.bool_),
        )

    def __len__(self) -> int:
        return len(self.torque_limit)

    def take(self, idx: slice | NDArray[np.int64]) -> CaseParams:
        return CaseParams(**{f.name: getattr(self, f.name)[idx] for f in fields(self)})

    @staticmethod
    def concat(parts: Sequence[CaseParams]) -> CaseParams:
        return CaseParams(**{f.name: np.concatenate([getattr(p, f.name) for p in parts]) for f in fields(CaseParams)})


def pulse_schedule(n: int, settings: BatchSettings, seed: int) -> tuple[FloatArray, FloatArray]:
    """Start times (N, K) and signs (N, K) of K passive-joint torque pulses per case."""
    rng = np.random.default_rng([seed, 0x50])
    lo, hi = settings.pulse_window
    starts = rng.uniform(lo, hi, size=(n, settings.pulse_count))
    signs = rng.choice([-1.0, 1.0], size=(n, settings.pulse_count))
    return starts, signs


__all__ = ["BatchSettings", "CaseParams", "FloatArray", "pulse_schedule"]
