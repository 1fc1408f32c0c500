"""Wire time of one control cycle: SYNC, the TPDOs it triggers and the RPDO (issue 15's lower bound).

On the bus the cycle's frames cannot overlap: SYNC, then the nodes' TPDOs, then the controller's
RPDO, each followed by its 3-bit interframe space before the next may start. A receiver has a
frame when its EOF ends, so the RPDO is at the drive at the earliest

    (bits(SYNC) + Σ bits(TPDO) + bits(RPDO) − 3) / bitrate

after SYNC started (``total_s``: the last interframe space is after the drive has the frame).
The loop's SYNC→RPDO is measured from the SYNC send call to the return of the RPDO send, which only
queues the RPDO, so its own lower bound is ``before_rpdo_s`` = (bits(SYNC) + Σ bits(TPDO) − 3) /
bitrate: nothing the host does can bring its RPDO out before the last TPDO is in.

``layout_bound`` gives the bound for a configured PDO layout whatever the payload: no stuff bits
(``unstuffed_bits`` per frame). ``of_frames`` gives the exact figure for actual frames (stuff bits
from their content), e.g. one cycle's frames from a log.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Protocol

from acrobot_hil.bus.wire import IFS_BITS, FrameLike, message_bits, unstuffed_bits, worst_case_bits

__all__ = ["CycleLayout", "CycleWire", "layout_bound", "layout_worst_case", "of_frames"]


# What the bound reads of a PDO layout (``runtime.layout.BusLayout`` has it): described here, so that the
# bus, the lowest layer, names nothing above it.
class _Payload(Protocol):
    @property
    def size(self) -> int: ...


class _Pdo(Protocol):
    @property
    def map(self) -> _Payload: ...


class _BusSettings(Protocol):
    @property
    def bitrate(self) -> int | None: ...
    @property
    def sync_counter_overflow(self) -> int: ...


class CycleLayout(Protocol):
    """The cycle's frames as configured: SYNC (with its counter or not), the TPDOs and the drive's RPDO."""

    @property
    def bus(self) -> _BusSettings: ...
    @property
    def tpdos(self) -> Sequence[_Pdo]: ...
    @property
    def drive_rpdo1(self) -> _Pdo: ...


@dataclass(frozen=True, slots=True)
class CycleWire:
    """Bits (each with its interframe space) of one cycle's SYNC, TPDOs and RPDO, and their time at ``bitrate``."""

    bitrate: float
    sync_bits: int
    tpdo_bits: tuple[int, ...]
    rpdo_bits: int

    @property
    def before_rpdo_bits(self) -> int:
        """SYNC and every TPDO on the wire, the last one's EOF ended (its interframe space not counted)."""
        return self.sync_bits + sum(self.tpdo_bits) - IFS_BITS

    @property
    def total_bits(self) -> int:
        """SYNC, TPDOs and RPDO, to the end of the RPDO's EOF."""
        return self.sync_bits + sum(self.tpdo_bits) + self.rpdo_bits - IFS_BITS

    @property
    def before_rpdo_s(self) -> float:
        """Lower bound of the loop's SYNC→RPDO (SYNC send call → RPDO queued) (s)."""
        return self.before_rpdo_bits / self.bitrate

    @property
    def total_s(self) -> float:
        """SYNC start → RPDO at the drive, wire time only (s)."""
        return self.total_bits / self.bitrate

    @property
    def busy_s(self) -> float:
        """How long these frames occupy the bus, every interframe space included (s)."""
        return (self.sync_bits + sum(self.tpdo_bits) + self.rpdo_bits) / self.bitrate

    def share(self, period: float) -> float:
        """The cycle's frames as a share of one period's bus capacity (dimensionless)."""
        return self.busy_s / period


def _check_rate(bitrate: float | None) -> float:
    if bitrate is None or not (0 < bitrate < float("inf")):
        raise ValueError(f"the wire time needs a positive finite bus.bitrate (bit/s), got {bitrate!r}")
    return float(bitrate)


def _sync_len(layout: CycleLayout) -> int:
    return 1 if layout.bus.sync_counter_overflow else 0  # 0x1019 > 0: SYNC carries its counter


def _layout_cycle(layout: CycleLayout, bitrate: float | None, bits: Callable[[int], int]) -> CycleWire:
    """The configured layout's SYNC, TPDOs and RPDO with ``bits(payload length)`` each, at ``bitrate``
    (default ``bus.bitrate``)."""
    rate = _check_rate(layout.bus.bitrate if bitrate is None else bitrate)
    return CycleWire(
        rate,
        bits(_sync_len(layout)),
        tuple(bits(p.map.size) for p in layout.tpdos),
        bits(layout.drive_rpdo1.map.size),
    )


def layout_bound(layout: CycleLayout, bitrate: float | None = None) -> CycleWire:
    """The lower bound for the configured layout at ``bitrate`` (default ``bus.bitrate``): every frame
    without a single stuff bit."""
    return _layout_cycle(layout, bitrate, unstuffed_bits)


def layout_worst_case(layout: CycleLayout, bitrate: float | None = None) -> CycleWire:
    """The same frames with the most stuff bits their length allows (Davis et al. 2007)."""
    return _layout_cycle(layout, bitrate, worst_case_bits)


def of_frames(sync: FrameLike, tpdos: Sequence[FrameLike], rpdo: FrameLike, bitrate: float) -> CycleWire:
    """The exact figure for actual frames (stuff bits counted from their bits)."""
    return CycleWire(
        _check_rate(bitrate), message_bits(sync), tuple(message_bits(m) for m in tpdos), message_bits(rpdo)
    )


def _main(argv: Sequence[str] | None = None) -> int:
    """``python -m acrobot_hil.bus.cycle [--config F] [--bitrate B]``: the configured cycle's wire time.

    The one place in ``bus`` that names the layers above it (the config and its layout), imported here
    only: a command-line entry composes them; the library above does not depend on it."""
    import argparse
    import sys

    from acrobot_hil.config import load_config
    from acrobot_hil.config.loader import ConfigError
    from acrobot_hil.runtime.layout import BusLayout, LayoutError

    parser = argparse.ArgumentParser(prog="python -m acrobot_hil.bus.cycle", description=_main.__doc__)
    parser.add_argument("--config", default="configs/paper.yaml", help="config file (default configs/paper.yaml)")
    parser.add_argument("--bitrate", type=float, default=None, help="bit/s (default: the config's bus.bitrate)")
    args = parser.parse_args(argv)
    try:
        cfg = load_config(args.config)
        layout = BusLayout.from_config(cfg.bus)
        low, high = layout_bound(layout, args.bitrate), layout_worst_case(layout, args.bitrate)
    except (OSError, ValueError, ConfigError, LayoutError) as err:
        print(f"error: {str(err).splitlines()[0] if str(err) else type(err).__name__}", file=sys.stderr)
        return 2
    period = cfg.bus.cycle_period
    print(f"bus {low.bitrate:g} bit/s, cycle {period * 1e6:g} µs, SYNC + {len(low.tpdo_bits)} TPDOs + RPDO")
    for name, c in (("no stuff bits (lower bound)", low), ("most stuff bits (upper bound)", high)):
        print(
            f"  {name:30s} SYNC {c.sync_bits}, TPDOs {'+'.join(map(str, c.tpdo_bits))}, RPDO {c.rpdo_bits} bits; "
            f"SYNC→last TPDO in {c.before_rpdo_s * 1e6:.0f} µs, →RPDO at the drive {c.total_s * 1e6:.0f} µs, "
            f"{c.share(period):.1%} of the cycle"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(_main())
