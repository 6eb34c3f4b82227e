"""The link protocol, learnt from the shared C headers through cffi (no second layout table).

* Messages come from the one table of ``tsa/messages.h`` (``TSA_MESSAGES``, read through
  ``tsa_msg_desc_get``): ID, name, direction, kind (query, effect...), reply and payload size.
  The payload of message ``<name>`` is the struct ``tsa_msg_<name>_t`` (no struct: empty payload).
* Payloads are packed and unpacked with ``ffi.new`` / ``ffi.buffer`` on those structs, so the
  field names, types, array sizes and padding are the C compiler's.
* Frames are encoded and decoded by the shared C codec (``tsa_frame_encode``,
  ``tsa_frame_decoder_t``), the same code the firmware runs.
* Parameter blocks, their field descriptor table and the texts of their cross-field rules come
  from ``tsa/params.h``; the texts of the model-upload checks from ``tsa_model_check_text``.

See docs/protocol.md for the frame format and the acknowledgement rules.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

from tsactl.device.channels import channel_number
from tsactl.native._tsa_c import ffi, lib

class ProtocolError(ValueError):
    """A payload or frame does not match the protocol declared in the shared headers."""


def _constants(prefix: str) -> dict[str, int]:
    return {name[len(prefix):]: int(getattr(lib, name)) for name in dir(lib) if name.startswith(prefix)}


def _text(ptr: Any) -> str | None:
    return None if ptr == ffi.NULL else ffi.string(ptr).decode()


_KIND_NAMES: dict[int, str] = {v: name.lower() for name, v in _constants("TSA_MSG_KIND_").items()}


@dataclass(frozen=True)
class Message:
    """One row of the message table (tsa/messages.h TSA_MESSAGES)."""

    name: str
    id: int
    to_device: bool
    kind: str  # "session", "query", "effect" (commands), "reply", "event" (device messages)
    reply: str | None  # a command's answer besides NAK; None for device messages
    payload_size: int

    @property
    def is_query(self) -> bool:
        """Only reads: a repeated sequence number runs it again (its reply is not cached)."""
        return self.kind == "query"


def _message_table() -> dict[str, Message]:
    desc = ffi.new("tsa_msg_desc_t *")
    rows = []
    for i in range(int(lib.tsa_msg_count())):
        if lib.tsa_msg_desc_get(i, desc) != lib.TSA_OK:
            raise ProtocolError(f"tsa_msg_desc_get({i}) failed")
        rows.append((ffi.string(desc.name).decode(), int(desc.id), int(desc.direction) == lib.TSA_MSG_TO_DEVICE,
                     _KIND_NAMES[int(desc.kind)], int(desc.reply_id), int(desc.payload_size)))
    names = {mid: name for name, mid, *_ in rows}
    if len(names) != len(rows):
        raise ProtocolError("two messages share one ID in tsa/messages.h")
    return {name: Message(name, mid, to_device, kind, names[reply] if reply else None, size)
            for name, mid, to_device, kind, reply, size in rows}


#: message name (lower case, e.g. "set_params") -> its row of the message table
MESSAGES: dict[str, Message] = _message_table()
#: message name -> type ID
MSG_IDS: dict[str, int] = {name: m.id for name, m in MESSAGES.items()}
#: type ID -> message name
MSG_NAMES: dict[int, str] = {m.id: name for name, m in MESSAGES.items()}

MAX_PAYLOAD: int = int(lib.TSA_FRAME_MAX_PAYLOAD)
FRAME_OVERHEAD: int = int(lib.TSA_FRAME_OVERHEAD)
NUM_CHANNELS: int = int(lib.TSA_NUM_CHANNELS)
LINK_WINDOW: int = int(lib.TSA_LINK_WINDOW)
LINK_REPLY_CACHE: int = int(lib.TSA_LINK_REPLY_CACHE)
LINK_EXECUTED_LOG: int = int(lib.TSA_LINK_EXECUTED_LOG)
STREAM_MAX_TICKS: int = int(lib.TSA_STREAM_MAX_TICKS)
NO_FIELD: int = int(lib.TSA_NO_FIELD)



@dataclass(frozen=True)
class Code:
    """A fault bit or a drive state, as tsa/messages.h declares it (TSA_FAULTS, TSA_DRIVE_STATES)."""

    name: str
    value: int
    text: str
    latched: bool = False  # faults: takes the channel out of the host's control until CLEAR_FAULTS


def _code_table(count: Any, get: Any) -> list[Code]:
    desc = ffi.new("tsa_code_desc_t *")
    rows = []
    for i in range(int(count())):
        if get(i, desc) != lib.TSA_OK:
            raise ProtocolError(f"code table row {i} failed")
        rows.append(Code(ffi.string(desc.name).decode(), int(desc.value), _text(desc.text) or "",
                         int(desc.kind) == lib.TSA_FAULT_KIND_LATCHED))
    return rows


#: the channel fault bits, in bit order (tsa/messages.h TSA_FAULTS)
FAULTS: list[Code] = _code_table(lib.tsa_fault_count, lib.tsa_fault_desc_get)
#: fault bit -> name ("sp_clamped", ...)
FAULT_NAMES: dict[int, str] = {f.value: f.name for f in FAULTS}
#: fault name -> bit, and "stopping": the latched faults (LIMIT, STALL, LEASE, ESTOP)
FAULT_BITS: dict[str, int] = {f.name: f.value for f in FAULTS} | {
    "stopping": sum(f.value for f in FAULTS if f.latched)}
#: what drives a channel's bridge (STATUS / TELEMETRY ``drive``): value -> name (tsa/messages.h TSA_DRIVE_STATES)
DRIVE_STATES: list[Code] = _code_table(lib.tsa_drive_count, lib.tsa_drive_desc_get)
DRIVE_NAMES: dict[int, str] = {d.value: d.name for d in DRIVE_STATES}


def fault_names(bits: int) -> list[str]:
    """The names of the fault bits set in ``bits``, in bit order (``0x21`` -> ["sp_clamped", "estop"])."""
    if not 0 <= int(bits) <= 0xFFFF:
        raise ValueError(f"fault bits are 16 bits, got {bits!r}")
    return [f.name for f in FAULTS if int(bits) & f.value]


def drive_name(value: int) -> str:
    """The name of a drive state (0 -> "running"); "unknown(N)" for a value the table lacks."""
    return DRIVE_NAMES.get(int(value), f"unknown({int(value)})")


DRIVE_BITS: int = int(lib.TSA_DRIVE_BITS)
#: per message, its fields that pack the four channels' states into one byte (DRIVE_BITS each):
#: the host gives and gets them as lists of four
_PACKED_DRIVE = {"tsa_msg_telemetry_t": ("drive",), "tsa_msg_status_t": ("drive", "mode")}


def unpack_drive(packed: int) -> list[int]:
    """The per-channel drive states of a packed byte (channel c in bits 2c+1..2c)."""
    mask = (1 << DRIVE_BITS) - 1
    return [(int(packed) >> (DRIVE_BITS * c)) & mask for c in range(NUM_CHANNELS)]


def pack_drive(states: Sequence[int]) -> int:
    """One byte from per-channel drive states (the inverse of unpack_drive)."""
    if len(states) != NUM_CHANNELS or not all(0 <= int(v) < (1 << DRIVE_BITS) for v in states):
        raise ProtocolError(f"drive takes {NUM_CHANNELS} states of {DRIVE_BITS} bits, got {list(states)!r}")
    return sum(int(v) << (DRIVE_BITS * c) for c, v in enumerate(states))

RESET_CAUSE_BITS: dict[str, int] = {name.lower(): v for name, v in _constants("TSA_RESET_").items()}
PARAM_SOURCES: dict[int, str] = {v: name.lower() for name, v in _constants("TSA_PARAM_SOURCE_").items()}
PARAM_BLOCKS: dict[str, int] = {
    name.lower(): v for name, v in _constants("TSA_PARAM_BLOCK_").items() if name != "NUM_BLOCKS"
}
SETPOINT_SPACES: dict[str, int] = {
    name.lower(): v for name, v in _constants("TSA_SPACE_").items() if name != "COUNT"
}


def status_name(code: int) -> str:
    """``TSA_ERR_RANGE`` etc. for a tsa_status_t value."""
    return ffi.string(lib.tsa_status_name(int(code))).decode()


def msg_id(msg: str | int) -> int:
    """Type ID of a message given by name ("ping") or ID."""
    if isinstance(msg, int):
        if msg not in MSG_NAMES:
            raise ProtocolError(f"unknown message type 0x{msg:02x}; known: {sorted(MSG_IDS)}")
        return msg
    key = msg.lower()
    if key not in MSG_IDS:
        raise ProtocolError(f"unknown message {msg!r}; known: {sorted(MSG_IDS)}")
    return MSG_IDS[key]


def struct_name(msg: str | int) -> str | None:
    """C payload struct of a message, or None for an empty payload."""
    name = f"tsa_msg_{MSG_NAMES[msg_id(msg)]}_t"
    try:
        ffi.typeof(name)
    except ffi.error:
        return None
    return name


def payload_size(msg: str | int) -> int:
    name = struct_name(msg)
    return 0 if name is None else ffi.sizeof(name)


def _to_python(value: Any) -> Any:
    """Recursively turn cffi struct/array cdata into dicts and lists."""
    if isinstance(value, ffi.CData):
        kind = ffi.typeof(value).kind
        if kind == "array":
            return [_to_python(v) for v in value]
        if kind == "struct":
            return {name: _to_python(getattr(value, name)) for name, _ in ffi.typeof(value).fields}
    return value


def cdata_to_dict(obj: Any) -> dict[str, Any]:
    """Fields of a cffi struct (pointer or value) as a dict (arrays as lists)."""
    if ffi.typeof(obj).kind == "pointer":
        obj = obj[0]
    return _to_python(obj)


def _check_fields(ctype_name: str, values: Mapping[str, Any]) -> None:
    known = [name for name, _ in ffi.typeof(ctype_name).fields]
    unknown = sorted(set(values) - set(known))
    if unknown:
        raise ProtocolError(f"{ctype_name} has no field(s) {unknown}; fields are {known}")


def _prepare(ctype_name: str, values: Mapping[str, Any]) -> dict[str, Any]:
    """Convert bytes given for uint8 arrays to lists so ffi.new accepts them."""
    out: dict[str, Any] = {}
    for name, ftype in ffi.typeof(ctype_name).fields:
        if name not in values:
            continue
        v = values[name]
        if ftype.type.kind == "array" and isinstance(v, (bytes, bytearray, memoryview)):
            if len(v) > ftype.type.length:
                raise ProtocolError(f"{ctype_name}.{name} holds {ftype.type.length} bytes, got {len(v)}")
            v = list(bytes(v))
        elif hasattr(v, "tolist"):
            v = v.tolist()
        out[name] = v
    return out


#: messages that may carry an optional tail after their struct (messages.h): TELEMETRY's G2
#: currents (global telemetry_current); a payload without it unpacks with TSA_TELEMETRY_NONE there
OPTIONAL_TAILS = {"tsa_msg_telemetry_t": "tsa_msg_telemetry_current_t"}


def pack(msg: str | int, **fields: Any) -> bytes:
    """Payload bytes of a message from field values (unset fields are zero); a message with an
    optional tail (OPTIONAL_TAILS) gets it when any of the tail's fields is given."""
    name = struct_name(msg)
    if name is None:
        if fields:
            raise ProtocolError(f"message {MSG_NAMES[msg_id(msg)]!r} has an empty payload, got {sorted(fields)}")
        return b""
    tail = OPTIONAL_TAILS.get(name)
    if tail:
        tail_names = {f for f, _ in ffi.typeof(tail).fields}
        tail_fields = {k: v for k, v in fields.items() if k in tail_names}
        fields = {k: v for k, v in fields.items() if k not in tail_names}
        if tail_fields:
            return pack(msg, **fields) + bytes(ffi.buffer(ffi.new(f"{tail} *", _prepare(tail, tail_fields))))
    _check_fields(name, fields)
    for packed in _PACKED_DRIVE.get(name, ()):
        if packed in fields and not isinstance(fields[packed], int):
            fields = {**fields, packed: pack_drive(fields[packed])}
    try:
        obj = ffi.new(f"{name} *", _prepare(name, fields))
    except (TypeError, ValueError, OverflowError, IndexError) as exc:
        raise ProtocolError(f"cannot pack {name}: {exc}") from exc
    return bytes(ffi.buffer(obj))


