"""``firmware-sim``: run the drive + encoder emulator as its own process on any python-can interface."""

from __future__ import annotations

import argparse
import json
import math
import signal
import sys
import threading
from typing import Any, NoReturn

from acrobot_hil import __version__, exit_codes
from acrobot_hil.bus import TransportError, open_transport
from acrobot_hil.cia.od import OdError
from acrobot_hil.config import ConfigError, load_config, parse_config
from acrobot_hil.config.defaults import ConfigSource, default_config_source
from acrobot_hil.config.models import AcrobotConfig

EPILOG = (
    """\
fault injection (seeded with --seed; times are plant seconds after the drive first enables operation):
  --drop-fraction F      drop fraction F of the PDOs, both directions
  --corrupt-fraction F   flip one data bit in fraction F of the PDOs, both directions
  --delay-fraction F     delay fraction F of the TPDOs by --delay-ms
  --stop-sync-after N    stop answering SYNC after N SYNCs (no TPDOs; lockstep plant freezes)
  --encoder-glitch-at T  one-cycle jump of the passive-joint encoder at T (size --encoder-glitch-counts)
  --overcurrent-at T     drive trips with overcurrent (EMCY 0x2310) at T
  --heartbeat-loss-at T  both nodes stop sending heartbeats at T

ground truth: COB-IDs 0x7A0 (theta_p, theta_a float32 rad), 0x7A1 (omega_p, omega_a float32 rad/s),
0x7A2 (tau applied float32 N*m, SYNC count uint32) after each SYNC's TPDOs (--no-truth turns them off).

exit codes (acrobot-hil and firmware-sim):
"""
    + exit_codes.table_text()
    + "\n"
)


class _Parser(argparse.ArgumentParser):
    """Usage errors as one ``error: ...`` line (argparse's default adds the usage above it)."""

    def error(self, message: str) -> NoReturn:
        print(f"error: {message}", file=sys.stderr)
        sys.exit(exit_codes.USAGE)


def _number(text: str) -> float:
    """A finite float: nan and inf are input errors, not durations or fractions."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"{text!r} is not a finite number")
    return value


def _integer(text: str) -> int:
    try:
        return int(text, 0)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(
        prog="firmware-sim",
        description="Emulated CiA-402 drive (CST) and CiA-406 encoder with the Acrobot physics behind them.",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    p.add_argument(
        "--config",
        help="YAML config (bus, emulator, plant sections); default: configs/paper.yaml here, else the packaged copy",
    )
    p.add_argument("--interface", help="python-can interface (socketcan, virtual, pcan, ...); default: bus.interface")
    p.add_argument("--iface", "--channel", dest="channel", help="channel, e.g. vcan0; default: bus.channel")
    p.add_argument("--bitrate", type=_integer, help="bit rate for interfaces that need one")
    p.add_argument("--clock", choices=["lockstep", "wall"], help="plant clock mode; default: emulator.clock")
    p.add_argument("--duration", type=_number, help="exit after this many seconds (default: until SIGINT/SIGTERM)")
    p.add_argument("--seed", type=_integer, help="fault-injection seed")
    p.add_argument("--drop-fraction", type=_number)
    p.add_argument("--corrupt-fraction", type=_number)
    p.add_argument("--delay-fraction", type=_number)
    p.add_argument("--delay-ms", type=_number)
    p.add_argument("--stop-sync-after", type=_integer)
    p.add_argument("--encoder-glitch-at", type=_number)
    p.add_argument("--encoder-glitch-counts", type=_integer)
    p.add_argument("--overcurrent-at", type=_number)
    p.add_argument("--heartbeat-loss-at", type=_number)
    p.add_argument("--no-truth", action="store_true", help="do not publish ground-truth frames")
    return p


_FAULT_ARGS = (
    "seed",
    "drop_fraction",
    "corrupt_fraction",
    "delay_fraction",
    "delay_ms",
    "stop_sync_after",
    "encoder_glitch_at",
    "encoder_glitch_counts",
    "overcurrent_at",
    "heartbeat_loss_at",
)


def config_source(args: argparse.Namespace) -> ConfigSource:
    """--config, else configs/paper.yaml in this folder, else the packaged copy (as `acrobot-hil` does)."""
    return default_config_source(args.config)


def resolve_config(args: argparse.Namespace) -> AcrobotConfig:
    """The config file with the command-line overrides applied and validated (raises ConfigError)."""
    cfg = load_config(config_source(args).path)
    data: dict[str, Any] = cfg.model_dump(mode="json")
    bus, emu = data["bus"], data["emulator"]
    for key, value in (("interface", args.interface), ("channel", args.channel), ("bitrate", args.bitrate)):
        if value is not None:
            bus[key] = value
    if args.clock is not None:
        emu["clock"] = args.clock
    if args.no_truth:
        emu["truth_frames"] = False
    for name in _FAULT_ARGS:
        value = getattr(args, name)
        if value is not None:
            emu["faults"][name] = value
    return parse_config(data, "command line")


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.duration is not None and args.duration <= 0:
        print("error: --duration must be positive", file=sys.stderr)
        return exit_codes.USAGE
    try:
        cfg = resolve_config(args)
    except ConfigError as err:
        for line in str(err).splitlines():
            print(f"error: {line}", file=sys.stderr)
        return exit_codes.USAGE
    from firmware_sim.emulator import Emulator  # after argument checks: --help stays fast

    print(config_source(args).line(), file=sys.stderr, flush=True)
    try:
        transport = open_transport(cfg.bus.interface, cfg.bus.channel, cfg.bus.bitrate)
    except TransportError as err:
        print(f"error: {err}", file=sys.stderr)
        return exit_codes.BOOT  # as `acrobot-hil run`: the bus, not the input, failed
    try:
        emu = Emulator(cfg, transport)
    except OdError as err:
        transport.close()
        print(f"error: {err}", file=sys.stderr)
        return exit_codes.USAGE
    done = threading.Event()

    def _on_signal(signum: int, frame: object) -> None:
        done.set()

    signal.signal(signal.SIGINT, _on_signal)
    signal.signal(signal.SIGTERM, _on_signal)
    print(
        f"firmware-sim: drive node {cfg.bus.drive_node_id}, encoder node {cfg.bus.encoder_node_id} on "
        f"{cfg.bus.interface}:{cfg.bus.channel} ({cfg.emulator.clock} clock, {cfg.bus.cycle_rate:g} Hz)",
        file=sys.stderr,
        flush=True,
    )
    emu.start()
    try:
        done.wait(args.duration)
    finally:
        emu.stop()
        transport.close()
    print(json.dumps(emu.stats(), sort_keys=True), file=sys.stderr)
    return exit_codes.OK


if __name__ == "__main__":
    sys.exit(main())
