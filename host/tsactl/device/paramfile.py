"""Parameter files (TOML) mapped onto the firmware's parameter blocks.

Schema (docs/parameters.md lists every field)::

    [global]                  # tsa_params_global_t
    tick_period_us = 8000
    [channel.1]               # tsa_params_channel_t of channel 1 (firmware channel 0); 1..4
    kp_v_per_rev = 0.27

Field names, units and ranges come from the firmware's descriptor table (tsa/params.h through
``tsactl.device.protocol.param_fields``): there is no second table here. A file may give any subset
of fields; ``push`` leaves the others as the device has them. Checks on the host: unknown
sections and fields, types, the descriptor range, then the device's own validator
(``tsa_params_validate``, run on the host through cffi) for cross-field rules. The device
checks again and has the final word. Comments are kept when a file is rewritten (tomlkit).
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import tomlkit
from tomlkit.exceptions import TOMLKitError

from tsactl.device import protocol as p
from tsactl.device.channels import CHANNEL_NUMBERS
from tsactl.runs.trajectory import shorten

NUM_CHANNELS = p.NUM_CHANNELS
_INT_TYPES = {"u8", "i8", "u16", "u32"}
_HIDDEN = {"reserved", "reserved2"}  # padding fields, never in files
_CHANNEL_KEYS = {str(c) for c in CHANNEL_NUMBERS}
#: a parameter file with every field and comments is about 6 kB
MAX_FILE_BYTES = 1_000_000


class ParamFileError(ValueError):
    """A parameter file is malformed or a value is out of range; the message names it."""


@dataclass
class ParamSet:
    """Values per block: ``global_`` and ``channels[ch]`` (ch 1..4), each possibly partial."""

    global_: dict[str, Any]
    channels: dict[int, dict[str, Any]]
    #: [adaptive]: the adaptive space's block (one per board, not in the EEPROM image)
    adaptive: dict[str, Any] = field(default_factory=dict)
    #: [bend]: the bending space's IMU loop (one per board, not in the EEPROM image)
    bend: dict[str, Any] = field(default_factory=dict)

    def is_empty(self) -> bool:
        return not self.global_ and not any(self.channels.values()) and not self.adaptive and not self.bend


def fields(block: str) -> list[p.ParamField]:
    return [f for f in p.param_fields(block) if f.name not in _HIDDEN]


def _where(path: str | Path, section: str, name: str) -> str:
    return f"{path}: [{shorten(section)}] {shorten(name)}"


def check_value(block: str, name: str, value: Any, where: str) -> Any:
    """Type and range check of one field against the descriptor table; returns the value."""
    by_name = {f.name: f for f in fields(block)}
    if name not in by_name:
        raise ParamFileError(f"{where}: unknown field; allowed: {', '.join(by_name)}")
    f = by_name[name]
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParamFileError(f"{where} = {shorten(repr(value))}: must be a number ({f.type}, {f.min:g}..{f.max:g} {f.unit})".rstrip())
    if f.type in _INT_TYPES and (isinstance(value, float) and not value.is_integer()):
        raise ParamFileError(f"{where} = {shorten(repr(value))}: must be an integer ({f.min:g}..{f.max:g} {f.unit})".rstrip())
    if isinstance(value, float) and not math.isfinite(value):
        raise ParamFileError(f"{where} = {value!r}: must be finite")
    # the descriptor holds float32 limits: compare with a relative tolerance of float32 rounding
    tol = 1e-6 * max(1.0, abs(f.min), abs(f.max))
    if not f.min - tol <= value <= f.max + tol:
        raise ParamFileError(f"{where} = {shorten(repr(value))}: outside the allowed range {f.min:g}..{f.max:g} {f.unit}".rstrip())
    return int(value) if f.type in _INT_TYPES else float(value)


def load(path: str | Path) -> ParamSet:
    """Read and check a parameter file (everything except cross-field rules)."""
    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise ParamFileError(f"{path}: cannot read: {exc.strerror or exc}") from exc
    if len(raw) > MAX_FILE_BYTES:
        raise ParamFileError(f"{path}: {len(raw):,} bytes; a parameter file is at most {MAX_FILE_BYTES:,} bytes")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = raw.count(b"\n", 0, exc.start) + 1
        raise ParamFileError(f"{path}:{line}: not UTF-8 text (byte 0x{raw[exc.start]:02x} at offset {exc.start}); "
                             "TOML files are UTF-8") from None
    return parse(text, path)


def parse(text: str, path: str | Path = "<text>") -> ParamSet:
    """Check parameter TOML text (everything except cross-field rules); ``path`` names it in errors."""
    try:
        doc = tomlkit.parse(text)
    except (TOMLKitError, ValueError) as exc:  # ValueError: e.g. an integer of more than 4,300 digits
        raise ParamFileError(f"{path}: not valid TOML: {shorten(exc, 200)}") from None
    data = doc.unwrap()
    out = ParamSet({}, {})
    for key, table in data.items():
        if key == "global":
            if not isinstance(table, dict):
                raise ParamFileError(f"{path}: [global] must be a table")
            out.global_ = {n: check_value("global", n, v, _where(path, "global", n)) for n, v in table.items()}
        elif key in ("adaptive", "bend"):
            if not isinstance(table, dict):
                raise ParamFileError(f"{path}: [{key}] must be a table")
            setattr(out, key, {n: check_value(key, n, v, _where(path, key, n)) for n, v in table.items()})
        elif key == "channel":
            if not isinstance(table, dict):
                raise ParamFileError(f"{path}: [channel.N] must be tables with N in 1..{NUM_CHANNELS}")
            for ch_key, ch_table in table.items():
                if str(ch_key) not in _CHANNEL_KEYS:
                    raise ParamFileError(f"{path}: [channel.{shorten(ch_key)}]: channel must be 1..{NUM_CHANNELS}")
                if not isinstance(ch_table, dict):
                    raise ParamFileError(f"{path}: [channel.{ch_key}] must be a table")
                sec = f"channel.{ch_key}"
                out.channels[int(ch_key)] = {n: check_value("channel", n, v, _where(path, sec, n)) for n, v in ch_table.items()}
        else:
            raise ParamFileError(f"{path}: unknown section [{shorten(key)}]; allowed: [global], [channel.1] .. "
                                 f"[channel.{NUM_CHANNELS}], [adaptive], [bend]")
    return out


def _assigned_value(text: str) -> Any:
    """A value as typed on a command line, read as a TOML value (1, 0.27, -5e-3, inf); anything
    else stays text, which check_value refuses naming the field's type and range."""
    try:
        return tomlkit.parse(f"v = {text}")["v"].unwrap()
    except (TOMLKitError, ValueError, AttributeError):
        return text


