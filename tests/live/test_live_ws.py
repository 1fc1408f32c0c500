"""`run --live` against a real WebSocket client speaking the Foxglove WebSocket protocol, on loopback.

The client (the ``websockets`` package, no Foxglove code) connects to the server of a real lockstep run on the
built-in emulator, checks ``serverInfo`` and ``advertise`` (the advertised channels and schemas are the log's),
subscribes, decodes binary message-data frames (opcode 0x01: subscription id u32, log time u64, payload) and
compares each payload with the message the MCAP log holds at the same log time: the view shows what is logged.

The server runs in the recorder's writer process: the control process never loads the SDK, and a client that
subscribes and then stops reading costs the log nothing (the writer still drains, writes and closes in time).
"""

from __future__ import annotations

import json
import math
import queue
import socket
import struct
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import pytest
from mcap.reader import make_reader

from acrobot_hil.cli.common import with_overrides
from acrobot_hil.cli.emulator import builtin_emulator
from acrobot_hil.config import AcrobotConfig, load_config
from acrobot_hil.live import LiveAddress, LiveServer, parse_address
from acrobot_hil.recorder import topics
from acrobot_hil.recorder.reader import scan
from acrobot_hil.runtime.service import RunOptions, RunOutcome, run_service
from acrobot_hil.runtime.signals import StopRequest

ws_client = pytest.importorskip("websockets.sync.client")

REPO = Path(__file__).resolve().parents[2]
# The protocol's historical name and the one foxglove-sdk 0.30 negotiates (it refuses a handshake offering
# only the first with HTTP 400); the frames are the same.
SUBPROTOCOLS = ["foxglove.websocket.v1", "foxglove.sdk.v1"]
MESSAGE_DATA = 0x01
HEADER = struct.Struct("<BIQ")

pytestmark = pytest.mark.timeout(180)


_OVERRIDES: dict[str, Any] = {
    "runtime": {"scheduling": {"realtime": False}},
    "bus": {"heartbeat_consumer_ms": 3000},
    "emulator": {"lockstep_sync_timeout_s": 3.0},
}


def _cfg(**runtime: Any) -> AcrobotConfig:
    cfg = load_config(REPO / "configs" / "paper.yaml")
    return with_overrides(cfg, _OVERRIDES | {"runtime": _OVERRIDES["runtime"] | runtime})


class RunInThread:
    """A real run (lockstep, built-in emulator) in a thread; ``url`` is the live view's, once it is up."""

    def __init__(self, cfg: AcrobotConfig, path: Path) -> None:
        self.cfg = cfg
        self.lines: queue.Queue[str] = queue.Queue()
        self.stop = StopRequest()
        self.opts = RunOptions(
            out=path,
            show_status=False,
            stop=self.stop,
            live=LiveAddress("127.0.0.1", 0),
            emulator_factory=builtin_emulator,
        )
        self.outcome: RunOutcome | None = None
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self) -> None:
        self.outcome = run_service(self.cfg, self.opts, echo=self.lines.put)

    def url(self, timeout: float = 60.0) -> str:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            try:
                line = self.lines.get(timeout=0.5)
            except queue.Empty:
                assert self.thread.is_alive(), "run ended before the live view came up"
                continue
            if line.startswith("live: "):
                return line.split()[1]
        raise AssertionError("no 'live:' line")

    def finish(self, timeout: float = 60.0) -> RunOutcome:
        self.stop.request("test done")
        self.thread.join(timeout)
        assert not self.thread.is_alive(), "run did not stop"
        assert self.outcome is not None
        return self.outcome


def _recv_json(ws: Any, op: str, deadline: float) -> dict[str, Any]:
    while True:
        msg = ws.recv(timeout=max(0.1, deadline - time.monotonic()))
        if isinstance(msg, str):
            obj = json.loads(msg)
            if obj.get("op") == op:
                return dict(obj)