def unpack(msg: str | int, payload: bytes) -> dict[str, Any]:
    """Field dict of a payload; ProtocolError when its size does not match the struct (or the
    struct and its optional tail)."""
    name = struct_name(msg)
    size = 0 if name is None else ffi.sizeof(name)
    tail = OPTIONAL_TAILS.get(name or "")
    tail_size = ffi.sizeof(tail) if tail else 0
    if len(payload) != size and not (tail and len(payload) == size + tail_size):
        raise ProtocolError(
            f"message {MSG_NAMES[msg_id(msg)]!r} payload is {len(payload)} bytes, its layout needs {size}"
            + (f" or {size + tail_size} (with its tail)" if tail else "")
        )
    if name is None:
        return {}
    obj = ffi.new(f"{name} *")
    ffi.memmove(obj, payload, size)
    out = cdata_to_dict(obj)
    if tail:
        t = ffi.new(f"{tail} *")
        if len(payload) > size:
            ffi.memmove(t, payload[size:], tail_size)
            out.update(cdata_to_dict(t))
        else:
            out.update({k: ([int(lib.TSA_TELEMETRY_NONE)] * len(v) if isinstance(v, list) else int(lib.TSA_TELEMETRY_NONE))
                        for k, v in cdata_to_dict(t).items()})
    for packed in _PACKED_DRIVE.get(name, ()):
        out[packed] = unpack_drive(out[packed])
    return out


