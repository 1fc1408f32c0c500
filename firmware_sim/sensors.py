"""What the drive's and the encoder's firmware measure (the realistic twin; ``twin.kind: perfect`` has none).

Both nodes read a quantised position (the drive 131072, the encoder 65536 counts per revolution by default,
``bus.*_counts_per_rev``, the sensors' physical resolution) and compute the velocity they report the way a
drive does: the count difference over ``sensing.velocity_sample_time``, through a first-order low-pass
(``acrobot_hil.closedloop.sensing.DifferenceVelocity``, the closed-loop core's). Never the true velocity.

Samples fall on the plant's sub-step grid: tick n (plant time n·h since the plant was released) is a
velocity sample when n is a multiple of T/h. The filters' state after a sample is an immutable snapshot
(``Filters``; the next sample updates copies), so wall mode's ticks computed ahead can be dropped and
recomputed without a trace, and optional Gaussian noise on the positions is a pure function of (seed,
tick, joint), drawn in blocks: a run stays a function of the frames' arrival times alone, in both modes.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import numpy as np

from acrobot_hil.closedloop.sensing import DifferenceVelocity, add_noise, count_quantum, quantise
from acrobot_hil.config.bus import BusConfig
from acrobot_hil.config.emulator import SensingConfig
from acrobot_hil.dynamics import JointState

_NOISE_BLOCK = 4096  # ticks of noise drawn at once (2 × 32 KiB); a block is a pure function of its index
_NOISE_BLOCKS_KEPT = 3  # wall mode works around the head: the current block and its neighbours
_NOISE_STREAM = 406  # keeps the encoder-noise stream apart from the fault injector's, same seed


def wrap_i32(counts: float) -> int:
    """Integer-valued counts → INTEGER32 as the position object carries them (wraps past ±2^31)."""
    return (int(counts) + 0x80000000) % 0x100000000 - 0x80000000


@dataclass(frozen=True, slots=True)
class Filters:
    """The velocity filters of both nodes after their last sample: never mutated once made."""

    drive: DifferenceVelocity
    encoder: DifferenceVelocity


class Sensors:
    def __init__(self, bus: BusConfig, sensing: SensingConfig, substeps_per_sample: int, seed: int) -> None:
        self.cpr_a = bus.drive_counts_per_rev
        self.cpr_p = bus.encoder_counts_per_rev
        self.substeps_per_sample = substeps_per_sample
        self.sample_time = sensing.velocity_sample_time
        self.tau = sensing.velocity_filter_tau
        self.noise_std = sensing.angle_noise_counts  # counts
        self._seed = seed % 2**64
        self._blocks: dict[int, np.ndarray] = {}

    def is_sample(self, n: int) -> bool:
        return n % self.substeps_per_sample == 0

    def counts(self, n: int, state: JointState) -> tuple[float, float]:
        """(drive counts of θ_a, encoder counts of θ_p) at tick ``n``: integer-valued floats, unwrapped."""
        a, p = state.theta_a, state.theta_p
        if self.noise_std > 0.0:
            za, zp = self._noise(n)
            a += za * count_quantum(self.cpr_a)
            p += zp * count_quantum(self.cpr_p)
        ca: float = quantise(a, self.cpr_a)
        cp: float = quantise(p, self.cpr_p)
        return ca, cp

    def reset(self, state: JointState) -> Filters:
        """Filters at rest on the counts of ``state`` (tick 0): a drive powers up reporting 0."""
        ca, cp = self.counts(0, state)
        drive = DifferenceVelocity(self.cpr_a, self.sample_time, self.tau)
        encoder = DifferenceVelocity(self.cpr_p, self.sample_time, self.tau)
        drive.reset(ca)
        encoder.reset(cp)
        return Filters(drive, encoder)

    def sample(self, filters: Filters, n: int, state: JointState) -> Filters:
        """The filters after the velocity sample at tick ``n`` (``filters`` itself is left as it was)."""
        ca, cp = self.counts(n, state)
        drive, encoder = copy.copy(filters.drive), copy.copy(filters.encoder)
        drive.update(ca)
        encoder.update(cp)
        return Filters(drive, encoder)

    def restart(self, filters: Filters, n: int, state: JointState) -> Filters:
        """The filters restarted on the counts at tick ``n``, each holding its last output (a coarsened
        sub-step skips the samples before; a difference across them would be one spike)."""
        ca, cp = self.counts(n, state)
        drive, encoder = copy.copy(filters.drive), copy.copy(filters.encoder)
        drive.reset(ca, filters.drive.velocity)
        encoder.reset(cp, filters.encoder.velocity)
        return Filters(drive, encoder)

    def _noise(self, n: int) -> tuple[float, float]:
        b, i = divmod(n, _NOISE_BLOCK)
        block = self._blocks.get(b)
        if block is None:
            rng = np.random.default_rng([self._seed, _NOISE_STREAM, b])
            block = add_noise(np.zeros((_NOISE_BLOCK, 2)), self.noise_std, rng, np)
            self._blocks[b] = block
            if len(self._blocks) > _NOISE_BLOCKS_KEPT:
                del self._blocks[max(self._blocks, key=lambda k: abs(k - b))]
        return float(block[i, 0]), float(block[i, 1])
