"""FakeDevice: a test double of the firmware's link behaviour, for host-only tests.

It speaks the real protocol (tsactl.device.protocol: the shared C frame codec and message structs)
and applies the firmware's duplicate rule (firmware/src/hostlink.cpp, handle_frame; docs/protocol.md):
the replies of the last TSA_LINK_REPLY_CACHE commands are kept by (seq, type, payload) (the
firmware: SEQ, TYPE and frame CRC); a frame matching one is answered with the kept reply and NOT
executed again (a query's reply is not kept: it runs again). The last TSA_LINK_EXECUTED_LOG
commands run are remembered too: a copy of one whose reply is gone is dropped unanswered
(``stale_frames``), a query's copy runs again. PING is never cached and clears both.
It records every executed command so tests can check exactly-once execution.

Serves one TCP connection on 127.0.0.1 (``device.url`` is a pyserial socket:// URL). The
control tick is simulated in wall time (``tick_s``); telemetry every ``decimation`` ticks.
With ``serve=False`` there is no socket and no thread: ``receive(data)`` takes host bytes and
the replies go to ``on_output`` at once (virtual-time tests drive both ends themselves).
"""

from __future__ import annotations

import socket
import threading
import time
from collections import deque
from typing import Any

from tsactl.device import protocol as p
from tsactl.device import telemetry

CAPACITY = 255  # setpoint ring slots, as HELLO stream_capacity; the double takes one per row (the firmware: one or two)
QUERIES = frozenset(name for name, m in p.MESSAGES.items() if m.is_query)