def encode_frame(seq: int, msg: str | int, payload: bytes = b"") -> bytes:
    """Complete wire frame (sync, length, seq, type, payload, CRC) via the shared C encoder."""
    if not 0 <= seq <= 255:
        raise ProtocolError(f"sequence number {seq} outside 0..255")
    type_id = msg if isinstance(msg, int) else msg_id(msg)
    if not 0 <= type_id <= 255:
        raise ProtocolError(f"message type {type_id} outside 0..255")
    if len(payload) > MAX_PAYLOAD:
        raise ProtocolError(f"payload of {len(payload)} bytes exceeds the maximum {MAX_PAYLOAD}")
    out = ffi.new("uint8_t[]", MAX_PAYLOAD + FRAME_OVERHEAD)
    out_len = ffi.new("size_t *")
    status = lib.tsa_frame_encode(seq, type_id, payload, len(payload), out, len(out), out_len)
    if status != lib.TSA_OK:
        raise ProtocolError(f"tsa_frame_encode failed: {status_name(status)}")
    return bytes(ffi.buffer(out, out_len[0]))


def command_frame(seq: int, msg: str | int, **fields: Any) -> bytes:
    """Frame of a message built from field values."""
    return encode_frame(seq, msg, pack(msg, **fields))


@dataclass(frozen=True)
class Frame:
    seq: int
    type: int
    payload: bytes

    @property
    def name(self) -> str:
        return MSG_NAMES.get(self.type, f"unknown_0x{self.type:02x}")

    def fields(self) -> dict[str, Any]:
        return unpack(self.type, self.payload)


