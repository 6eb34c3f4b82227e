"""The scriptable board API: connect, status, parameters, setpoints, streaming, telemetry.

```python
from tsactl.device.board import Board
with Board.connect("socket://127.0.0.1:5000") as board:     # or "/dev/ttyACM0", "COM3"
    print(board.hello["boot_counter"], board.status()["measured_turns"])
    board.set_params("channel", {"kp_v_per_rev": 0.27}, channel=1)
    result = board.stream(trajectory)                       # tsactl.runs.trajectory.Trajectory
    tlm = board.telemetry()                                 # dict of numpy arrays
```

Channels are numbered 1..4 here (``tsactl.device.channels`` converts to the firmware's index). Messages and layouts come from
``tsactl.device.protocol`` (the shared C headers); the reliability rules from ``tsactl.device.link``.
"""

from __future__ import annotations

import contextlib
import threading
import time
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from tsactl.device import faults as fault_bits
from tsactl.device.channels import CHANNEL_NUMBERS, channel_index, channel_mask
from tsactl.device import protocol as p
from tsactl.device import telemetry
from tsactl.native._tsa_c import ffi, lib
from tsactl.device.link import (Ack, Boot, DeviceReset, Event, Link, LinkClosed, LinkConfig, LinkError, LinkFault, LinkTimeout,
                                Telemetry)
from tsactl.device.telemetry import DEFAULT_COUNTS_PER_REV, TELEMETRY_DTYPE, struct_dtype  # noqa: F401 (struct_dtype: re-exported)
from tsactl.runs.trajectory import Trajectory
from tsactl.device.transport import TransportError, open_transport, pulse_reset

from tsactl.device.spaces import SPACE_CODES, SPACE_NAMES  # noqa: F401 (re-exported)
#: the soft arm's channels (TSAs 1-3), which the bending space drives together
ARM_CHANNELS: tuple[int, ...] = (1, 2, 3)
#: parameter blocks one per board (channel 0 in SET_PARAMS / GET_PARAMS)
BOARD_BLOCKS: tuple[str, ...] = ("global", "adaptive", "bend")

# Which command a device reply answers (replies other than ACK/NAK), from the message table.
_REPLY_TO: dict[int, int] = {p.MSG_IDS[m.reply]: m.id for m in p.MESSAGES.values()
                             if m.reply is not None and m.reply != "ack"}
_ACK, _NAK = p.MSG_IDS["ack"], p.MSG_IDS["nak"]
_TLM, _BOOT = p.MSG_IDS["telemetry"], p.MSG_IDS["boot"]


class BoardError(RuntimeError):
    """The board refused a command or behaved unexpectedly."""


class FaultsLatched(BoardError):
    """A command that moves channels found a latched fault on one of them that only an explicit
    ``clear_faults()`` clears (e-stop, limit, stall: tsactl.device.faults.NEEDS_CLEAR)."""

    def __init__(self, what: str, latched: Mapping[int, list[str]], during: bool = False) -> None:
        super().__init__(fault_bits.stopped_during(what, latched) if during else fault_bits.refusal(what, latched))
        self.latched = dict(latched)


class DeviceRefused(BoardError):
    """A NAK: the message names the command, the error and (for parameters) the field and range."""

    def __init__(self, nak: Mapping[str, Any]) -> None:
        super().__init__(p.nak_description(nak))
        self.nak = dict(nak)


class WireCodec:
    """tsactl.device.link codec on the shared C frame codec and the tsa/messages.h layouts."""

    seq_modulus = 256  # frame SEQ is one byte
    telemetry_seq_modulus = 256

    # A frame cut short is dropped after this long without bytes. Generous: on a loaded machine
    # the simulator (or the host) is descheduled mid-frame for tens of ms, and the rest follows;
    # a real break needs no timeout to recover, the next frame's CRC check resynchronises.
    def __init__(self, idle_timeout_s: float = 0.5, clock: Callable[[], float] = time.monotonic) -> None:
        self._clock = clock
        self._decoder = p.FrameDecoder()
        self._last_byte = clock()
        self._idle_timeout_s = idle_timeout_s
        self._stats_seen = dict(self._decoder.stats)

    def encode_command(self, seq: int, msg_type: int, payload: bytes) -> bytes:
        return p.encode_frame(seq, msg_type, payload)

    def feed(self, data: bytes) -> list[Event]:
        now = self._clock()
        if data:
            frames = self._decoder.feed(data)
            self._last_byte = now
        elif self._decoder.pending and now - self._last_byte > self._idle_timeout_s:
            frames = self._decoder.timeout()  # a frame cut short: drop it, keep what follows
        else:
            return []
        events: list[Event] = []
        for f in frames:
            events.append(self._event(f))
        stats = self._decoder.stats
        for key in ("crc_errors", "length_errors", "truncated"):
            if stats[key] != self._stats_seen[key]:
                events.append(LinkFault(key, f"{stats[key] - self._stats_seen[key]} new"))
        self._stats_seen = dict(stats)
        return events

    @property
    def decoder_stats(self) -> dict[str, int]:
        return self._decoder.stats

    @staticmethod
    def _event(f: p.Frame) -> Event:
        try:
            if f.type == _TLM:
                payload = telemetry.full_payload(f.payload)
                if payload is None:
                    return LinkFault("bad_payload", f"telemetry payload {len(f.payload)} bytes, layout "
                                     f"{telemetry.TELEMETRY_BASE_DTYPE.itemsize} or {TELEMETRY_DTYPE.itemsize} (current tail)")
                # raw bytes: decoded in bulk by TelemetryBuffer.take; the tick (first field) times the link
                return Telemetry(f.seq, payload, int.from_bytes(payload[:4], "little"))
            if f.type == _BOOT:
                fields = f.fields()
                return Boot(int(fields["boot_counter"]), fields)
            if f.type == _ACK:
                fields = f.fields()
                return Ack(f.seq, 0, int(fields["cmd_type"]), fields)
            if f.type == _NAK:
                fields = f.fields()
                return Ack(f.seq, int(fields["error"]) or 1, int(fields["cmd_type"]), fields)
            if f.type in _REPLY_TO:
                return Ack(f.seq, 0, _REPLY_TO[f.type], f.fields())
        except p.ProtocolError as exc:
            return LinkFault("bad_payload", str(exc))
        return LinkFault("unknown_type", f"frame type 0x{f.type:02x}")


