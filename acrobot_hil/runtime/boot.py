"""Boot sequencer: NMT reset → boot-ups → SDO configuration → read-back → NMT start → CiA-402 walk.

Every step has its own timeout and fails with ``BootError`` whose ``str()`` is
one line naming the node, the object and the reason, e.g.
``no boot-up from node 3 on can0 within 2.0 s`` or
``drive refused mode CST (SDO abort 0x06090030)``. ``Booter.safe_off`` is
what the caller runs after any failure: it disables the drive and sends the
nodes to pre-operational, so no failing step leaves the drive enabled.

SDO traffic goes through the codec's blocking ``SdoClient``: boot is not
time-critical, and one owner of the bus for boot and loop alike works on every
python-can interface (the ``canopen`` library's ``Network`` would need its own
bus handle, which pcan/kvaser adapters do not give twice).
"""

from __future__ import annotations

import struct
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import can

from acrobot_hil.bus import Transport, TransportError
from acrobot_hil.cia import (
    CONTROLWORD,
    Command,
    Mode,
    NmtCommand,
    NmtState,
    Obj,
    SdoAbortCode,
    SdoClient,
    SdoError,
    State,
    decode_heartbeat,
    decode_statusword,
    heartbeat_message,
    nmt_message,
)
from acrobot_hil.config.models import AcrobotConfig
from acrobot_hil.runtime.boot_config import SdoWrite, configuration
from acrobot_hil.runtime.layout import BusLayout

BOOT_EXIT_CODE = 3

__all__ = ["BOOT_EXIT_CODE", "BootError", "BootReport", "Booter", "HeartbeatProducer", "SdoWrite", "configuration"]


class BootError(Exception):
    """A boot step failed; one-line ``str()``. ``exit_code`` is what the CLI exits with."""

    exit_code = BOOT_EXIT_CODE


@dataclass
class BootReport:
    """What boot did, for the log and the summary."""

    steps: list[str] = field(default_factory=list)
    writes: int = 0
    other_frames: list[can.Message] = field(default_factory=list)
    duration: float = 0.0


class HeartbeatProducer:
    """The controller's heartbeat while the loop is not running yet (boot), from a small thread.

    Once the loop runs it sends the heartbeat itself, so a hung loop goes silent and the
    drive's heartbeat consumer notices.
    """

    def __init__(self, transport: Transport, node_id: int, period: float) -> None:
        self._transport, self._node, self._period = transport, node_id, period
        self.state = NmtState.PRE_OPERATIONAL
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def start(self) -> None:
        if self._period <= 0 or self._thread is not None:
            return
        self._thread = threading.Thread(target=self._run, name="boot-heartbeat", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.wait(self._period):
            try:
                self._transport.send(heartbeat_message(self._node, self.state))
            except TransportError:
                return

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=1.0)
            self._thread = None


def _abort_text(err: SdoError) -> str:
    return f"SDO abort 0x{err.code:08X}"