class FrameDecoder:
    """Streaming decoder: the shared C ``tsa_frame_decoder_t`` driven byte by byte."""

    def __init__(self) -> None:
        self._dec = ffi.new("tsa_frame_decoder_t *")
        self._frame = ffi.new("tsa_frame_t *")
        self._ready = ffi.new("int *")
        self._used = ffi.new("size_t *")
        lib.tsa_frame_decoder_init(self._dec)

    def _drain(self, frames: list[Frame]) -> None:
        while self._ready[0]:
            f = self._frame
            frames.append(Frame(int(f.seq), int(f.type), bytes(ffi.buffer(f.payload, f.len))))
            lib.tsa_frame_decoder_poll(self._dec, self._frame, self._ready)

    def feed(self, data: bytes) -> list[Frame]:
        frames: list[Frame] = []
        buf = ffi.from_buffer(data)
        used = self._used
        offset = 0
        while offset < len(data):
            lib.tsa_frame_decoder_feed(self._dec, buf + offset, len(data) - offset, used, self._frame, self._ready)
            offset += used[0]
            self._drain(frames)
        return frames

    def timeout(self) -> list[Frame]:
        """The line went quiet: drop a partial frame (counted as truncated), return any frame behind it."""
        frames: list[Frame] = []
        lib.tsa_frame_decoder_timeout(self._dec)
        lib.tsa_frame_decoder_poll(self._dec, self._frame, self._ready)
        self._drain(frames)
        return frames

    @property
    def pending(self) -> int:
        return int(lib.tsa_frame_decoder_pending(self._dec))

    @property
    def stats(self) -> dict[str, int]:
        return cdata_to_dict(self._dec.stats)