class SocketByteCount:
    """A pyserial ``socket://`` port whose ``in_waiting`` is the number of bytes received (FIONREAD).

    pyserial's socket handler reports 0 or 1 (a select), so the link's reader (read(1), then
    read(in_waiting)) would take 2 bytes per pass: at 1 kHz telemetry (~64 kB/s) ~32,000 passes a
    second, more than the host keeps up with on a loaded machine, which then falls behind by
    seconds and commands time out. Real serial ports report the count already; Board.connect wraps
    every socket:// port (the simulated board, tsactl sim) in this."""

    def __init__(self, inner: Any) -> None:
        self.__dict__["inner"] = inner

    @property
    def in_waiting(self) -> int:
        try:  # POSIX (FIONREAD); elsewhere pyserial's 0/1 stays
            import array
            import fcntl
            import termios

            count = array.array("i", [0])
            fcntl.ioctl(self.inner._socket.fileno(), termios.FIONREAD, count)
            if count[0] > 0:
                return count[0]
        except (ImportError, AttributeError, OSError):
            pass
        return int(self.inner.in_waiting)

    def __getattr__(self, name: str) -> Any:
        return getattr(self.inner, name)

    def __setattr__(self, name: str, value: Any) -> None:
        setattr(self.inner, name, value)  # timeout, ...


@dataclass
class StreamResult:
    rows_sent: int
    commands: int
    duration_wall_s: float
    ticks: int  # device ticks from the first row to the drain of the last
    underruns: int  # ticks that found the ring empty before the last row was consumed
    interrupted: bool = False
    error: str | None = None
    final_setpoints: dict[int, float] = field(default_factory=dict)
    first_push_tick: int | None = None  # device tick when the first rows were appended
    hold_tick: int | None = None  # device tick when the final hold executed
    underruns_total: int = 0  # including the ticks between the drain and the hold
    reordered: int = 0  # stream frames refused as out of order (TSA_ERR_SEQUENCE) and sent again
    stopped: dict[int, list[str]] = field(default_factory=dict)  # channels a latched fault stopped meanwhile

    @property
    def rows_played(self) -> int | None:
        """Rows the device consumed: each tick from the first push to the hold either played a
        row or counted an underrun. Equals rows_sent unless a command ran twice."""
        if self.first_push_tick is None or self.hold_tick is None:
            return None
        return self.hold_tick - self.first_push_tick - self.underruns_total


_TICK_OFFSET = TELEMETRY_DTYPE.fields["tick"][1]