def from_assignments(words: Iterable[str], channels: Iterable[int] = (), where: str = "params set") -> ParamSet:
    """``field=value`` words as a ParamSet, checked as a file's fields are (field, type, range).

    A channel field goes to each of ``channels`` (the CLI's ``--channel N``); the words ``global``
    and ``channel.N`` (a file's section names) set the section of the words after them. A global
    field needs no section. Cross-field rules: :func:`validate` against the board's blocks."""
    out = ParamSet({}, {})
    global_names = {f.name for f in fields("global")}
    channel_names = {f.name for f in fields("channel")}
    current = sorted(set(channels))
    for ch in current:
        if ch not in CHANNEL_NUMBERS:
            raise ParamFileError(f"{where}: channel {shorten(ch)}: channel must be 1..{NUM_CHANNELS}")
    section: str | None = None
    any_assignment = False
    for word in words:
        if word == "global":
            section, current = "global", []
            continue
        if word.startswith("channel.") and "=" not in word:
            key = word.removeprefix("channel.")
            if key not in _CHANNEL_KEYS:
                raise ParamFileError(f"{where}: [channel.{shorten(key)}]: channel must be 1..{NUM_CHANNELS}")
            section, current = "channel", [int(key)]
            continue
        name, eq, text = word.partition("=")
        name = name.strip()
        if not eq or not name:
            raise ParamFileError(f"{where}: {shorten(repr(word))} is not field=value (e.g. kp_v_per_rev=0.3) "
                                 "or a section (global, channel.1 .. channel.4)")
        any_assignment = True
        value = _assigned_value(text.strip())
        if section == "global" or (section is None and name in global_names):
            out.global_[name] = check_value("global", name, value, _where(where, "global", name))
        elif current:
            for ch in current:
                out.channels.setdefault(ch, {})[name] = check_value("channel", name, value,
                                                                     _where(where, f"channel.{ch}", name))
        elif name in channel_names:
            raise ParamFileError(f"{where}: {shorten(name)} is a channel field: name the channel "
                                 f"(--channel N or channel.N before it, N in 1..{NUM_CHANNELS})")
        else:
            allowed = ", ".join(sorted(global_names | channel_names))
            raise ParamFileError(f"{where}: {shorten(name)}: unknown field; allowed: {allowed}")
    if not any_assignment:
        raise ParamFileError(f"{where}: no field=value given (e.g. tsactl params set --channel 1 kp_v_per_rev=0.3)")
    return out