# ---- parameter blocks ----

PARAM_TYPE_NAMES: dict[int, str] = {v: name.lower() for name, v in _constants("TSA_PARAM_T_").items()}
#: the C struct of each block (tsa/params.h): tsa_params_<block>_t
_BLOCK_STRUCTS = {name: f"tsa_params_{name}_t" for name in PARAM_BLOCKS}


@dataclass(frozen=True)
class ParamField:
    index: int
    name: str
    unit: str
    min: float
    max: float
    offset: int
    type: str  # "f32", "u8", "i8", "u16", "u32"


def block_id(block: str | int) -> int:
    if isinstance(block, int):
        if block not in PARAM_BLOCKS.values():
            raise ProtocolError(f"unknown parameter block {block}; known: {PARAM_BLOCKS}")
        return block
    if block not in PARAM_BLOCKS:
        raise ProtocolError(f"unknown parameter block {block!r}; known: {sorted(PARAM_BLOCKS)}")
    return PARAM_BLOCKS[block]


def block_name(block: str | int) -> str:
    bid = block_id(block)
    return next(name for name, v in PARAM_BLOCKS.items() if v == bid)


def param_fields(block: str | int) -> list[ParamField]:
    """The field descriptor table of a block, as the device uses it to validate."""
    bid = block_id(block)
    count = ffi.new("uint8_t *")
    lib.tsa_params_field_count(bid, count)
    desc = ffi.new("tsa_param_field_t *")
    out = []
    for i in range(count[0]):
        if lib.tsa_params_field_get(bid, i, desc) != lib.TSA_OK:
            raise ProtocolError(f"tsa_params_field_get({bid}, {i}) failed")
        out.append(
            ParamField(
                index=i,
                name=ffi.string(desc.name).decode(),
                unit=ffi.string(desc.unit).decode(),
                min=float(desc.min),
                max=float(desc.max),
                offset=int(desc.offset),
                type=PARAM_TYPE_NAMES[int(desc.type)],
            )
        )
    return out


def param_struct(block: str | int) -> str:
    return _BLOCK_STRUCTS[block_name(block)]


def param_defaults(block: str | int) -> dict[str, Any]:
    name = block_name(block)
    obj = ffi.new(f"{_BLOCK_STRUCTS[name]} *")
    getattr(lib, f"tsa_params_{name}_default")(obj)
    return cdata_to_dict(obj)


def pack_params(block: str | int, values: Mapping[str, Any], base: Mapping[str, Any] | None = None) -> bytes:
    """Block bytes from values; fields not given come from ``base`` (default: the C defaults)."""
    ctype = param_struct(block)
    _check_fields(ctype, values)
    merged = dict(param_defaults(block) if base is None else base)
    merged.update(values)
    try:
        obj = ffi.new(f"{ctype} *", _prepare(ctype, merged))
    except (TypeError, ValueError, OverflowError) as exc:
        raise ProtocolError(f"cannot pack {ctype}: {exc}") from exc
    return bytes(ffi.buffer(obj))


def unpack_params(block: str | int, data: bytes) -> dict[str, Any]:
    ctype = param_struct(block)
    if len(data) != ffi.sizeof(ctype):
        raise ProtocolError(f"{ctype} is {ffi.sizeof(ctype)} bytes, got {len(data)}")
    obj = ffi.new(f"{ctype} *")
    ffi.memmove(obj, data, len(data))
    return cdata_to_dict(obj)