def _log_messages(path: Path) -> tuple[dict[str, tuple[str, bytes]], dict[tuple[str, int], list[bytes]]]:
    """The log's channels (topic → schema name, schema bytes) and its messages by (topic, log time)."""
    channels: dict[str, tuple[str, bytes]] = {}
    by_time: dict[tuple[str, int], list[bytes]] = {}
    with path.open("rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None
        for ch in summary.channels.values():
            schema = summary.schemas[ch.schema_id]
            assert schema.encoding == "jsonschema" and ch.message_encoding == "json"
            channels[ch.topic] = (schema.name, schema.data)
        for _schema, ch, message in reader.iter_messages():
            by_time.setdefault((ch.topic, message.log_time), []).append(message.data)
    return channels, by_time


def test_live_view_serves_the_logged_topics_to_a_websocket_client(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    cfg = _cfg(duration=120.0)  # long: the test stops it once it has what it needs
    run = RunInThread(cfg, path)
    received: list[tuple[str, int, bytes]] = []
    try:
        url = run.url()
        assert url.startswith("ws://127.0.0.1:")
        deadline = time.monotonic() + 60.0
        with ws_client.connect(url, subprotocols=SUBPROTOCOLS, open_timeout=10, max_size=None) as ws:
            assert ws.subprotocol in SUBPROTOCOLS
            info = _recv_json(ws, "serverInfo", deadline)
            assert info["name"] == "acrobot-hil"
            advertised: dict[int, dict[str, Any]] = {}
            while {c["topic"] for c in advertised.values()} < {topics.STATE, topics.LOOP_TIMING}:
                for c in _recv_json(ws, "advertise", deadline)["channels"]:
                    advertised[c["id"]] = c
            by_topic = {c["topic"]: c for c in advertised.values()}
            # /recorder/stats too: advertised because every log declares it, so it must be served.
            wanted = {1: topics.STATE, 2: topics.LOOP_TIMING, 3: topics.COM, 4: topics.RECORDER_STATS}
            subs = [{"id": sid, "channelId": by_topic[t]["id"]} for sid, t in wanted.items()]
            ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
            counts = dict.fromkeys(wanted, 0)
            # The writer sends /recorder/stats about twice a second, the loop's topics every cycle.
            while min(counts[sid] for sid in (1, 2, 3)) < 50 or counts[4] < 2:
                frame = ws.recv(timeout=max(0.1, deadline - time.monotonic()))
                if isinstance(frame, str):
                    continue
                opcode, sid, log_time = HEADER.unpack_from(frame)
                if opcode != MESSAGE_DATA:
                    continue
                assert sid in wanted, sid
                counts[sid] += 1
                received.append((wanted[sid], log_time, bytes(frame[HEADER.size :])))
    finally:
        outcome = run.finish()
    assert outcome.exit_code == 0, outcome.message
    assert outcome.live is not None and outcome.live.published >= len(received)
    channels, logged = _log_messages(path)
    stats_logged = sum(len(v) for (topic, _), v in logged.items() if topic == topics.RECORDER_STATS)
    # The view is offered every record the log got: the ring's (the recorder's `written`) and the writer's own
    # /recorder/stats messages.
    assert outcome.recorder is not None and stats_logged >= 2
    assert outcome.live.queued == outcome.recorder.written + stats_logged
    # Every channel of the log is advertised, with the log's schema name, encoding and bytes; nothing else is.
    assert set(by_topic) == set(channels)
    for topic, c in by_topic.items():
        name, data = channels[topic]
        assert c["encoding"] == "json" and c["schemaEncoding"] == "jsonschema"
        assert c["schemaName"] == name
        assert c["schema"].encode() == data == topics.SPECS[topic].schema_bytes()

    # Each live message is the logged one at the same log time, byte for byte, and decodes to real values.
    states = 0
    for topic, log_time, payload in received:
        assert payload in logged.get((topic, log_time), []), (topic, log_time)
        msg = json.loads(payload)
        if topic == topics.STATE and "theta_p" in msg:
            states += 1
            assert set(msg) == {"theta_p", "theta_a", "omega_p", "omega_a"}
            assert all(math.isfinite(v) for v in msg.values())
            assert abs(msg["theta_p"]) < 0.5 and abs(msg["theta_a"]) < 1.0  # Fig. 3 start: 10°, -35°, balancing
        if topic == topics.LOOP_TIMING:
            assert msg["sync_to_rpdo"] > 0.0 and isinstance(msg["cycle"], int)
    assert states >= 40
    # The run went on while the client watched: the live times span many cycles.
    times = sorted(t for top, t, _ in received if top == topics.STATE)
    assert times[-1] - times[0] >= 40 * round(1e9 / cfg.bus.cycle_rate)


# Runs a short --live lockstep run in a fresh interpreter and reports what the control process loaded: this
# pytest process may hold the SDK already (other tests start servers in it), a fresh one has only the run's.
_PROBE = r"""
import json, sys, threading
from pathlib import Path
from acrobot_hil.cli.common import with_overrides
from acrobot_hil.config import load_config
from acrobot_hil.live import LiveAddress
from acrobot_hil.cli.emulator import builtin_emulator
from acrobot_hil.recorder.reader import scan
from acrobot_hil.runtime.service import RunOptions, run_service
cfg = with_overrides(load_config(Path(sys.argv[1]) / "configs" / "paper.yaml"), json.loads(sys.argv[3]))
lines = []
opts = RunOptions(
    out=Path(sys.argv[2]), show_status=False, live=LiveAddress("127.0.0.1", 0), emulator_factory=builtin_emulator
)
out = run_service(cfg, opts, echo=lines.append)
print(json.dumps({
    "exit": out.exit_code,
    "sdk_modules": sorted(m for m in sys.modules if m == "foxglove" or m.startswith("foxglove.")),
    "threads": sorted(t.name for t in threading.enumerate()),
    "live_line": [l for l in lines if l.startswith("live: ")],
    "live_queued": out.live.queued if out.live else None,
    "written": out.recorder.written if out.recorder else None,
    "stats_logged": scan(Path(sys.argv[2])).topics["/recorder/stats"].count,
}))
"""


def test_the_control_process_never_loads_the_sdk(tmp_path: Path) -> None:
    """The loop pays nothing for --live: no SDK, no publisher thread, in the process that runs the loop."""
    overrides = _OVERRIDES | {"runtime": _OVERRIDES["runtime"] | {"duration": 0.3}}
    res = subprocess.run(
        [sys.executable, "-c", _PROBE, str(REPO), str(tmp_path / "run.mcap"), json.dumps(overrides)],
        capture_output=True,
        text=True,
        timeout=150,
        check=False,
    )
    assert res.returncode == 0, res.stderr[-2000:]
    got = json.loads(res.stdout.strip().splitlines()[-1])
    assert got["exit"] == 0
    assert got["live_line"] and got["live_line"][0].startswith("live: ws://127.0.0.1:")
    assert got["sdk_modules"] == [], got["sdk_modules"]
    assert got["threads"] == ["MainThread"], got["threads"]  # after the run: nothing of the view left behind
    # Every record the log got was offered to the view (in the writer process), none went missing on the way:
    # the ring's and the writer's own /recorder/stats messages (at least the one it writes at close).
    assert got["written"] > 0 and got["stats_logged"] >= 1
    assert got["live_queued"] == got["written"] + got["stats_logged"]


def test_a_client_that_stops_reading_costs_the_log_nothing(tmp_path: Path) -> None:
    """Subscribe to every channel, then never read again (a tiny receive buffer: the server's sends back up
    at once). The run still ends, the writer drains the ring into the log and closes the file in time, and
    every record was offered to the view: the stalled client is the SDK's problem (it drops for it)."""
    path = tmp_path / "run.mcap"
    run = RunInThread(_cfg(duration=4.0), path)
    sock: socket.socket | None = None
    try:
        url = run.url()
        host, port = url.removeprefix("ws://").rsplit(":", 1)
        sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)  # before connect: fixes the window
        sock.connect((host, int(port)))
        with ws_client.connect(
            url,
            sock=sock,
            subprotocols=SUBPROTOCOLS,
            open_timeout=10,
            close_timeout=1,
            max_size=None,
            ping_interval=None,  # no keepalive: its timeout would end the stall after ~40 s and hide a hang
        ) as ws:
            deadline = time.monotonic() + 60.0
            _recv_json(ws, "serverInfo", deadline)
            channels = _recv_json(ws, "advertise", deadline)["channels"]
            subs = [{"id": i, "channelId": c["id"]} for i, c in enumerate(channels)]
            ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
            # From here on the client reads nothing until the run is over.
            run.thread.join(150.0)
            assert not run.thread.is_alive(), "run did not end with a stalled client"
            outcome = run.outcome
    finally:
        if run.thread.is_alive():
            run.finish()
        if sock is not None:
            sock.close()
    assert outcome is not None and outcome.exit_code == 0, outcome and outcome.message
    rec, live = outcome.recorder, outcome.live
    assert rec is not None and live is not None
    assert rec.error is None, rec.error  # the writer finished the file: the view never held it
    assert rec.written == rec.queued and rec.written > 10 * 4000  # 4 s at 1 kHz, ~11 records a cycle
    stats_logged = scan(path).topics[topics.RECORDER_STATS].count  # the writer's own, offered to the view too
    assert live.queued == rec.written + stats_logged and live.published > 0  # it was subscribed, and it was fed
    assert live.encode_errors == 0


def test_live_server_counts_what_nobody_asked_for() -> None:
    """Records on a topic with no subscriber, or on one the server does not serve, are counted, never raised."""
    server = LiveServer(LiveAddress("127.0.0.1", 0), topics.channel_table([topics.STATE]))
    try:
        for i in range(100):
            server.log(topics.STATE, i * 1_000_000, b'{"theta_p":0.0}')
        server.log(topics.COM, 0, b"{}")  # not served
        server.log("/no/such/topic", 0, b"{}")
    finally:
        counts = server.close()
    assert server.close() == counts  # idempotent
    assert counts == {"queued": 102, "published": 0, "unsubscribed": 102, "encode_errors": 0}


@pytest.mark.parametrize(
    ("text", "host", "port"),
    [
        ("", "127.0.0.1", 8765),
        ("9000", "127.0.0.1", 9000),
        (":0", "127.0.0.1", 0),
        ("0.0.0.0:8765", "0.0.0.0", 8765),
        ("localhost", "localhost", 8765),
        ("[::1]:9001", "::1", 9001),
        ("::1", "::1", 8765),
    ],
)
def test_parse_address(text: str, host: str, port: int) -> None:
    assert parse_address(text) == LiveAddress(host, port)


@pytest.mark.parametrize("text", ["host:99999", "host:-1", "host:abc", "[::1", "[zz]:1", "a b:1"])
def test_parse_address_refuses(text: str) -> None:
    with pytest.raises(ValueError):
        parse_address(text)


def _cli(*args: str, timeout: float = 90.0) -> subprocess.CompletedProcess[str]:
    exe = Path(sys.executable).with_name("acrobot-hil")
    return subprocess.run([str(exe), *args], capture_output=True, text=True, timeout=timeout, check=False)


def test_cli_bad_live_address_is_one_line_and_writes_nothing(tmp_path: Path) -> None:
    out = tmp_path / "x.mcap"
    res = _cli("run", "--live", "127.0.0.1:99999", "--out", str(out), "--duration", "0.1")
    assert res.returncode == 2, res.stderr
    assert res.stderr.strip().splitlines()[-1] == "error: --live: port must be an integer 0..65535, got '99999'"
    assert "Traceback" not in res.stderr and not out.exists()


def test_cli_address_without_live_is_refused(tmp_path: Path) -> None:
    out = tmp_path / "x.mcap"
    res = _cli("run", "127.0.0.1:9000", "--out", str(out), "--duration", "0.1")
    assert res.returncode == 2, res.stderr
    assert res.stderr.strip().splitlines()[-1].startswith("error: unexpected argument '127.0.0.1:9000'")
    assert not out.exists()


def test_cli_port_in_use_is_one_line_and_writes_nothing(tmp_path: Path) -> None:
    holder = LiveServer(LiveAddress("127.0.0.1", 0), topics.channel_table([topics.STATE]))
    try:
        out = tmp_path / "x.mcap"
        res = _cli("run", "--live", f"127.0.0.1:{holder.port}", "--out", str(out), "--duration", "0.1")
    finally:
        holder.close()
    assert res.returncode == 2, res.stderr
    last = res.stderr.strip().splitlines()[-1]
    assert last.startswith(f"error: --live: cannot serve on ws://127.0.0.1:{holder.port}: ")
    assert "Traceback" not in res.stderr and not out.exists()


def test_cli_live_flag_alone_takes_the_loopback_default(tmp_path: Path) -> None:
    """``--live`` with no value (followed by another option) binds 127.0.0.1:8765 and the run completes."""
    out = tmp_path / "x.mcap"
    res = _cli("run", "--live", "--duration", "0.1", "--no-status", "--out", str(out))
    if res.returncode == 2 and "Address already in use" in res.stderr:
        pytest.skip("port 8765 is taken on this machine")
    assert res.returncode == 0, res.stderr
    assert "live: ws://127.0.0.1:8765 " in res.stderr
    assert out.exists()