class Booter:
    """Runs the boot steps over ``transport``; ``on_frame`` sees every unrelated frame (heartbeats, EMCY)."""

    def __init__(
        self,
        cfg: AcrobotConfig,
        layout: BusLayout,
        transport: Transport,
        channel: str,
        on_frame: Callable[[can.Message], None] | None = None,
        log: Callable[[str], None] | None = None,
    ) -> None:
        self.cfg, self.layout, self.transport, self.channel = cfg, layout, transport, channel
        self.timeouts = cfg.runtime  # sdo_timeout, boot_timeout, state_timeout
        self.report = BootReport()
        self._on_frame = on_frame
        self._log = log or (lambda _line: None)
        self._sdo: dict[int, SdoClient] = {}
        self.heartbeat = HeartbeatProducer(
            transport, cfg.bus.controller_node_id, cfg.bus.heartbeat_producer_ms / 1000.0
        )
        self.booted: set[int] = set()

    def _other(self, msg: can.Message) -> None:
        self.report.other_frames.append(msg)
        if self._on_frame is not None:
            self._on_frame(msg)

    def sdo(self, node_id: int) -> SdoClient:
        client = self._sdo.get(node_id)
        if client is None:
            client = SdoClient(self.transport, node_id, self.timeouts.sdo_timeout, on_other=self._other)
            self._sdo[node_id] = client
        return client

    def _step(self, line: str) -> None:
        self.report.steps.append(line)
        self._log(line)

    def _name(self, node_id: int) -> str:
        return self.layout.nodes.get(node_id, f"node {node_id}")

    # --- steps ---------------------------------------------------------------------------------------------

    def run(self) -> BootReport:
        start = time.monotonic()
        self.heartbeat.start()
        self.reset_and_wait_bootups()
        writes = configuration(self.layout)
        self.configure(writes)
        self.verify(writes)
        self.start_nodes()
        self.enable_drive()
        self.report.duration = time.monotonic() - start
        return self.report

    def _send(self, msg: can.Message) -> None:
        try:
            self.transport.send(msg)
        except TransportError as err:
            raise BootError(f"{self.channel}: {err}") from None

    def reset_and_wait_bootups(self) -> None:
        self._send(nmt_message(NmtCommand.RESET_COMMUNICATION, 0))
        pending = dict(self.layout.nodes)
        heartbeat_ids = self.layout.heartbeat_ids
        deadline = time.monotonic() + self.timeouts.boot_timeout
        while pending:
            left = deadline - time.monotonic()
            if left <= 0:
                node = min(pending)
                raise BootError(
                    f"no boot-up from node {node} on {self.channel} within {self.timeouts.boot_timeout:.1f} s"
                )
            try:
                msg = self.transport.recv(left)
            except TransportError as err:
                raise BootError(f"{self.channel}: {err}") from None
            if msg is None:
                continue
            sender = heartbeat_ids.get(msg.arbitration_id)
            if sender is not None and not msg.is_extended_id and decode_heartbeat(msg.data) is NmtState.BOOTUP:
                pending.pop(sender, None)
                self.booted.add(sender)
            else:
                self._other(msg)
        self._step(f"boot-up from nodes {sorted(self.layout.nodes)}")

    def _write(self, w: SdoWrite) -> None:
        try:
            self.sdo(w.node_id).write_int(w.index, w.subindex, w.kind, w.value)
        except SdoError as err:
            raise BootError(self._sdo_failure(w, err)) from None
        except TransportError as err:
            raise BootError(f"{self.channel}: {err}") from None
        self.report.writes += 1

    def _sdo_failure(self, w: SdoWrite, err: SdoError) -> str:
        where = f"0x{w.index:04X}:{w.subindex:02X}"
        if err.code == SdoAbortCode.TIMEOUT:
            return (
                f"no SDO answer from {self._name(w.node_id)} (node {w.node_id}) for {where} ({w.what}) "
                f"within {self.timeouts.sdo_timeout:.3g} s"
            )
        if w.index == Obj.MODES_OF_OPERATION:
            return f"drive refused mode CST ({_abort_text(err)})"
        return f"{self._name(w.node_id)} (node {w.node_id}) refused {w.what} {where} = {w.value} ({_abort_text(err)})"

    def configure(self, writes: list[SdoWrite]) -> None:
        for w in writes:
            self._write(w)
        self._step(f"configured over SDO: {len(writes)} writes")

    def _read(self, node_id: int, index: int, subindex: int, kind: str, what: str) -> int:
        try:
            return self.sdo(node_id).read_int(index, subindex, kind)
        except SdoError as err:
            w = SdoWrite(node_id, index, subindex, kind, 0, what)
            if err.code == SdoAbortCode.TIMEOUT:
                raise BootError(self._sdo_failure(w, err)) from None
            raise BootError(
                f"cannot read back {what} 0x{index:04X}:{subindex:02X} from {self._name(node_id)} "
                f"(node {node_id}) ({_abort_text(err)})"
            ) from None
        except TransportError as err:
            raise BootError(f"{self.channel}: {err}") from None

    def verify(self, writes: list[SdoWrite]) -> None:
        for w in writes:
            if not w.verify:
                continue
            got = self._read(w.node_id, w.index, w.subindex, w.kind, w.what)
            if got != w.value:
                raise BootError(
                    f"{self._name(w.node_id)} (node {w.node_id}) {w.what} 0x{w.index:04X}:{w.subindex:02X} "
                    f"reads {got} after writing {w.value}"
                )
        d = self.layout.bus.drive_node_id
        mode = self._read(d, Obj.MODES_DISPLAY, 0, "i8", "mode display")
        if mode != Mode.CYCLIC_SYNC_TORQUE:
            raise BootError(f"drive refused mode CST (mode display 0x6061 reads {mode})")
        self._step("configuration read back and verified")

    def start_nodes(self) -> None:
        for node in sorted(self.layout.nodes):
            self._send(nmt_message(NmtCommand.START, node))
        self.heartbeat.state = NmtState.OPERATIONAL
        self._step("NMT start")

    def _statusword(self) -> int:
        return self._read(self.layout.bus.drive_node_id, Obj.STATUSWORD, 0, "u16", "statusword")

    def _await_state(self, wanted: State, after: str) -> None:
        deadline = time.monotonic() + self.timeouts.state_timeout
        while True:
            sw = self._statusword()
            try:
                state = decode_statusword(sw)
            except ValueError:
                state = None
            if state is wanted:
                return
            if state is State.FAULT and wanted is not State.SWITCH_ON_DISABLED:
                code = self._read(self.layout.bus.drive_node_id, Obj.ERROR_CODE, 0, "u16", "error code")
                raise BootError(f"drive faulted after {after} (error code 0x{code:04X}, statusword 0x{sw:04X})")
            if time.monotonic() >= deadline:
                name = state.value if state is not None else "undefined"
                raise BootError(
                    f"drive did not reach {wanted.value} after {after} within {self.timeouts.state_timeout:.1f} s "
                    f"(statusword 0x{sw:04X}, {name})"
                )
            time.sleep(0.001)

    def _controlword(self, command: Command) -> None:
        w = SdoWrite(self.layout.bus.drive_node_id, Obj.CONTROLWORD, 0, "u16", CONTROLWORD[command], command.value)
        self._write(w)

    def enable_drive(self) -> None:
        """Shutdown → Switch on → Enable operation, each confirmed in the statusword."""
        sw = self._statusword()
        try:
            state = decode_statusword(sw)
        except ValueError:
            state = None
        if state in (State.FAULT, State.FAULT_REACTION_ACTIVE):
            # A fault left over from before the reset; clear it once, on the rising edge of bit 7.
            self._controlword(Command.DISABLE_VOLTAGE)
            self._controlword(Command.FAULT_RESET)
            self._await_state(State.SWITCH_ON_DISABLED, "fault reset")
        self._controlword(Command.SHUTDOWN)
        self._await_state(State.READY_TO_SWITCH_ON, "shutdown")
        self._controlword(Command.SWITCH_ON)
        self._await_state(State.SWITCHED_ON, "switch on")
        self._controlword(Command.ENABLE_OPERATION)
        self._await_state(State.OPERATION_ENABLED, "enable operation")
        self._step("drive in operation_enabled")

    # --- failure path -----------------------------------------------------------------------------------

    def safe_off(self) -> list[str]:
        """Best effort, each part on its own: disable the drive, then every node to pre-operational.

        Never raises; returns what could not be done (for the error output)."""
        problems: list[str] = []
        d = self.layout.bus.drive_node_id
        if d not in self.booted:
            # A drive that never answered cannot be reached over SDO either; NMT still goes out.
            problems.append(f"drive (node {d}) never booted; sent NMT pre-operational only")
        else:
            problems += self._disable_over_sdo(d)
        for node in sorted(self.layout.nodes):
            try:
                self.transport.send(nmt_message(NmtCommand.ENTER_PRE_OPERATIONAL, node))
            except TransportError as err:
                problems.append(f"NMT pre-operational node {node}: {err}")
        self.heartbeat.stop()
        return problems

    def _disable_over_sdo(self, d: int) -> list[str]:
        problems: list[str] = []
        try:
            client = SdoClient(self.transport, d, min(self.timeouts.sdo_timeout, 0.2), on_other=self._other)
            client.download(Obj.TARGET_TORQUE, 0, struct.pack("<h", 0))
            client.download(Obj.CONTROLWORD, 0, struct.pack("<H", CONTROLWORD[Command.DISABLE_VOLTAGE]))
        except (SdoError, TransportError) as err:
            problems.append(f"disable drive: {err}")
        return problems