@dataclass(frozen=True)
class ParamCheck:
    status: int
    field_index: int
    block: int

    @property
    def ok(self) -> bool:
        return self.status == lib.TSA_OK

    @property
    def status_name(self) -> str:
        return status_name(self.status)

    @property
    def field_name(self) -> str | None:
        if self.field_index == NO_FIELD:
            return None
        return param_fields(self.block)[self.field_index].name


def validate_params(block: str | int, data: bytes) -> ParamCheck:
    """Run the device's validator (tsa_params_validate) on block bytes."""
    bid = block_id(block)
    bad = ffi.new("uint8_t *")
    status = lib.tsa_params_validate(bid, data, len(data), bad)
    return ParamCheck(int(status), int(bad[0]), bid)


#: Baud rate of each baud_code (tsa_params_baud).
BAUD_RATES: dict[int, int] = {code: int(lib.tsa_params_baud(code)) for code in range(256) if lib.tsa_params_baud(code)}

#: Share of the device->host line that telemetry may take (tsa/params.h).
TELEMETRY_LINE_PERCENT: int = int(lib.TSA_TELEMETRY_LINE_PERCENT)


def telemetry_line_percent(tick_period_us: int, decimation: int, baud_code: int, telemetry_current: int = 0) -> float:
    """Percent of the line at ``baud_code`` that telemetry every ``tick_period_us`` x ``decimation``
    takes, with the G2 current tail when ``telemetry_current`` is set (tsa_params_telemetry_line_percent;
    0 when off)."""
    out = ffi.new("float *")
    status = int(lib.tsa_params_telemetry_line_percent(int(tick_period_us), int(decimation), int(baud_code),
                                                       int(bool(telemetry_current)), out))
    if status != 0:
        raise ValueError(f"telemetry_line_percent: {status_name(status)} for tick_period_us={tick_period_us}, "
                         f"baud_code={baud_code} (baud codes: 0 = 1 M, 1 = 500 k, 2 = 250 k)")
    return float(out[0])


def telemetry_bytes(telemetry_current: int = 0) -> int:
    """TELEMETRY payload bytes: tsa_msg_telemetry_t, plus its current tail with ``telemetry_current``."""
    return int(lib.tsa_params_telemetry_bytes(int(bool(telemetry_current))))


def _param_rules() -> dict[str, str]:
    rule = ffi.new("tsa_param_rule_t *")
    out: dict[str, str] = {}
    for i in range(int(lib.tsa_params_rule_count())):
        if lib.tsa_params_rule_get(i, rule) != lib.TSA_OK:
            raise ProtocolError(f"tsa_params_rule_get({i}) failed")
        out[param_fields(int(rule.block))[int(rule.field)].name] = ffi.string(rule.text).decode()
    return out


#: What each field a TSA_ERR_PARAM names must satisfy: the cross-field rules (tsa_params_rule_get).
PARAM_RULES: dict[str, str] = _param_rules()


def adaptive_check_text(check: int) -> str | None:
    """What a TSA_ADAPTIVE_CHECK_* means (tsa_adaptive_check_text)."""
    return _text(lib.tsa_adaptive_check_text(int(check) & 0xFF))


def model_check_text(check: int) -> str | None:
    """What a TSA_MODEL_CHECK_* (or TSA_FIELD_MODEL_STAGED) means (tsa_model_check_text)."""
    return _text(lib.tsa_model_check_text(int(check) & 0xFF))


#: What a MODEL_CHUNK / MODEL_COMMIT NAK's field names (TSA_MODEL_CHECK_*).
MODEL_CHECKS: dict[int, str] = {v: model_check_text(v) or "" for v in _constants("TSA_MODEL_CHECK_").values()}


#: GET_BEND_LOOP state bits (TSA_BEND_LOOP_*: enabled, active, integrating, saturated, fault_stale, fault_absent)
BEND_LOOP_BITS: dict[str, int] = {name.lower(): v for name, v in _constants("TSA_BEND_LOOP_").items() if name != "FAULTS"}


