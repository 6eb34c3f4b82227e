"""Telemetry frames (``tsa_msg_telemetry_t``) in user units.

The device sends what its tick computed, in its own integer units (the 1 kHz telemetry is
CPU-bound on the AVR): positions in encoder counts, effort in millivolts, sensors in hundredths.
The host turns counts into turns with each channel's ``counts_per_rev`` (channel parameter
block), so users see the same quantities as before: turns, volts, sensor units. The numpy
layout comes from the C struct through cffi (``struct_dtype``), never from a second table.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from tsactl.device import protocol as p
from tsactl.native.rig import RIG

_NUMPY_KINDS = {"uint8_t": "u1", "int8_t": "i1", "uint16_t": "<u2", "int16_t": "<i2", "uint32_t": "<u4",
                "int32_t": "<i4", "float": "<f4"}


def struct_dtype(ctype: str) -> np.dtype:
    """numpy dtype with the field names, types and offsets cffi reports for a C struct (so the
    layout is the compiler's, as in tsactl.device.protocol; used to decode telemetry in bulk)."""
    t = p.ffi.typeof(ctype)
    names, formats, offsets = [], [], []
    for name, f in t.fields:
        if f.type.kind == "array":
            formats.append((_NUMPY_KINDS[f.type.item.cname], (f.type.length,)))
        else:
            formats.append(_NUMPY_KINDS[f.type.cname])
        names.append(name)
        offsets.append(f.offset)
    return np.dtype({"names": names, "formats": formats, "offsets": offsets, "itemsize": p.ffi.sizeof(ctype)})


def _with_tail(base: np.dtype, tail: np.dtype) -> np.dtype:
    """``base`` followed by ``tail``'s fields (a frame and its optional tail as one record)."""
    names = list(base.names or ()) + list(tail.names or ())
    formats = [base.fields[n][0] for n in base.names or ()] + [tail.fields[n][0] for n in tail.names or ()]
    offsets = [base.fields[n][1] for n in base.names or ()] + [base.itemsize + tail.fields[n][1] for n in tail.names or ()]
    return np.dtype({"names": names, "formats": formats, "offsets": offsets, "itemsize": base.itemsize + tail.itemsize})


#: the frame the device always sends (tsa_msg_telemetry_t)
TELEMETRY_BASE_DTYPE = struct_dtype("tsa_msg_telemetry_t")
#: its optional tail, sent when the global parameter telemetry_current is set: the G2 currents, mA
TELEMETRY_CURRENT_DTYPE = struct_dtype("tsa_msg_telemetry_current_t")
#: every frame as the host keeps it: the base and the current tail (TSA_TELEMETRY_NONE when the
#: frame came without it: ``full_payload``)
TELEMETRY_DTYPE = _with_tail(TELEMETRY_BASE_DTYPE, TELEMETRY_CURRENT_DTYPE)
_NO_CURRENT_TAIL = np.full(1, int(p.lib.TSA_TELEMETRY_NONE), TELEMETRY_CURRENT_DTYPE["current_ma"].base).tobytes() * (
    TELEMETRY_CURRENT_DTYPE.itemsize // TELEMETRY_CURRENT_DTYPE["current_ma"].base.itemsize)


def full_payload(payload: bytes) -> bytes | None:
    """A TELEMETRY payload in TELEMETRY_DTYPE's layout: a frame without the current tail gets one of
    TSA_TELEMETRY_NONE; None for a payload of neither size."""
    if len(payload) == TELEMETRY_DTYPE.itemsize:
        return payload
    if len(payload) == TELEMETRY_BASE_DTYPE.itemsize:
        return payload + _NO_CURRENT_TAIL
    return None
#: the device's default counts per output revolution (channel block default)
DEFAULT_COUNTS_PER_REV: tuple[float, ...] = (float(p.param_defaults("channel")["counts_per_rev"]),) * p.NUM_CHANNELS
#: fields the generic decoding below turns into user units (the others: tsactl.experiments.decode_field)
COUNT_FIELDS = ("setpoint_counts", "measured_counts")
#: the arm's FSR-404 dividers (tsa/rig.h, docs/simulator.md "FSR-404"): FSR from 5 V to ADCn, the
#: rig's resistor to ground, its force-resistance curve straight in log-log between the points and
#: continued past the last; below the first it reads open
FSR_RM_OHM, FSR_VREF_V, FSR_ADC_CODES = RIG.fsr_rm_ohm, 5.0, 1024
FSR_CURVE_N = np.array(RIG.fsr_curve_n)
FSR_CURVE_OHM = np.array(RIG.fsr_curve_ohm)
FSR_COUNT = len(RIG.fsr_adc_pins)
_NONE = int(p.lib.TSA_TELEMETRY_NONE)


def fsr_force_n(codes: np.ndarray) -> np.ndarray:
    """FSR divider ADC codes (0..1023) -> force in N, as the firmware's MODELS fsr_force_n: the
    divider inverted at the code's centre, then the curve (0 for an open part)."""
    code = np.asarray(codes, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        r = FSR_RM_OHM * (FSR_ADC_CODES / (code + 0.5) - 1.0)
        lr = np.log(np.maximum(r, 1.0))
    lro, lfo = np.log(FSR_CURVE_OHM), np.log(FSR_CURVE_N)
    seg = np.clip(np.searchsorted(-lro, -lr, side="right") - 1, 0, FSR_CURVE_N.size - 2)
    lf = lfo[seg] + (lr - lro[seg]) * (lfo[seg + 1] - lfo[seg]) / (lro[seg + 1] - lro[seg])
    return np.where((code <= 0) | (lr >= lro[0]), 0.0, np.exp(lf))


def fsr_codes(packed: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Telemetry ``fsr_codes`` bytes (n, 4) -> (codes (n, 3), valid (n,)): 10 bits per FSR, bit 31
    set when the device has no reading."""
    word = np.asarray(packed, dtype=np.uint8).reshape(-1, 4).copy().view("<u4").reshape(-1).astype(np.int64)
    codes = np.stack([(word >> (10 * k)) & 0x3FF for k in range(FSR_COUNT)], axis=1)
    return codes, (word >> 31) == 0


def tip_bend_direction_centideg(roll: np.ndarray, pitch: np.ndarray, yaw: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The device's Tait-Bryan angles (0.01 deg, R = Rz(yaw) Ry(pitch) Rx(roll)) -> the bend beta
    (angle of the tip's z axis from the base's) and its direction alpha = atan2(z_y, z_x), 0.01 deg
    (TSA_TELEMETRY_NONE where the angles are)."""
    r, pt, y = (np.radians(np.asarray(a, dtype=float) / 100.0) for a in (roll, pitch, yaw))
    zx = np.cos(y) * np.sin(pt) * np.cos(r) + np.sin(y) * np.sin(r)
    zy = np.sin(y) * np.sin(pt) * np.cos(r) - np.cos(y) * np.sin(r)
    zz = np.cos(pt) * np.cos(r)
    bend = np.rint(np.degrees(np.arctan2(np.hypot(zx, zy), zz)) * 100.0)
    direction = np.rint(np.degrees(np.arctan2(zy, zx)) * 100.0)
    none = np.asarray(roll) == _NONE
    return (np.where(none, _NONE, bend).astype(np.int64), np.where(none, _NONE, direction).astype(np.int64))


def check_counts_per_rev(counts_per_rev: Sequence[float]) -> np.ndarray:
    cpr = np.asarray(counts_per_rev, dtype=float)
    if cpr.shape != (p.NUM_CHANNELS,) or not np.all(cpr > 0):
        raise ValueError(f"counts_per_rev must be {p.NUM_CHANNELS} positive numbers (one per channel), got {counts_per_rev!r}")
    return cpr


def decode(rec: np.ndarray, counts_per_rev: np.ndarray | Sequence[float]) -> dict[str, np.ndarray]:
    """Records of TELEMETRY_DTYPE -> tick (n,), setpoint_rev, measured_rev, effort_V, faults,
    current_A (n, 4; the G2 motor currents, NaN without them) and fsr_N (n, 3).

    ``counts_per_rev``: (4,) for all records or (n, 4), one row per record (the value in force
    when each frame arrived)."""
    n = p.NUM_CHANNELS
    cpr = np.asarray(counts_per_rev, dtype=float)
    if cpr.ndim == 1:
        cpr = check_counts_per_rev(cpr)[None, :]
    elif cpr.shape != (rec.size, n):
        raise ValueError(f"counts_per_rev must be ({n},) or ({rec.size}, {n}), got {cpr.shape}")
    codes, valid = fsr_codes(rec["fsr_codes"])
    return {"tick": rec["tick"].astype(np.int64),
            "setpoint_rev": rec["setpoint_counts"].astype(float).reshape(-1, n) / cpr,
            "measured_rev": rec["measured_counts"].astype(float).reshape(-1, n) / cpr,
            "effort_V": rec["effort_mv"].astype(float).reshape(-1, n) / 1000.0,
            "faults": rec["faults"].astype(np.int64).reshape(-1, n),
            "fsr_N": np.where(valid[:, None], fsr_force_n(codes), np.nan),
            "current_A": motor_current_A(rec["current_ma"])}


def motor_current_A(current_ma: np.ndarray) -> np.ndarray:
    """Telemetry ``current_ma`` (n, 4) -> amperes, NaN where TSA_TELEMETRY_NONE (no G2, no sample
    yet, or a frame without the current tail)."""
    ma = np.asarray(current_ma).reshape(-1, p.NUM_CHANNELS)
    return np.where(ma == _NONE, np.nan, ma.astype(float) / 1000.0)


def drive_states(rec: np.ndarray) -> np.ndarray:
    """Records of TELEMETRY_DTYPE -> (n, 4) TSA_DRIVE_* values, unpacked from the one-byte ``drive``
    (channel c in bits 2c+1..2c; protocol.drive_name names them)."""
    shifts = p.DRIVE_BITS * np.arange(p.NUM_CHANNELS)
    return (rec["drive"].astype(np.int64).reshape(-1, 1) >> shifts) & ((1 << p.DRIVE_BITS) - 1)


def frame_in_units(fields: Mapping[str, Any], counts_per_rev: Sequence[float]) -> dict[str, Any]:
    """One unpacked telemetry frame (protocol.unpack) plus ``setpoint_turns`` / ``measured_turns``
    (lists of 4 floats) computed from its counts."""
    cpr = check_counts_per_rev(counts_per_rev)
    out = dict(fields)
    out["setpoint_turns"] = [c / k for c, k in zip(fields["setpoint_counts"], cpr.tolist())]
    out["measured_turns"] = [c / k for c, k in zip(fields["measured_counts"], cpr.tolist())]
    codes, valid = fsr_codes(np.asarray(fields["fsr_codes"], dtype=np.uint8))
    out["fsr_N"] = fsr_force_n(codes[0]).tolist() if valid[0] else [math.nan] * FSR_COUNT
    bend, direction = tip_bend_direction_centideg(fields["imu_roll_centideg"], fields["imu_pitch_centideg"],
                                                  fields["imu_yaw_centideg"])
    out["imu_bend_centideg"], out["imu_direction_centideg"] = int(bend), int(direction)
    return out


def counts_from_turns(turns: Sequence[float], counts_per_rev: Sequence[float]) -> list[int]:
    """Turns -> the int32 counts a device with these counts_per_rev reports (rounded)."""
    cpr = check_counts_per_rev(counts_per_rev)
    return [int(round(t * k)) for t, k in zip(turns, cpr.tolist())]