def check_block(block: str, values: dict[str, Any], base: dict[str, Any], where: str) -> bytes:
    """Merge onto ``base`` and run the device's validator; returns the block bytes."""
    data = p.pack_params(block, values, base=base)
    result = p.validate_params(block, data)
    if not result.ok:
        name = result.field_name or "?"
        merged = p.unpack_params(block, data)
        f = next((f for f in fields(block) if f.name == name), None)
        rng = f" (allowed {f.min:g}..{f.max:g} {f.unit})".rstrip() if f else ""
        if result.status_name == "TSA_ERR_PARAM":
            rule = f"violates a cross-field rule: {name} {p.PARAM_RULES.get(name, '(see tsa/params.h)')}"
            if name == "telemetry_decimation":
                pct = p.telemetry_line_percent(merged["tick_period_us"], merged["telemetry_decimation"], merged["baud_code"],
                                               merged.get("telemetry_current", 0))
                rule += (f"; tick_period_us = {merged['tick_period_us']}, baud_code = {merged['baud_code']} "
                         f"({p.BAUD_RATES.get(int(merged['baud_code']), '?')} baud) would need {pct:.0f} %")
            rng = ""
        else:
            rule = result.status_name
        raise ParamFileError(f"{where} {name} = {merged.get(name)!r}: {rule}{rng}")
    return data


def validate(ps: ParamSet, base_global: dict[str, Any], base_channels: dict[int, dict[str, Any]], path: str | Path,
             base_adaptive: dict[str, Any] | None = None, base_bend: dict[str, Any] | None = None) -> None:
    """Cross-field checks of a whole set against the values it would be merged onto."""
    if ps.adaptive:
        check_block("adaptive", ps.adaptive, base_adaptive or p.param_defaults("adaptive"), f"{path}: [adaptive]")
    if ps.bend:
        check_block("bend", ps.bend, base_bend or p.param_defaults("bend"), f"{path}: [bend]")
    if ps.global_:
        check_block("global", ps.global_, base_global, f"{path}: [global]")
    for ch, values in ps.channels.items():
        check_block("channel", values, base_channels[ch], f"{path}: [channel.{ch}]")


def read_board(board: Any) -> tuple[dict[str, Any], dict[int, dict[str, Any]]]:
    """The board's global block and its channel blocks by channel number."""
    return board.get_params("global"), {ch: board.get_params("channel", ch) for ch in CHANNEL_NUMBERS}


def push(board: Any, ps: ParamSet, path: str | Path) -> None:
    """Check ``ps`` against the board's blocks here, then write the blocks it changes (the board
    checks again); fields it does not give keep the board's values."""
    base_global, base_channels = read_board(board)
    base_adaptive = board.get_params("adaptive") if ps.adaptive else None
    base_bend = board.get_params("bend") if ps.bend else None
    validate(ps, base_global, base_channels, path, base_adaptive, base_bend)
    if ps.global_:
        board.set_params("global", ps.global_, base=base_global)
    if ps.adaptive:
        board.set_params("adaptive", ps.adaptive, base=base_adaptive)
    if ps.bend:
        board.set_params("bend", ps.bend, base=base_bend)
    for ch, values in sorted(ps.channels.items()):
        if values:
            board.set_params("channel", values, channel=ch, base=base_channels[ch])


def _comment(f: p.ParamField) -> str:
    unit = f" {f.unit}" if f.unit else ""
    return f"{f.type}, {f.min:g}..{f.max:g}{unit}"


def render(global_values: dict[str, Any], channel_values: dict[int, dict[str, Any]], *, header: str = "",
           notes: dict[str, str] | None = None, existing: str | None = None) -> str:
    """TOML text of a full parameter set. With ``existing`` (a file's text) its comments and
    layout are kept and only the values change."""
    notes = notes or {}
    if existing is not None:
        doc = tomlkit.parse(existing)
    else:
        doc = tomlkit.document()
        for line in header.splitlines():
            doc.add(tomlkit.comment(line))
    def fill(table: Any, block: str, values: dict[str, Any]) -> None:
        for f in fields(block):
            if f.name not in values:
                continue
            v = values[f.name]
            v = float(f"{v:.7g}") if f.type == "f32" else int(v)
            if f.name in table:
                table[f.name] = v
            else:
                table.add(f.name, v)
                note = notes.get(f.name)
                table[f.name].comment(_comment(f) + (f"; {note}" if note else ""))
    if "global" not in doc:
        doc.add("global", tomlkit.table())
    fill(doc["global"], "global", global_values)
    if "channel" not in doc:
        doc.add("channel", tomlkit.table(is_super_table=True))
    for ch in sorted(channel_values):
        key = str(ch)
        if key not in doc["channel"]:
            doc["channel"].add(key, tomlkit.table())
        fill(doc["channel"][key], "channel", channel_values[ch])
    return tomlkit.dumps(doc)
