"""`acrobot-hil run`: wires bus, boot, loop, recorder and emulator together and owns every exit path.

Exit paths, each ending with the torque off:
  * boot failure          → ``Booter.safe_off`` (disable the drive, NMT pre-operational), exit 3;
  * end of duration       → in-loop stop (zero torque, quick stop, disable), NMT pre-operational, exit 0;
  * SIGINT / SIGTERM      → the same controlled stop, exit 0 (a requested stop is a clean end);
  * safety trip           → the same controlled stop, exit 4;
  * exception in the loop → ``emergency_off`` (zero-torque quick stop, disable, SYNC, NMT), exit 1;
  * the process dies      → the drive's own RPDO / SYNC / heartbeat watchdogs (firmware side).
"""

from __future__ import annotations

import datetime as _dt
import os
import sys
import uuid
from collections.abc import Callable
from contextlib import ExitStack, suppress
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

from acrobot_hil.bus import WIRE_INTERFACE, Transport, TransportError, open_transport
from acrobot_hil.cia import CONTROLWORD, Command, NmtCommand, nmt_message, sync_message
from acrobot_hil.command import RpdoEncoder, TorqueScale
from acrobot_hil.config.models import AcrobotConfig
from acrobot_hil.config.mpc import resolve_solve
from acrobot_hil.control import make_controller
from acrobot_hil.live import LiveAddress, LiveStats
from acrobot_hil.recorder import Recorder, RecorderError, RunMetadata, topics
from acrobot_hil.runtime.boot import Booter, BootError
from acrobot_hil.runtime.layout import BusLayout, LayoutError
from acrobot_hil.runtime.loop import CyclicLoop, LoopClock, LoopResult, run_topics
from acrobot_hil.runtime.scheduling import RealtimeSetup, promote_threads, setup_realtime
from acrobot_hil.runtime.service_summary import summary_rows
from acrobot_hil.runtime.signals import StopRequest, stop_on_signals
from acrobot_hil.runtime.status import StatusLine

EXIT_OK = 0
EXIT_EXCEPTION = 1
EXIT_USAGE = 2
EXIT_BOOT = 3
EXIT_SAFETY = 4


class EmulatorLike(Protocol):
    def start(self) -> None: ...
    def stop(self) -> None: ...


TruthCallback = Callable[[Any], None]
EmulatorFactory = Callable[[AcrobotConfig, Transport, TruthCallback], EmulatorLike]


@dataclass
class RunOptions:
    interface: str | None = None  # None (and no channel) = built-in emulator on a virtual bus
    channel: str | None = None
    out: Path | None = None  # None = logs/run-<UTC>.mcap; Path("-") would be odd: refused by the CLI
    dry_run: bool = False
    show_status: bool = True
    stop: StopRequest = field(default_factory=StopRequest)
    # The built-in emulator, supplied from the top (acrobot_hil.cli.emulator.builtin_emulator): the runtime
    # never names firmware_sim. Tests hook the emulator (fault injection, the watchdog test) through this.
    emulator_factory: EmulatorFactory | None = None
    # Tests inject time (a stall longer than any sleep they could afford) through this.
    clock: LoopClock | None = None
    # --live: serve the run's topics over the Foxglove WebSocket protocol (None: off, the default).
    live: LiveAddress | None = None

    @property
    def builtin(self) -> bool:
        return self.interface is None and self.channel is None


@dataclass
class RunOutcome:
    exit_code: int
    message: str | None  # one-line error, None on a clean run
    log_path: Path | None
    result: LoopResult | None = None
    summary: list[tuple[str, str]] = field(default_factory=list)
    realtime: RealtimeSetup | None = None
    boot_steps: list[str] = field(default_factory=list)
    recorder: Any = None  # the recorder's final RecorderStats (queued, written, dropped)
    controller_stats: Any = None  # the controller's own bookkeeping (MpcStats for mpc), None if it keeps none
    live: Any = None  # the live view's final LiveStats, None without --live
    live_url: str | None = None