class TelemetryBuffer:
    """Raw telemetry payloads, decoded in bulk on ``take``; detects device-side gaps by tick.

    ``counts_per_rev`` (one per channel) turns the frames' encoder counts into turns; the Board
    keeps it equal to the device's channel blocks, and each frame is decoded with the value in
    force when it arrived."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._rows: list[tuple[int, bytes, tuple[float, ...]]] = []
        self.last_tick: int | None = None
        self.decimation: int | None = None
        self.tick_gaps = 0  # frames the device skipped (TX full) or the link lost, by tick
        self.last_at = 0.0  # time.monotonic() of the newest frame
        self.counts_per_rev: tuple[float, ...] = DEFAULT_COUNTS_PER_REV

    def add(self, ev: Telemetry) -> None:
        raw: bytes = telemetry.full_payload(ev.payload) or ev.payload
        tick = int.from_bytes(raw[_TICK_OFFSET:_TICK_OFFSET + 4], "little")
        with self._lock:
            if self.last_tick is not None and self.decimation:
                step = (tick - self.last_tick) & 0xFFFFFFFF
                if step > self.decimation:
                    self.tick_gaps += step // self.decimation - 1
            self.last_tick = tick
            self.last_at = time.monotonic()
            self._rows.append((ev.seq, raw, self.counts_per_rev))

    def _take_rows(self, clear: bool) -> list[tuple[int, bytes, tuple[float, ...]]]:
        with self._lock:
            rows = self._rows
            if clear:
                self._rows = []
            else:
                rows = list(rows)
        return rows

    @staticmethod
    def _decode(rows: list[tuple[int, bytes, tuple[float, ...]]]) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        rec = np.frombuffer(b"".join(raw for _, raw, _ in rows), dtype=TELEMETRY_DTYPE)
        cpr = np.array([c for _, _, c in rows], dtype=float).reshape(-1, p.NUM_CHANNELS)
        out = telemetry.decode(rec, cpr)
        out["seq"] = np.fromiter((s for s, _, _ in rows), np.int64, len(rows))
        return rec, out

    def take(self, clear: bool = True) -> dict[str, np.ndarray]:
        """tick, seq (n,) and setpoint_rev, measured_rev, effort_V, faults (n, 4)."""
        return self._decode(self._take_rows(clear))[1]

    def __len__(self) -> int:
        return len(self._rows)


def safe_window(reply_cache: int) -> int:
    """Commands in flight that a device caching its last ``reply_cache`` replies can deduplicate.

    While command j is unacknowledged, up to W-1 older commands (re-sent late) and W-1 newer
    ones can run after it, each pushing a reply into the cache; j's cached reply survives only
    if 2W - 2 <= reply_cache - 1, so W = (reply_cache + 1) // 2 (4 for the firmware's 7)."""
    return max(1, (reply_cache + 1) // 2)


def check_protocol_version(hello: Mapping[str, Any]) -> None:
    """BoardError naming both versions unless the device speaks this host's protocol (HELLO)."""
    device = hello.get("protocol_version")
    host = int(p.lib.TSA_PROTOCOL_VERSION)
    if device != host:
        hint = ("update the firmware (tsactl firmware flash)" if device is None or int(device) < host
                else "update tsactl on this host")
        raise BoardError(f"the device speaks link protocol version {device}, this host speaks version {host} "
                         f"(telemetry and message layouts differ); {hint}")


def _modem_lines(url: str) -> bool:
    """Real ports have DTR (and so the Mega's auto-reset); URLs like socket:// and loop:// do not."""
    return "://" not in url


class Board:
    """A connected board. Build with :meth:`connect`."""

    def __init__(self, link: Link, codec: WireCodec, url: str) -> None:
        self.link = link
        self.codec = codec
        self.url = url
        self.tlm = TelemetryBuffer()
        self.hello: dict[str, Any] = {}
        self.resets: list[dict[str, Any]] = []
        self.on_reset: Callable[[dict[str, Any]], None] | None = None
        self._best_free: tuple[int, int] | None = None  # (tick, free_slots) of the newest executed command
        self._free_lock = threading.Lock()
        self._keepalive_stop = threading.Event()
        self._keepalive: threading.Thread | None = None
        #: why the link is dead (a keep-alive that went unanswered, a closed transport), once it is
        self.link_failure: LinkError | None = None
        self._tick_period_s: float | None = None
        self.stream_first_tick: int | None = None
        #: called with each raw telemetry frame on the link's reader thread (tsactl.device.owner
        #: fans them out to watchers); must return at once
        self.telemetry_taps: list[Callable[[Telemetry], None]] = []

    @property
    def tick_period_s(self) -> float | None:
        """The device's control tick, s (None before connect); the link times retransmissions by it too."""
        return self._tick_period_s

    @tick_period_s.setter
    def tick_period_s(self, value: float | None) -> None:
        self._tick_period_s = value
        self.link.device_tick_s = value

    # ---- connection ----------------------------------------------------------------
    @classmethod
    def connect(cls, url: str, *, baudrate: int = 1_000_000, reset: bool | None = None, boot_timeout_s: float = 4.0,
                reply_timeout_s: float = 2.0, config: LinkConfig | None = None,
                wrap: Callable[[Any], Any] | None = None, keepalive_s: float | None = 0.1,
                exclusive: bool = False) -> Board:
        """Open ``url`` and greet the device.

        ``reset``: None (default) resets real ports (the Mega resets when the port opens anyway)
        and not URLs without modem lines; True/False forces it (see ``tsactl.device.transport`` for the
        per-OS DTR behaviour). After a reset the boot announcement must arrive within
        ``boot_timeout_s``. ``wrap`` wraps the transport (fault injection in tests).
        ``keepalive_s`` sends a status request when the link was idle that long, so the device's
        host lease (``lease_timeout_ms``) does not expire while a script thinks. ``exclusive``
        locks a serial device (flock, POSIX): a second exclusive open fails instead of sharing it.
        """
        do_reset = _modem_lines(url) if reset is None else reset
        transport = open_transport(url, baudrate, reset=do_reset, exclusive=exclusive)
        if url.startswith("socket://"):
            transport = SocketByteCount(transport)
        if do_reset and _modem_lines(url):
            pulse_reset(transport)
        if wrap is not None:
            transport = wrap(transport)
        codec = WireCodec()
        # reply_timeout_s bounds the retries of one command: 8 tries with a capped back-off
        rto0 = min(0.2, reply_timeout_s / 8)
        cfg = config or LinkConfig(window=safe_window(p.LINK_REPLY_CACHE), rto_initial_s=rto0, rto_min_s=min(0.02, rto0),
                                   rto_max_s=max(rto0, reply_timeout_s / 4), give_up_after_s=reply_timeout_s)
        board = cls(None, codec, url)  # type: ignore[arg-type]  # the link needs the board's callbacks
        link = Link(transport, codec, cfg, on_telemetry=board._on_telemetry, on_boot=board._on_boot)
        board.link = link
        try:
            if do_reset:
                boot = link.wait_boot(boot_timeout_s)
                if boot is None:
                    raise LinkTimeout(f"no boot announcement from {url} within {boot_timeout_s} s after reset; "
                                      "is the tsa firmware flashed (tsactl firmware flash) and the baud rate right?")
            link.clear_boot()
            board.hello = board._request("ping")  # also clears the device's reply cache: a fresh session
            check_protocol_version(board.hello)
            link.note_boot_count(int(board.hello["boot_counter"]))
            cfg.window = min(cfg.window, int(board.hello["link_window"]), safe_window(int(board.hello["reply_cache"])))
            g = board.get_params("global")
            board.tick_period_s = g["tick_period_us"] * 1e-6
            board.tlm.decimation = int(g["telemetry_decimation"]) or None
            board._refresh_counts_per_rev()
        except BaseException:
            link.close()
            raise
        if keepalive_s:
            board._keepalive = threading.Thread(target=board._keepalive_loop, args=(keepalive_s,), daemon=True,
                                                name="tsactl-keepalive")
            board._keepalive.start()
        return board

    def close(self) -> None:
        self._keepalive_stop.set()
        if self._keepalive is not None:
            self._keepalive.join(timeout=2.0)
        self.link.close()

    def __enter__(self) -> Board:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _keepalive_loop(self, period_s: float) -> None:
        sent: Any = None  # the last keep-alive, until answered: a failed one means the link is dead
        while not self._keepalive_stop.wait(period_s):
            try:
                if sent is not None and sent.done:
                    sent.result(0)  # raises what the link found: LinkTimeout (no answer), LinkClosed, DeviceReset
                    sent = None
                if sent is None and self.link.in_flight == 0 and time.monotonic() - self._last_command_s() > period_s:
                    sent = self.link.submit(p.MSG_IDS["get_status"], b"", block_s=period_s)
            except DeviceReset:
                sent = None  # the commands in flight learn it too; the link itself still works
            except LinkTimeout as exc:
                if sent is None:
                    continue  # the window stayed full for a period: the commands in it time out by themselves
                self.link_failure = LinkTimeout(f"the board stopped answering (keep-alive: {exc})")
                return
            except LinkError as exc:
                self.link_failure = exc
                return

    def check_link(self) -> None:
        """Raise what ended the link (LinkTimeout: the board stopped answering; LinkClosed: the
        transport closed, e.g. another host took the simulated board's socket), if it ended."""
        if self.link_failure is not None:
            raise self.link_failure
        self.link.check_open()

    def _last_command_s(self) -> float:
        return getattr(self, "_last_cmd", 0.0)

    # ---- events --------------------------------------------------------------------
    def _on_telemetry(self, ev: Telemetry) -> None:
        self.tlm.add(ev)
        for tap in self.telemetry_taps:
            tap(ev)

    def _on_boot(self, ev: Boot) -> None:
        info = dict(ev.payload or {})
        info["host_time_s"] = time.time()
        self.resets.append(info)
        if self.on_reset:
            self.on_reset(info)

    # ---- commands ------------------------------------------------------------------
    def _note_free(self, ack: Ack) -> None:
        payload = ack.payload or {}
        if "tick" in payload and ("free_slots" in payload or "stream_free" in payload):
            tick = int(payload["tick"])
            free = int(payload.get("free_slots", payload.get("stream_free")))
            with self._free_lock:
                best = self._best_free
                if best is None or tick > best[0] or (tick == best[0] and free < best[1]):
                    self._best_free = (tick, free)

    def _check(self, ack: Ack) -> dict[str, Any]:
        self._note_free(ack)
        if ack.status != 0 and ack.payload is not None and "error" in ack.payload:
            raise DeviceRefused(ack.payload)
        return dict(ack.payload or {})

    def _request(self, msg: str, **fields: Any) -> dict[str, Any]:
        self._last_cmd = time.monotonic()
        return self._check(self.link.command(p.msg_id(msg), p.pack(msg, **fields)))

    def ping(self) -> dict[str, Any]:
        """HELLO of the device. Clears the device's reply cache: not while commands are in flight."""
        self.link.drain()
        return self._request("ping")

    def status(self) -> dict[str, Any]:
        return self._request("get_status")

    def diag(self) -> dict[str, Any]:
        return self._request("get_diag")

    def get_params(self, block: str, channel: int = 1) -> dict[str, Any]:
        ch = 0 if block in BOARD_BLOCKS else channel_index(channel)
        r = self._request("get_params", block=p.block_id(block), channel=ch)
        return p.unpack_params(block, bytes(r["data"][: r["len"]]))

    def set_params(self, block: str, values: Mapping[str, Any], channel: int = 1,
                   base: Mapping[str, Any] | None = None) -> None:
        """Write a block; fields not in ``values`` keep the device's current values."""
        ch = 0 if block in BOARD_BLOCKS else channel_index(channel)
        if base is None:
            base = self.get_params(block, channel)
        data = p.pack_params(block, values, base=base)
        self._request("set_params", block=p.block_id(block), channel=ch, len=len(data), data=data)
        if block == "global":
            self.tick_period_s = float(p.unpack_params("global", data)["tick_period_us"]) * 1e-6
            self.tlm.decimation = int(p.unpack_params("global", data)["telemetry_decimation"]) or None
        elif block == "channel":
            self._set_counts_per_rev(channel, float(p.unpack_params("channel", data)["counts_per_rev"]))

    def _set_counts_per_rev(self, channel: int, cpr: float) -> None:
        values = list(self.tlm.counts_per_rev)
        values[channel_index(channel)] = cpr
        self.tlm.counts_per_rev = tuple(values)

    def _refresh_counts_per_rev(self) -> None:
        """Telemetry reports encoder counts: read each channel's counts_per_rev to give turns."""
        self.tlm.counts_per_rev = tuple(float(self.get_params("channel", ch)["counts_per_rev"])
                                        for ch in CHANNEL_NUMBERS)

    def save_params(self, wait_s: float = 10.0) -> None:
        """Save to EEPROM and wait until the write finished (STATUS.eeprom_busy clears)."""
        self._request("save_params", abort_after_bytes=0)
        end = time.monotonic() + wait_s
        while self.status()["eeprom_busy"]:
            if time.monotonic() > end:
                raise BoardError(f"EEPROM save still busy after {wait_s} s")
            time.sleep(0.02)

    def load_defaults(self) -> None:
        self._request("load_defaults")
        g = self.get_params("global")
        self.tick_period_s = g["tick_period_us"] * 1e-6
        self.tlm.decimation = int(g["telemetry_decimation"]) or None
        self.tlm.counts_per_rev = DEFAULT_COUNTS_PER_REV

    def estop(self) -> None:
        """ESTOP: sent ahead of every command waiting for the link window (a stream's frames)."""
        self._last_cmd = time.monotonic()
        self._check(self.link.submit(p.msg_id("estop"), p.pack("estop"), priority=True).result())

    def clear_faults(self, channels: Iterable[int] = (1, 2, 3, 4), keep: Iterable[str] = ()) -> None:
        """Clear the faults of ``channels`` except those named in ``keep`` (``protocol.FAULT_BITS``
        names). Without ``keep`` the latched ones go too (e-stop, limit, stall): the explicit clear
        of ``tsactl stop --clear``. A host taking over after its lease expired keeps ("limit",
        "stall", "estop"): prepare_to_move. The keep byte holds bits 0-7; "driver" (bit 8) stays
        whenever anything is kept (the device clears it only with keep 0)."""
        bits = sum(p.FAULT_BITS[name] for name in set(keep))
        if bits & ~0xFF and not bits & 0xFF:
            raise ValueError(f"keep {sorted(set(keep))}: the driver fault stays only beside a kept bit 0-7 "
                             "(the device clears it with keep 0)")
        self._request("clear_faults", mask=channel_mask(channels), keep=bits & 0xFF)

    def flush(self) -> None:
        """Empty the device's setpoint ring: channels that stream hold where they are (their
        measured position). An interrupted run flushes, so the next starts from an empty ring."""
        self._request("flush_setpoints")

    def prepare_to_move(self, channels: Iterable[int], what: str = "the command") -> dict[int, list[str]]:
        """Before channels move: FaultsLatched when one has a fault only an explicit clear_faults()
        clears (tsactl.device.faults.NEEDS_CLEAR); otherwise the lease expiry and the flags left by
        the last command are cleared on them. Returns what was cleared, by channel."""
        chans = sorted(set(channels))
        channel_mask(chans)  # ValueError naming a channel out of range
        bits = {ch: int(b) for ch, b in zip(CHANNEL_NUMBERS, self.status()["faults"])}
        latched = fault_bits.blocking(bits, chans)
        if latched:
            raise FaultsLatched(what, latched)
        stale = {ch: fault_bits.names(bits[ch]) for ch in chans if bits[ch] & fault_bits.CLEARED_BY_A_NEW_COMMAND}
        if stale:  # keep: a latched fault arriving since the status read stays latched
            self.clear_faults(stale, keep=fault_bits.names(fault_bits.NEEDS_CLEAR))
        return stale

    def zero_encoders(self, channels: Iterable[int]) -> None:
        self._request("zero_encoders", mask=channel_mask(channels))

    def set_telemetry(self, decimation: int) -> None:
        self._request("set_telemetry", decimation=int(decimation))
        self.tlm.decimation = int(decimation) or None

    def hold(self, setpoints: Mapping[int, float]) -> dict[str, Any]:
        """Channels in ``setpoints`` (1-based) hold the given value in their setpoint space."""
        values = [0.0] * p.NUM_CHANNELS
        for ch, v in setpoints.items():
            values[channel_index(ch)] = float(v)
        return self._request("set_setpoint", value=values, mask=channel_mask(setpoints))

    def set_bend_space(self, on: bool = True) -> None:
        """The arm's channels (ARM_CHANNELS, TSAs 1-3) together in the device's bending space
        (``on``), or back in the turns space."""
        space = p.SETPOINT_SPACES["bend" if on else "turns"]
        for ch in ARM_CHANNELS:
            self.set_params("channel", {"setpoint_space": space}, channel=ch)

    def set_voltage_space(self, channels: Iterable[int], on: bool = True) -> None:
        """Channels (1-based) in the device's open-loop voltage space (``on``: held and streamed
        values are volts, clamped to +-min(max_effort_v, supply_voltage_v); soft limits, lease and
        stall still stop the channel), or back in the turns space (holding where they are)."""
        space = p.SETPOINT_SPACES["voltage" if on else "turns"]
        for ch in channels:
            self.set_params("channel", {"setpoint_space": space}, channel=ch)

    def drive_volts(self, volts: Mapping[int, float]) -> dict[str, Any]:
        """Channels in ``volts`` (1-based, in the voltage space: set_voltage_space) driven open loop
        at the given voltage until the next setpoint (a stream running dry, a flush or the lease
        expiry hold the position instead)."""
        return self.hold(volts)

    def bend(self, bend_rad: float, direction_rad: float) -> dict[str, Any]:
        """Hold the arm at bend beta_d and direction alpha_d (radians; channels in the bending
        space, set_bend_space): the device computes the three motors' turns with its inverse
        model, clamping beta_d to [0, pi/3] (fault SP_CLAMPED on the three channels)."""
        values = [float(bend_rad), float(direction_rad)] + [0.0] * (p.NUM_CHANNELS - 2)
        return self._request("set_setpoint", value=values, mask=channel_mask(ARM_CHANNELS))

    def telemetry(self, clear: bool = True) -> dict[str, np.ndarray]:
        """Telemetry received so far: tick, seq, setpoint_rev/measured_rev/effort_V/faults as (n, 4)."""
        return self.tlm.take(clear)

    # ---- streaming -----------------------------------------------------------------
    def stream_free_estimate(self, capacity: int, in_flight_slots: int) -> int:
        """Free slots in the device ring now, at least: the newest executed command's report plus
        one slot per tick since (seen in telemetry; a row played takes one or two), minus the
        slots of rows sent but not acknowledged."""
        with self._free_lock:
            best = self._best_free
        if best is None:
            return 0
        tick_now = self.tlm.last_tick
        elapsed = 0 if tick_now is None else max(0, (tick_now - best[0]) & 0xFFFFFFFF if tick_now >= best[0] else 0)
        return max(0, min(capacity, best[1] + elapsed) - in_flight_slots)

    def stream(self, traj: Trajectory, *, stop: threading.Event | None = None,
               progress: Callable[[int, int], None] | None = None, wall_timeout_s: float | None = None,
               pipeline: int | None = None) -> StreamResult:
        """Play a trajectory through the device's setpoint ring, one row per control tick.

        Keeps the ring topped up without ever overfilling it (so no row is refused), then waits
        for it to drain and holds the final setpoint. ``stop`` set (e.g. on Ctrl-C) ends early:
        the device's ring is flushed and the channels hold where they are, in turns, whatever their
        space (``final_setpoints``: those turns). An exception on the host flushes too, then propagates;
        a device reset (DeviceReset) or a dead link (LinkTimeout, LinkClosed) propagates at once
        (the device's lease expiry empties its ring). A channel with an e-stop, a limit or a stall
        latched refuses the stream (FaultsLatched; prepare_to_move).

        ``pipeline``: stream commands in flight, 1..the link window (default: the window). Every
        frame names the running index of its first row; the device appends only the row it
        expects next, re-acknowledges a frame it already appended and refuses a gap
        (TSA_ERR_SEQUENCE, naming its next row). A frame lost and overtaken is so refused and
        sent again from the row the device names: rows play exactly once, in order, at any
        depth (``StreamResult.reordered`` counts the refused frames).
        """
        self._streamed_rows = False
        try:
            return self._stream(traj, stop, progress, wall_timeout_s, pipeline)
        except (DeviceReset, LinkTimeout, LinkClosed):
            raise
        except BaseException:
            if self._streamed_rows:  # nothing queued may play after the host gave up on the stream
                with contextlib.suppress(LinkError, BoardError):
                    self.flush()
            raise

    def _stream(self, traj: Trajectory, stop: threading.Event | None, progress: Callable[[int, int], None] | None,
                wall_timeout_s: float | None, pipeline: int | None) -> StreamResult:
        if self.tick_period_s is None:
            raise BoardError("tick period unknown: connect() first")
        if pipeline is None:
            pipeline = self.link.config.window
        if not 1 <= pipeline <= self.link.config.window:
            raise ValueError(f"pipeline={pipeline} must be 1..{self.link.config.window} (the link window)")
        _, rows = traj.sample(self.tick_period_s)
        mask = channel_mask(traj.channels)
        self.prepare_to_move(traj.channels, "the stream")
        full = np.zeros((rows.shape[0], p.NUM_CHANNELS))
        for j, ch in enumerate(traj.channels):
            full[:, channel_index(ch)] = rows[:, j]
        capacity = int(self.hello["stream_capacity"])  # 8-byte slots
        spaces = {self._space(ch) for ch in traj.channels}
        plan = _stream_plan(full, self.tlm.counts_per_rev, spaces == {"motor_rev"},
                            bend_only=sorted(traj.channels) == list(ARM_CHANNELS) and spaces == {"bend_rad"})
        max_rows, cum_slots = plan.max_rows, plan.cum_slots
        self.stream_first_tick = None  # device tick of the first push, once acknowledged
        st0 = self.status()  # also a fresh free-slot report
        underruns0 = int(st0["underruns"])
        base_row = int(st0["stream_next_row"])  # the device's running row index of full[0]
        boots0 = len(self.resets)
        in_flight: list[tuple[Any, int, int, int]] = []  # (PendingCommand, slots, submission index, first row)
        ack_ticks: dict[int, int] = {}  # submission index -> device tick of execution
        sent = commands = refused = 0
        t0 = time.monotonic()
        last_poll = 0.0
        probe: Any = None  # a GET_STATUS in flight while waiting for room with no telemetry arriving
        interrupted = False
        n = full.shape[0]
        silent_s = max(0.1, 4 * self.tick_period_s * (self.tlm.decimation or 1))  # telemetry this late: ask

        def wait_for_room() -> None:
            """The ring is well fed: wait for rows to play. Telemetry ticks tell how many did; when
            it stops coming, a status request tells (and fails, ending the stream, on a dead link)."""
            nonlocal probe
            if probe is not None and probe.done:
                self._note_free(probe.result(0))  # raises LinkTimeout / LinkClosed / DeviceReset
                probe = None
            if probe is None and time.monotonic() - max(self.tlm.last_at, self._last_command_s()) > silent_s:
                self._last_cmd = time.monotonic()
                probe = self.link.submit(p.msg_id("get_status"), b"", block_s=silent_s)
            if in_flight:
                in_flight[0][0].wait(0.002)
            else:
                time.sleep(0.0005)

        def settle(cmd: Any, index: int, start: int, timeout: float | None) -> None:
            nonlocal sent, refused
            ack = cmd.result(timeout)  # raises LinkTimeout / DeviceReset
            nak = ack.payload if ack.status != 0 and isinstance(ack.payload, dict) else None
            if nak is not None and int(nak.get("error", -1)) == int(lib.TSA_ERR_SEQUENCE):
                # Out of order (an earlier frame was lost and re-sent, or is still on its way): the
                # rows from the device's next row on (at least this frame's) are sent again.
                refused += 1
                expected = (int(nak["next_row"]) - base_row) & 0xFFFF
                expected = expected if expected <= n else 0  # behind the stream start: not ours
                sent = min(sent, max(start, expected))
                return
            reply = self._check(ack)  # raises DeviceRefused
            ack_ticks[index] = int(reply["tick"])
            if self.stream_first_tick is None or ack_ticks[index] < self.stream_first_tick:
                self.stream_first_tick = ack_ticks[index]

        def reap() -> None:
            nonlocal in_flight
            keep = []
            for entry in in_flight:
                if entry[0].done:
                    settle(entry[0], entry[2], entry[3], 0)
                else:
                    keep.append(entry)
            in_flight = keep

        while sent < n or in_flight:
            if stop is not None and stop.is_set():
                interrupted = True
                break
            self.check_link()
            if len(self.resets) > boots0:
                raise DeviceReset(f"device rebooted during the stream after {sent} of {n} rows")
            if wall_timeout_s is not None and time.monotonic() - t0 > wall_timeout_s:
                raise LinkTimeout(f"stream not finished after {wall_timeout_s} s wall time ({sent}/{n} rows)")
            reap()
            if len(in_flight) >= pipeline or (sent >= n and in_flight):
                in_flight[0][0].wait(0.01)
                continue
            if sent >= n:
                break
            slots_in_flight = sum(entry[1] for entry in in_flight)
            free = self.stream_free_estimate(capacity, slots_in_flight)
            fits = int(np.searchsorted(cum_slots, cum_slots[sent] + free, side="right")) - 1 - sent  # rows in `free` slots
            whole = plan.frame_rows(sent)  # a full frame from row `sent`
            k = min(whole, fits)
            queued = capacity - free - slots_in_flight  # slots the device still has to play
            if k < whole and (in_flight or queued > capacity // 4):
                wait_for_room()  # for a full frame while the ring is well fed
                continue
            if k <= 0:
                now = time.monotonic()
                if now - last_poll > 0.01:  # no telemetry, nothing in flight: ask for the ring state
                    last_poll = now
                    self._note_free(self.link.command(p.msg_id("get_status")))
                else:
                    time.sleep(0.0005)
                continue
            self._last_cmd = time.monotonic()
            msg, payload = plan.frame(sent, k, mask, (base_row + sent) & 0xFFFF)
            cmd = self.link.submit(msg, payload)
            self._streamed_rows = True
            in_flight.append((cmd, int(cum_slots[sent + k] - cum_slots[sent]), commands, sent))
            sent += k
            commands += 1
            if progress is not None:
                progress(sent, n)
        for cmd, _, index, start in in_flight:  # interrupted: settle what was sent
            settle(cmd, index, start, None)
        reordered = refused
        final = {ch: float(full[min(sent, n) - 1, channel_index(ch)]) for ch in traj.channels} if sent else {}
        if interrupted:
            # The queued rows go and every streaming channel holds where it is, in turns, whatever
            # its space: a model, bending or voltage channel forgets its value (no row sent ahead of
            # the stop is held: a voltage channel would drive on, a bending one move on).
            self.flush()
            last = self.status()
            final = {ch: float(last["setpoint_turns"][channel_index(ch)]) for ch in traj.channels}
            return StreamResult(sent, commands, time.monotonic() - t0, 0, 0, True, None, final,
                                self.stream_first_tick, reordered=reordered)
        st = self.status()
        drain_tick = int(st["tick"]) + int(st["stream_rows"])  # one row a tick
        drain_end = time.monotonic() + 3 * capacity * self.tick_period_s + self.link.config.give_up_after_s
        while int(st["stream_free"]) < capacity:  # wait for the ring to drain
            if len(self.resets) > boots0:
                raise DeviceReset(f"device rebooted while the last {int(st['stream_rows'])} rows played")
            if time.monotonic() > drain_end:
                raise LinkTimeout(f"the device's ring did not drain: {int(st['stream_rows'])} rows still queued "
                                  f"at tick {int(st['tick'])} (is the board's control tick running?)")
            time.sleep(0.002)
            st = self.status()
        # a channel that a latched fault stopped meanwhile (a stall, a limit, an e-stop) refuses a
        # hold; the others hold the last row
        bits = {ch: int(b) for ch, b in zip(CHANNEL_NUMBERS, st["faults"])}
        stopped = {ch: fault_bits.names(bits[ch] & fault_bits.STOPPING) for ch in traj.channels
                   if bits[ch] & fault_bits.STOPPING}
        holding = {ch: v for ch, v in final.items() if ch not in stopped}
        ack = self.hold(holding) if holding else self.status()
        tail = max(0, int(ack["tick"]) - drain_tick)
        st_end = self.status()
        total = int(st_end["underruns"]) - underruns0
        return StreamResult(sent, commands, time.monotonic() - t0, drain_tick - int(st0["tick"]), max(0, total - tail),
                            False, None, final, self.stream_first_tick, int(ack["tick"]), total, reordered, stopped)

    def wait_stream_drained(self, timeout_s: float | None = None) -> None:
        """Wait until the device has played every queued stream row (a model upload borrows the
        ring's memory as its staging area). Default bound: 3x the rows' play time + 1 s."""
        queued = int(self.status()["stream_rows"])
        if queued <= 0:
            return
        if timeout_s is None:
            timeout_s = 3 * queued * (self.tick_period_s or 0.0) + 1.0
        end = time.monotonic() + timeout_s
        while queued > 0:
            if time.monotonic() > end:
                raise BoardError(f"{queued} stream rows still queued after {timeout_s:.1f} s; a model upload needs "
                                 "the setpoint ring empty (its memory is the staging area)")
            time.sleep(0.005)
            queued = int(self.status()["stream_rows"])

    # ---- model upload (MODEL_CHUNK / MODEL_COMMIT, docs/protocol.md) ----
    def upload_model(self, kind: int, channel: int, data: bytes) -> None:
        """Stage ``data`` in chunks and commit it as a model of ``kind`` for ``channel`` (1-based),
        once queued stream rows have played (the staging area is the stream ring's memory).
        Raises DeviceRefused naming the failed check; the device then keeps its previous model."""
        index = channel_index(channel)
        staging = int(lib.TSA_MODEL_STAGING_BYTES)
        if not 0 < len(data) <= staging:
            raise ValueError(f"a model is 1..{staging} bytes (the device's staging area), got {len(data)}")
        step = int(lib.TSA_MODEL_CHUNK_MAX_BYTES)
        self.wait_stream_drained()
        for off in range(0, len(data), step):
            part = data[off : off + step]
            self._request("model_chunk", offset=off, len=len(part), data=part + bytes(step - len(part)))
        self._request("model_commit", kind=kind, channel=index, size=len(data))

    def upload_preisach(self, model: Any, channel: int) -> None:
        """Push a ``tsactl.models.preisach.PreisachModel`` (L <= TSA_MODEL_PREISACH_MAX_LEVELS) to the device."""
        self.upload_model(int(lib.TSA_MODEL_KIND_PREISACH), channel, preisach_model_bytes(model))

    def upload_tcs_lut(self, lut: Any, channel: int) -> None:
        """Push a TCS lookup table (``tsactl.models.tcs.build_lut``: a cffi ``tsa_coil_lut_t *``) to the device."""
        self.upload_model(int(lib.TSA_MODEL_KIND_TCS_LUT), channel, bytes(ffi.buffer(lut)))

    def models(self) -> dict[str, Any]:
        """MODELS: sensors and model spaces in full precision (tsa_msg_models_t)."""
        return self._request("get_models")

    def adaptive(self) -> dict[str, Any]:
        """ADAPTIVE: the adaptive space's estimates, state and tick cost (tsa_msg_adaptive_t)."""
        return self._request("get_adaptive")

    def bend_loop(self) -> dict[str, Any]:
        """BEND_LOOP: the bending space's IMU loop: TSA_BEND_LOOP_* state bits, the correction and the
        last error as bend-plane x, y (0.01 deg), the reports it used (tsa_msg_bend_loop_t)."""
        return self._request("get_bend_loop")

    def _space(self, ch: int) -> str:
        return SPACE_NAMES.get(int(self.get_params("channel", ch)["setpoint_space"]), "?")


@dataclass
class _StreamPlan:
    """How Board.stream cuts rows into frames, and the ring slots each row takes.

    Turns-space channels only: STREAM_COUNTS (10 rows a frame, encoder counts: the first row,
    then int16 changes; a change beyond int16 starts a new frame). The arm's three channels in the
    bending space: STREAM_BEND (10 rows a frame, beta_d and alpha_d: channel 1's and 2's columns).
    Else STREAM_SETPOINTS (5 rows, floats in each channel's space). ``cum_slots[i]``: slots of rows
    [0, i), counting a row as one only when the device surely stores it narrow (tsa/messages.h,
    TSA_STREAM_NARROW_MAX_DELTA: counts, and a change from the row before within int16; clamping
    to the soft limits only shrinks changes) and as two otherwise, the first row included (its
    base is not known). A bending row is two: the device stores the turns of its own inverse,
    narrow or wide by counts the host does not compute."""

    values: np.ndarray             # (n, 4): turns (or the channels' spaces)
    counts: np.ndarray | None      # (n, 4) int64 for STREAM_COUNTS
    follows: np.ndarray            # (n,) bool: row i may follow row i - 1 in a STREAM_COUNTS frame
    cum_slots: np.ndarray
    max_rows: int
    bend: bool = False             # STREAM_BEND: (beta_d, alpha_d) in columns 0 and 1

    def frame_rows(self, start: int) -> int:
        """Rows of a full frame from row ``start``."""
        k = min(self.max_rows, self.values.shape[0] - start)
        if self.counts is not None and k > 1:
            breaks = np.flatnonzero(~self.follows[start + 1 : start + k])
            if breaks.size:
                k = int(breaks[0]) + 1
        return k

    def frame(self, start: int, k: int, mask: int, first_row: int) -> tuple[int, bytes]:
        """(message id, payload) of the frame of rows [start, start + k)."""
        if self.bend:
            pairs = np.zeros((self.max_rows, 2))
            pairs[:k] = self.values[start : start + k, :2]
            return p.msg_id("stream_bend"), p.pack("stream_bend", rows=k, mask=mask, first_row=first_row,
                                                   row=pairs.tolist())
        if self.counts is None:
            chunk = np.zeros((self.max_rows, p.NUM_CHANNELS))
            chunk[:k] = self.values[start : start + k]
            return p.msg_id("stream_setpoints"), p.pack("stream_setpoints", rows=k, mask=mask, first_row=first_row,
                                                        value=chunk.tolist())
        change = np.zeros((self.max_rows - 1, p.NUM_CHANNELS), dtype=np.int64)
        change[: k - 1] = np.diff(self.counts[start : start + k], axis=0)
        return p.msg_id("stream_counts"), p.pack("stream_counts", rows=k, mask=mask, first_row=first_row,
                                                 first=self.counts[start].tolist(), change=change.tolist())


def _stream_plan(full: np.ndarray, counts_per_rev: Any, turns_only: bool, bend_only: bool = False) -> _StreamPlan:
    """The plan of rows ``full`` (n, 4): ``turns_only`` every channel streamed is in the turns
    space, ``bend_only`` the channels streamed are the arm's three in the bending space."""
    n = full.shape[0]
    limit = int(lib.TSA_STREAM_NARROW_MAX_DELTA)
    if turns_only:
        counts = np.rint(full * np.asarray(counts_per_rev, dtype=float)[None, :]).astype(np.int64)
        step = np.abs(np.diff(counts, axis=0)).max(axis=1, initial=0) if n > 1 else np.zeros(0, np.int64)
        follows = np.concatenate([[False], step <= limit])
        max_rows = int(lib.TSA_STREAM_COUNTS_MAX_ROWS)
    else:
        most = lib.TSA_STREAM_BEND_MAX_ROWS if bend_only else p.STREAM_MAX_TICKS
        counts, follows, max_rows = None, np.zeros(n, bool), int(most)
    cum_slots = np.concatenate([[0], np.cumsum(np.where(follows, 1, 2))])
    return _StreamPlan(full, counts, follows, cum_slots, max_rows, bend=bend_only and not turns_only)


def preisach_model_bytes(model: Any) -> bytes:
    """What MODEL_COMMIT kind PREISACH takes: the header and the L(L+1)/2 used densities of a
    ``tsa_preisach_params_t`` (validated here by the same C the device runs)."""
    from tsactl.models.preisach import PreisachOperator, cell_count

    lmax = int(lib.TSA_MODEL_PREISACH_MAX_LEVELS)
    if model.levels > lmax:
        raise ValueError(f"the device holds Preisach models of L <= {lmax} levels, this one has L = {model.levels}")
    op = PreisachOperator(model)  # raises on a density the device's table init would refuse
    used = int(ffi.offsetof("tsa_preisach_params_t", "density")) + 4 * cell_count(model.levels)
    return bytes(ffi.buffer(op._params))[:used]


__all__ = ["Board", "BoardError", "DeviceRefused", "DeviceReset", "FaultsLatched", "LinkError", "LinkTimeout", "StreamResult",
           "TransportError", "WireCodec", "SPACE_CODES"]
