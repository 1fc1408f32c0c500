"""The feedback sampler driven by hand: its written-out decode against ``JointConverter.state``, and the close
of a cycle whose TPDOs all came, which waits until the RPDO is out (``after_rpdo``)."""

from __future__ import annotations

import math
import random

import can
from rt_helpers import paper_config

from acrobot_hil.cia.cia402 import Obj
from acrobot_hil.config.models import AcrobotConfig
from acrobot_hil.runtime.layout import BusLayout
from acrobot_hil.runtime.loop import sdo_guard
from acrobot_hil.runtime.sampler import FeedbackSampler
from acrobot_hil.safety import SafetyLog

OP_ENABLED = 0x0027  # statusword: Operation enabled


class Frames:
    """A transport that hands out the frames queued for the current cycle, then nothing."""

    def __init__(self) -> None:
        self.queue: list[can.Message] = []

    def recv(self, timeout: float) -> can.Message | None:
        return self.queue.pop(0) if self.queue else None


def tpdos(layout: BusLayout, counts: dict[int, int]) -> list[can.Message]:
    """Every TPDO of the layout, mapped objects from ``counts`` (by index; 0 if absent)."""
    out = []
    for p in layout.tpdos:
        values = [counts.get(e.index, 0) for e in p.map.entries]
        out.append(can.Message(arbitration_id=p.cob_id, data=p.map.pack(values), is_extended_id=False))
    return out


def sampler(cfg: AcrobotConfig) -> tuple[FeedbackSampler, Frames, BusLayout, SafetyLog]:
    layout = BusLayout.from_config(cfg.bus)
    frames, log = Frames(), SafetyLog()
    s = FeedbackSampler(cfg, layout, frames, log, sdo_guard(layout), lambda _t: None, lambda: 0, True)  # type: ignore[arg-type]
    return s, frames, layout, log


def test_decode_is_the_converters_bit_for_bit() -> None:
    # Mirrored encoder and offsets on both joints, so sign and offset are in every conversion.
    cfg = paper_config(
        runtime={"proximal": {"sign": -1, "offset": 0.3}, "active": {"sign": 1, "offset": -1.234567}},
        bus={"encoder_counts_per_rev": 4096 * 7, "drive_counts_per_rev": 131072 * 3},
    )
    s, frames, layout, _ = sampler(cfg)
    rng = random.Random(15)
    checked = 0
    for cycle in range(500):
        pos_p = rng.randrange(-(1 << 31), 1 << 31)
        c = {
            Obj.STATUSWORD: OP_ENABLED,
            Obj.ENC_POSITION: pos_p & 0xFFFFFFFF,  # 0x6004 is u32 on the bus
            Obj.ENC_SPEED: rng.randrange(-(1 << 31), 1 << 31),
            Obj.POSITION_ACTUAL: rng.randrange(-(1 << 31), 1 << 31),
            Obj.VELOCITY_ACTUAL: rng.randrange(-(1 << 31), 1 << 31),
        }
        frames.queue = tpdos(layout, c)
        s.cycle = cycle
        s._prev = None  # judge every sample as the first: random counts are no trajectory
        got = s.read(0, 0.0, 0.0).state
        fb = s.fb
        assert fb.pos_p == pos_p & 0xFFFFFFFF
        want = s.converter.state(pos_p, fb.vel_p, fb.pos_a, fb.vel_a)
        assert [v.hex() for v in got] == [v.hex() for v in want]
        assert all(math.isfinite(v) for v in got)
        s.after_rpdo(0.0)
        checked += 1
    assert checked == 500


def test_a_cycle_whose_tpdos_all_came_is_closed_before_the_next_one() -> None:
    cfg = paper_config(runtime={"tpdo_timeout_cycles": 3})
    s, frames, layout, log = sampler(cfg)
    full = tpdos(layout, {Obj.STATUSWORD: OP_ENABLED})
    frames.queue = list(full)
    s.cycle = 0
    assert s.read(0, 0.0, 0.0).usable
    # No after_rpdo (a driver that skips it): the next cycle must still start from nothing received.
    frames.queue = full[:-1]
    s.cycle = 1
    sample = s.read(0, 0.0, 0.0)
    assert not sample.fresh and not sample.usable
    s.after_rpdo(0.0)
    # With after_rpdo: one full cycle, then the last TPDO missing for tpdo_timeout_cycles cycles trips then.
    frames.queue = list(full)
    s.cycle = 2
    assert s.read(0, 0.0, 0.0).fresh
    s.after_rpdo(0.0)
    for cycle in (3, 4, 5):
        frames.queue = full[:-1]
        s.cycle = cycle
        sample = s.read(0, 0.0, 0.0)
        assert not sample.fresh
        assert (log.trip is not None) == (cycle == 5)
        assert sample.comms_lost == (cycle == 5)
        s.after_rpdo(0.0)
    assert log.trip is not None and log.trip.kind == "tpdo_timeout" and log.trip.cycle == 5