def default_log_path(now: _dt.datetime | None = None) -> Path:
    now = now or _dt.datetime.now(_dt.UTC)
    return Path("logs") / f"run-{now.strftime('%Y%m%dT%H%M%S.%f')[:-3]}Z.mcap"


def emergency_off(cfg: AcrobotConfig, layout: BusLayout, transport: Transport) -> list[str]:
    """Torque off without the loop: zero-torque quick stop, disable voltage, one SYNC so a synchronous
    RPDO takes effect, then NMT pre-operational. Each frame on its own; never raises."""
    problems: list[str] = []
    enc = RpdoEncoder(layout.drive_rpdo1.cob_id, layout.drive_rpdo1.map, TorqueScale(cfg.bus.rated_torque))
    frames = [
        enc.message(CONTROLWORD[Command.QUICK_STOP], 0.0)[0],
        sync_message(),
        enc.message(CONTROLWORD[Command.DISABLE_VOLTAGE], 0.0)[0],
        sync_message(),
        *(nmt_message(NmtCommand.ENTER_PRE_OPERATIONAL, n) for n in sorted(layout.nodes)),
    ]
    for msg in frames:
        try:
            transport.send(msg)
        except Exception as err:  # the bus itself may be what failed
            problems.append(str(err))
    return problems


def _pre_operational(layout: BusLayout, transport: Transport) -> None:
    for node in sorted(layout.nodes):
        with suppress(TransportError):
            transport.send(nmt_message(NmtCommand.ENTER_PRE_OPERATIONAL, node))