def nak_description(nak: Mapping[str, Any]) -> str:
    """Readable text of a NAK payload dict."""
    cmd = MSG_NAMES.get(int(nak["cmd_type"]), f"0x{int(nak['cmd_type']):02x}")
    text = f"{cmd} refused: {status_name(int(nak['error']))}"
    fld = int(nak["field"])
    if fld != NO_FIELD and int(nak["block"]) in PARAM_BLOCKS.values():
        f = param_fields(int(nak["block"]))[fld]
        text += f" in field {f.name!r} (allowed {f.min:g}..{f.max:g} {f.unit})".rstrip()
        if int(nak["error"]) == int(lib.TSA_ERR_PARAM) and f.name in PARAM_RULES:
            text += f": {f.name} {PARAM_RULES[f.name]}"
    elif int(nak["block"]) == int(lib.TSA_NAK_BLOCK_ADAPTIVE):
        text += f" ({adaptive_check_text(fld)})"
    elif int(nak["block"]) == int(lib.TSA_NAK_BLOCK_BEND_LOOP):
        text += (" (the bending space's IMU loop latched a fault: "
                 + ("the IMU is off" if fld & int(lib.TSA_BEND_LOOP_FAULT_ABSENT) else "no IMU report within stale_ms")
                 + "; CLEAR_FAULTS on the arm's channels)")
    elif cmd in ("model_chunk", "model_commit") and fld in MODEL_CHECKS:
        text += f" ({MODEL_CHECKS[fld]})"
    elif cmd in ("stream_setpoints", "stream_bend") and fld == int(lib.TSA_FIELD_MODEL_STAGED):
        text += f" ({model_check_text(fld)})"
    elif cmd in ("stream_setpoints", "stream_bend") and fld < NUM_CHANNELS:
        text += f" on channel {channel_number(fld)}"
    if int(nak["error"]) == int(lib.TSA_ERR_SEQUENCE) and "next_row" in nak:
        text += f" (the device appends row {int(nak['next_row'])} next; {int(nak['free_slots'])} free slots)"
    return text


# ---- EEPROM parameter image ----


@dataclass
class ParamImage:
    sequence: int
    global_params: dict[str, Any]
    channels: list[dict[str, Any]] = field(default_factory=list)


def build_param_image(image: ParamImage) -> bytes:
    """Bytes of a tsa_param_image_t (CRC computed by the shared C)."""
    if len(image.channels) != NUM_CHANNELS:
        raise ProtocolError(f"an image holds {NUM_CHANNELS} channel blocks, got {len(image.channels)}")
    g = ffi.new("tsa_params_global_t *")
    ffi.memmove(g, pack_params("global", image.global_params), ffi.sizeof("tsa_params_global_t"))
    chans = ffi.new("tsa_params_channel_t[]", NUM_CHANNELS)
    for c, values in enumerate(image.channels):
        ffi.memmove(ffi.addressof(chans, c), pack_params("channel", values), ffi.sizeof("tsa_params_channel_t"))
    img = ffi.new("tsa_param_image_t *")
    status = lib.tsa_param_image_build(img, image.sequence & 0xFFFFFFFF, g, chans, NUM_CHANNELS)
    if status != lib.TSA_OK:
        raise ProtocolError(f"tsa_param_image_build failed: {status_name(status)}")
    return bytes(ffi.buffer(img))


def check_param_image(data: bytes) -> int:
    """tsa_status_t of an image (TSA_OK, TSA_ERR_FORMAT, TSA_ERR_CRC, TSA_ERR_PARAM)."""
    size = ffi.sizeof("tsa_param_image_t")
    if len(data) != size:
        raise ProtocolError(f"a parameter image is {size} bytes, got {len(data)}")
    img = ffi.new("tsa_param_image_t *")
    ffi.memmove(img, data, size)
    return int(lib.tsa_param_image_check(img))


def parse_param_image(data: bytes) -> ParamImage:
    status = check_param_image(data)
    if status != lib.TSA_OK:
        raise ProtocolError(f"parameter image invalid: {status_name(status)}")
    img = ffi.new("tsa_param_image_t *")
    ffi.memmove(img, data, len(data))
    d = cdata_to_dict(img)
    return ParamImage(sequence=d["sequence"], global_params=d["global"], channels=d["channel"])