class FakeDevice:
    def __init__(self, *, tick_s: float = 0.001, decimation: int = 0, boot_counter: int = 1, announce: bool = True,
                 silent: bool = False, serve: bool = True, on_output=None) -> None:
        self.tick_s = tick_s
        self.decimation = decimation
        self.boot_counter = boot_counter
        self.announce = announce
        self.silent = silent  # never answers (a board that does not run the firmware)
        self.protocol_version = int(p.lib.TSA_PROTOCOL_VERSION)  # what HELLO announces
        self.executed: list[tuple[str, Any]] = []
        self.duplicates = 0
        self.stale_frames = 0
        self.commands_executed = 0
        self.telemetry_sent = 0
        self.ring: deque[list[float]] = deque()
        self.streamed_rows: list[list[float]] = []  # rows in the order the tick consumed them
        self.underruns = 0
        self.tick = 0
        self._diag_tick = 0  # tick of the last GET_DIAG
        self.streaming = False
        self.hold_values = [0.0] * 4
        #: parameter blocks ("global", "channel") whose SET_PARAMS this double refuses (NAK
        #: TSA_ERR_PARAM) after its checks pass, as the firmware's own run-time checks may
        self.refuse_set_params: set[str] = set()
        self.params_global = p.param_defaults("global")
        self.params_channel = [p.param_defaults("channel") for _ in range(4)]
        # (seq, type, payload) of a command -> its reply frame (None: a query's, not kept)
        self._cache: deque[tuple[tuple[int, int, bytes], bytes | None]] = deque(maxlen=p.LINK_REPLY_CACHE)
        self._ran: deque[tuple[int, int, bytes]] = deque(maxlen=p.LINK_EXECUTED_LOG)
        self._resend = False  # the command being handled is a query's copy: answer, keep nothing
        self._key: tuple[int, int, bytes] = (0, 0, b"")
        self.next_row = 0  # running index of the next streamed row, as the firmware keeps it
        self._tlm_seq = 0
        self._lock = threading.RLock()
        self._on_output = on_output
        self._conn: socket.socket | None = None
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []
        self._srv: socket.socket | None = None
        self._dec = p.FrameDecoder()
        if not serve:
            self.url = ""
            return
        self._srv = socket.socket()
        self._srv.bind(("127.0.0.1", 0))
        self._srv.listen(1)
        self.url = f"socket://127.0.0.1:{self._srv.getsockname()[1]}"
        self._threads = [threading.Thread(target=self._serve, daemon=True), threading.Thread(target=self._ticker, daemon=True)]
        for t in self._threads:
            t.start()

    # ---- life cycle ----
    def close(self) -> None:
        self._stop.set()
        for s in (self._conn, self._srv):
            if s is not None:
                try:
                    s.close()
                except OSError:
                    pass
        for t in self._threads:
            t.join(timeout=2)

    def __enter__(self) -> FakeDevice:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def reboot(self) -> None:
        """Reset: state and reply cache lost, boot counter +1, BOOT announced."""
        with self._lock:
            self.boot_counter += 1
            self._cache.clear()
            self._ran.clear()
            self.ring.clear()
            self.streaming = False
            self._tlm_seq = 0
        self._send_unsolicited("boot", self._hello())

    # ---- wire ----
    def receive(self, data: bytes) -> None:
        """Host bytes (serve=False): decode and handle every complete frame now."""
        for f in self._dec.feed(data):
            self._handle(f)

    def _write(self, data: bytes) -> None:
        if self._on_output is not None:
            self._on_output(data)
            return
        conn = self._conn
        if conn is not None:
            try:
                conn.sendall(data)
            except OSError:
                pass

    def _send_unsolicited(self, msg: str, fields: dict[str, Any]) -> None:
        with self._lock:
            seq = self._tlm_seq
            self._tlm_seq = (seq + 1) & 0xFF
        self._write(p.command_frame(seq, msg, **fields))

    def _hello(self) -> dict[str, Any]:
        return dict(build_id=0xFA4E, protocol_version=self.protocol_version, boot_counter=self.boot_counter,
                    reset_cause=1, param_source=0, num_channels=4, max_payload=p.MAX_PAYLOAD,
                    stream_capacity=CAPACITY, link_window=p.LINK_WINDOW, reply_cache=p.LINK_REPLY_CACHE)

    def _serve(self) -> None:
        try:
            conn, _ = self._srv.accept()
        except OSError:
            return
        self._conn = conn
        conn.settimeout(0.05)
        if self.announce and not self.silent:
            self._send_unsolicited("boot", self._hello())
        dec = p.FrameDecoder()
        while not self._stop.is_set():
            try:
                data = conn.recv(4096)
            except socket.timeout:
                for f in dec.timeout():
                    self._handle(f)
                continue
            except OSError:
                return
            if not data:
                return
            if self.silent:
                continue
            for f in dec.feed(data):
                self._handle(f)

    def _reply(self, seq: int, cmd_type: int, msg: str, fields: dict[str, Any], cache: bool = True) -> None:
        frame = p.command_frame(seq, msg, **fields)
        if cache and not self._resend:
            self._cache.append((self._key, frame if msg in ("ack", "nak") else None))
        self._write(frame)

    def _ack(self, seq: int, cmd_type: int) -> None:
        self._reply(seq, cmd_type, "ack", dict(cmd_type=cmd_type, free_slots=CAPACITY - len(self.ring), tick=self.tick,
                                                         next_row=self.next_row))

    def _nak(self, seq: int, cmd_type: int, error: int, fld: int = p.NO_FIELD, block: int = p.NO_FIELD) -> None:
        self._reply(seq, cmd_type, "nak", dict(cmd_type=cmd_type, error=error, field=fld, block=block,
                                                         next_row=self.next_row, free_slots=CAPACITY - len(self.ring)))

    def _handle(self, f: p.Frame) -> None:
        with self._lock:
            try:
                fields = f.fields()
            except p.ProtocolError:
                self._key = (f.seq, f.type, bytes(f.payload))
                self._resend = False
                self._nak(f.seq, f.type, p.lib.TSA_ERR_SIZE)
                return
            if f.type == p.MSG_IDS["ping"]:
                self._cache.clear()
                self._ran.clear()
                self._reply(f.seq, f.type, "hello", self._hello(), cache=False)
                return
            name = f.name
            self._key = key = (f.seq, f.type, bytes(f.payload))
            self._resend = False
            for cached_key, frame in self._cache:
                if cached_key == key:
                    self.duplicates += 1
                    if frame is not None:
                        self._write(frame)  # the same reply again; not executed twice
                        return
                    self._resend = True  # a query: run it again
                    break
            if not self._resend:
                if key in self._ran:
                    if name not in QUERIES:
                        self.stale_frames += 1  # run already, its reply gone: dropped
                        return
                    self.duplicates += 1
                    self._resend = True
                else:
                    self._ran.append(key)
                    self.commands_executed += 1
                    self.executed.append((name, fields))
            if name == "get_status":
                self._reply(f.seq, f.type, "status", dict(tick=self.tick, boot_counter=self.boot_counter,
                                                          stream_free=CAPACITY - len(self.ring), underruns=self.underruns,
                                                          stream_next_row=self.next_row, stream_rows=len(self.ring),
                                                          duplicates=self.duplicates, setpoint_turns=self.hold_values,
                                                          commands_executed=self.commands_executed,
                                                          stale_frames=self.stale_frames))
            elif name == "get_diag":  # a window of ticks with no CPU behind them; the period from the parameters
                period_us = int(self.params_global["tick_period_us"])
                self._reply(f.seq, f.type, "diag", dict(tick=self.tick, tick_count=self.tick - self._diag_tick,
                                                        tick_period_cycles=period_us * 16, loop_gap_max_ticks=1))
                self._diag_tick = self.tick
            elif name == "get_params":
                block = fields["block"]
                data = (p.pack_params("global", self.params_global) if block == 0
                        else p.pack_params("channel", self.params_channel[fields["channel"]]))
                self._reply(f.seq, f.type, "params", dict(block=block, channel=fields["channel"], len=len(data), data=data))
            elif name == "set_params":
                data = bytes(fields["data"][: fields["len"]])
                check = p.validate_params(fields["block"], data)
                if not check.ok:
                    self._nak(f.seq, f.type, check.status, check.field_index, fields["block"])
                    return
                if ("global" if fields["block"] == 0 else "channel") in self.refuse_set_params:
                    self._nak(f.seq, f.type, p.lib.TSA_ERR_PARAM, p.NO_FIELD, fields["block"])
                    return
                values = p.unpack_params(fields["block"], data)
                if fields["block"] == 0:
                    self.params_global = values
                    self.decimation = values["telemetry_decimation"]
                else:
                    self.params_channel[fields["channel"]] = values
                self._ack(f.seq, f.type)
            elif name == "set_setpoint":
                for c in range(4):
                    if fields["mask"] & (1 << c):
                        self.hold_values[c] = fields["value"][c]
                if self.streaming:
                    self.ring.clear()  # the firmware drops the rows once no channel streams
                self.streaming = False
                self._ack(f.seq, f.type)
            elif name in ("flush_setpoints", "estop"):
                self.ring.clear()  # the firmware empties its ring; the channels hold
                self.streaming = False
                self._ack(f.seq, f.type)
            elif name in ("stream_setpoints", "stream_counts", "stream_bend"):
                rows = fields["rows"]
                most = {"stream_setpoints": p.STREAM_MAX_TICKS, "stream_counts": int(p.lib.TSA_STREAM_COUNTS_MAX_ROWS),
                        "stream_bend": int(p.lib.TSA_STREAM_BEND_MAX_ROWS)}[name]
                if not 1 <= rows <= most or rows > CAPACITY - len(self.ring):
                    self._nak(f.seq, f.type, p.lib.TSA_ERR_SIZE)
                    return
                behind = (self.next_row - fields["first_row"]) & 0xFFFF
                if behind != 0:  # the firmware's rule: all rows appended already -> ACK, else SEQUENCE
                    if rows <= behind <= 0x8000:
                        self._ack(f.seq, f.type)
                    else:
                        self._nak(f.seq, f.type, p.lib.TSA_ERR_SEQUENCE)
                    return
                if name == "stream_bend" and fields["mask"] != 0x7:  # the firmware: the arm's channels only
                    self._nak(f.seq, f.type, p.lib.TSA_ERR_STATE)
                    return
                if name == "stream_setpoints":
                    self.ring.extend(list(r) for r in fields["value"][:rows])
                elif name == "stream_bend":  # the rows as a bending STREAM_SETPOINTS holds them
                    self.ring.extend([r["beta_rad"], r["alpha_rad"], 0.0, 0.0] for r in fields["row"][:rows])
                else:  # counts: the first row, then changes; turns by each channel's counts_per_rev
                    cpr = [float(ch["counts_per_rev"]) for ch in self.params_channel]
                    counts = list(fields["first"])
                    for r in range(rows):
                        if r:
                            counts = [a + b for a, b in zip(counts, fields["change"][r - 1])]
                        self.ring.append([x / c for x, c in zip(counts, cpr)])
                self.next_row = (self.next_row + rows) & 0xFFFF
                self.streaming = True
                self._ack(f.seq, f.type)
            elif name == "set_telemetry":
                self.decimation = fields["decimation"]
                self._ack(f.seq, f.type)
            else:
                self._ack(f.seq, f.type)

    def _ticker(self) -> None:
        next_t = time.monotonic()
        while not self._stop.is_set():
            next_t += self.tick_s
            delay = next_t - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            send = False
            with self._lock:
                self.tick += 1
                if self.streaming:
                    if self.ring:
                        row = self.ring.popleft()
                        self.hold_values = list(row)
                        self.streamed_rows.append(row)
                    else:
                        self.underruns += 1
                if self.decimation and self.tick % self.decimation == 0 and self._conn is not None and not self.silent:
                    send = True
                    # the firmware's layout: positions in encoder counts of each channel's block
                    cpr = [float(ch["counts_per_rev"]) for ch in self.params_channel]
                    counts = telemetry.counts_from_turns(self.hold_values, cpr)
                    tlm = dict(tick=self.tick, setpoint_counts=counts, measured_counts=counts)
            if send:
                self.telemetry_sent += 1
                self._send_unsolicited("telemetry", tlm)