class Service:
    def __init__(self, cfg: AcrobotConfig, opts: RunOptions, echo: Callable[[str], None] | None = None) -> None:
        self.cfg, self.opts = cfg, opts
        self.echo = echo or (lambda line: print(line, file=sys.stderr))
        self.lockstep = self._lockstep()

    def controller_config(self) -> AcrobotConfig:
        """The config the controller is built from: ``mpc.solve: auto`` made concrete for this run.

        A wall-clock loop gets background solves (an inline re-plan holds its cycle for milliseconds,
        several deadlines at 1 kHz); lockstep has no deadlines and gets inline, deterministic solves."""
        ctl = self.cfg.controller
        mpc = resolve_solve(ctl.mpc, wall_clock=not self.lockstep)
        if mpc is ctl.mpc:
            return self.cfg
        return self.cfg.model_copy(update={"controller": ctl.model_copy(update={"mpc": mpc})})

    def _lockstep(self) -> bool:
        pacing = self.cfg.runtime.pacing
        if pacing == "auto":
            return self.opts.builtin and self.cfg.emulator.clock == "lockstep"
        return pacing == "lockstep"

    def run(self) -> RunOutcome:
        cfg, opts = self.cfg, self.opts
        try:
            layout = BusLayout.from_config(cfg.bus)
        except LayoutError as err:
            return RunOutcome(EXIT_USAGE, str(err), None)
        # The built-in emulator's bus: wire-timed (bus.wire_time) unless there is no bit rate to time it at.
        wire = opts.builtin and cfg.bus.wire_time and cfg.bus.bitrate is not None
        interface = opts.interface or ((WIRE_INTERFACE if wire else "virtual") if opts.builtin else cfg.bus.interface)
        channel = opts.channel or (
            f"acrobot-hil-{os.getpid()}-{uuid.uuid4().hex[:8]}" if opts.builtin else cfg.bus.channel
        )
        try:
            controller = make_controller(cfg.controller.kind, self.controller_config(), period=cfg.bus.cycle_period)
        except ValueError as err:
            return RunOutcome(EXIT_USAGE, str(err), None)
        log_path = opts.out or default_log_path()
        with ExitStack() as stack:
            # Last callback to run: the loop, the bus and the recorder are done with the controller by then.
            close = getattr(controller, "close", None)
            if callable(close):
                stack.callback(close)
            try:
                transport = open_transport(interface, channel, cfg.bus.bitrate)
            except TransportError as err:
                return RunOutcome(EXIT_BOOT, str(err), None)
            stack.callback(transport.close)
            if opts.builtin:
                if opts.emulator_factory is None:
                    return RunOutcome(
                        EXIT_USAGE, "no bus named and no emulator factory given (RunOptions.emulator_factory)", None
                    )
                # The emulator speaks for two nodes on one bus object: its pending frames go lowest id first.
                if wire:
                    emu_transport = open_transport(interface, channel, cfg.bus.bitrate, tx_queue="priority")
                else:
                    emu_transport = open_transport("virtual", channel)
                stack.callback(emu_transport.close)
                emulator = opts.emulator_factory(cfg, emu_transport, lambda sample: self._truth(sample))
                emulator.start()
                stack.callback(emulator.stop)
            meta = RunMetadata.collect(
                command="run",
                interface=interface,
                channel=channel,
                rate_hz=cfg.bus.cycle_rate,
                extra={
                    "controller": cfg.controller.kind,
                    "pacing": "lockstep" if self.lockstep else "wall",
                    "dry_run": str(opts.dry_run).lower(),
                    "emulator": "built-in" if opts.builtin else "none",
                },
            )
            declare = run_topics(cfg, controller, opts.builtin)
            # --live: the recorder's writer process serves what it writes (acrobot_hil/live/server.py); the
            # loop's sink stays recorder.log. It binds before it creates the log: a port in use leaves nothing.
            live: dict[str, Any] = {}
            if opts.live is not None:
                live = {"backend": "process", "live": (opts.live.host, opts.live.port, "acrobot-hil")}
            try:
                recorder = Recorder.open(log_path, metadata=meta, config=cfg, declare=declare, **live)
            except RecorderError as err:
                return RunOutcome(EXIT_USAGE, str(err), None)
            stack.callback(recorder.close)
            live_url = None if opts.live is None else opts.live.url(getattr(recorder, "live_port", None))
            if live_url is not None:
                self.echo(f"live: {live_url} (Foxglove WebSocket, {len(declare)} topics)")
            self._recorder = recorder
            self._log = recorder.log
            status = StatusLine(cfg.runtime.status_rate_hz) if opts.show_status else None
            loop = CyclicLoop(
                cfg,
                layout,
                transport,
                controller,
                lockstep=self.lockstep,
                stop=opts.stop,
                dry_run=opts.dry_run,
                log=self._log,
                status=status,
                clock=opts.clock,
                declared=declare,
            )
            if cfg.runtime.log_frames:
                transport.add_tap(loop.frame_tap)
            outcome = self._boot_and_loop(layout, transport, channel, loop)
            outcome.log_path = log_path
            recorder_stats = recorder.close()
            outcome.recorder = recorder_stats
            if live_url is not None:
                # The writer's counts (none if it died before closing) plus the ring's drops (lost to both).
                counts = getattr(recorder, "live_counts", None) or {}
                outcome.live_url = live_url
                outcome.live = LiveStats(
                    queued=counts.get("queued", 0),
                    published=counts.get("published", 0),
                    unsubscribed=counts.get("unsubscribed", 0),
                    dropped=recorder_stats.dropped,
                    encode_errors=counts.get("encode_errors", 0),
                )
            outcome.controller_stats = getattr(controller, "stats", None)
            outcome.summary = summary_rows(
                cfg, outcome, lockstep=self.lockstep, dry_run=opts.dry_run, interface=interface, channel=channel
            )
        return outcome

    _recorder: Recorder | None = None
    _log: Callable[[str, float, dict[str, Any]], None] | None = None

    def _truth(self, sample: Any) -> None:
        """Emulator thread: log the plant's ground truth (the recorder's log is thread-safe and never blocks;
        with --live the view is fed from the recorder's writer process)."""
        log = self._log
        if log is not None:
            log(
                topics.EMULATOR_TRUTH,
                sample.t,
                {
                    "theta_p": sample.theta_p,
                    "theta_a": sample.theta_a,
                    "omega_p": sample.omega_p,
                    "omega_a": sample.omega_a,
                    "tau_applied": sample.tau,
                },
            )

    def _boot_and_loop(self, layout: BusLayout, transport: Transport, channel: str, loop: CyclicLoop) -> RunOutcome:
        cfg, opts = self.cfg, self.opts
        log = self._log
        assert log is not None  # set with the recorder, before the loop exists

        def safety(kind: str, reason: str, cycle: int = 0) -> None:
            log(topics.SAFETY_EVENTS, loop.cycle * loop.period, {"kind": kind, "reason": reason, "cycle": cycle})

        booter = Booter(cfg, layout, transport, channel, log=lambda line: self.echo(f"boot: {line}"))
        with stop_on_signals(opts.stop):
            try:
                boot = booter.run()
            except BootError as err:
                problems = booter.safe_off()
                loop.flush_frames(0.0)  # the boot's frames are the evidence of what went wrong
                safety("torque_off", f"boot failed: {err}")
                for problem in problems:
                    self.echo(f"warning: safe-off: {problem}")
                return RunOutcome(EXIT_BOOT, str(err), None, boot_steps=booter.report.steps)
            except BaseException:
                booter.safe_off()
                raise
            booter.heartbeat.stop()  # the loop sends the controller's heartbeat from here on
            if opts.stop.requested:  # a signal during boot: nothing ran yet, switch off and leave
                booter.safe_off()
                loop.flush_frames(0.0)
                safety("signal", opts.stop.reason or "stop requested")
                return RunOutcome(EXIT_OK, None, None, boot_steps=boot.steps)
            # Lockstep has no deadlines to keep: real-time priority there would only take CPU from others.
            sched = cfg.runtime.scheduling
            if self.lockstep:
                sched = sched.model_copy(update={"realtime": False})
            realtime = setup_realtime(sched, lambda w: self.echo(f"warning: {w}"))
            for name in promote_threads(
                ("firmware-sim", "mcap-recorder"), cfg.runtime.scheduling.priority - 1, realtime
            ):
                realtime.applied.append(f"{name} thread SCHED_FIFO")
            old_switch = sys.getswitchinterval()
            # The recorder's writer thread holds the GIL while it encodes; a short switch interval bounds
            # how long the loop waits for it after waking (default 5 ms would be five whole cycles).
            sys.setswitchinterval(min(old_switch, max(cfg.bus.cycle_period / 10.0, 5e-5)))
            try:
                result = loop.run()
            except BaseException as err:
                problems = emergency_off(cfg, layout, transport)
                with suppress(Exception):  # the emergency-off frames belong in the log, if it still works
                    loop.flush_frames(loop.cycle * loop.period)
                kind = "signal" if isinstance(err, KeyboardInterrupt) else "exception"
                reason = f"{type(err).__name__}: {err}"
                safety(kind, reason, loop.cycle)
                safety("torque_off", "emergency off after " + kind, loop.cycle)
                if not isinstance(err, Exception):
                    raise
                extra = f" (emergency off problems: {'; '.join(problems)})" if problems else ""
                return RunOutcome(
                    EXIT_EXCEPTION,
                    f"loop failed at cycle {loop.cycle}: {reason}; torque off{extra}",
                    None,
                    realtime=realtime,
                )
            finally:
                sys.setswitchinterval(old_switch)
                realtime.restore()
            _pre_operational(layout, transport)
            # The closing NMT frames went through the tap after the last cycle's records: log them
            # too, before the recorder closes.
            loop.flush_frames(loop.cycle * loop.period)
            if result.trip is not None and result.stop_reason == result.trip.kind:
                code, message = EXIT_SAFETY, f"safety stop: {result.trip.line()}"
            else:
                code, message = EXIT_OK, None
            return RunOutcome(code, message, None, result=result, realtime=realtime, boot_steps=boot.steps)


def run_service(cfg: AcrobotConfig, opts: RunOptions, echo: Callable[[str], None] | None = None) -> RunOutcome:
    return Service(cfg, opts, echo).run()
