"""Which streamed rows the device will clamp to a channel's soft limits, computed on the host
before anything is streamed (``tsactl run`` warns with the counts, ``--strict`` refuses).

The device clamps each row to ``limit_min_rev`` .. ``limit_max_rev`` in motor turns as it is
appended (docs/protocol.md, STREAM_SETPOINTS / STREAM_COUNTS / STREAM_BEND). The rows are the trajectory
sampled at the control tick, as ``Board.stream`` sends them. Per space:

- ``motor_rev``: the rows themselves (encoder counts when every channel streamed is in the turns
  space, as STREAM_COUNTS compares them; float32 otherwise);
- ``contraction_m``, ``length_m``: the turns of the device's TSA inverse (the same shared C,
  ``tsactl.models.turns_from_contraction`` with the channel's ``tsa_*`` parameters), compared in float32;
- model spaces (hysteretic, TCS contraction): not computed; the limit applies to the turns the
  device's model gives in the tick, which depend on the model's state. The device's SP_CLAMPED
  flag in the telemetry tells afterwards;
- ``bend_rad`` (the arm's bending space, STREAM_BEND): not computed; the limit applies to the
  turns of the device's inverse of each (beta_d, alpha_d) row (SP_CLAMPED tells, and flags a
  beta_d beyond pi/3 clamped too).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from tsactl.runs.trajectory import Trajectory, TrajectoryError


class BeyondSoftLimits(ValueError):
    """A trajectory has rows beyond the soft limits and clamping was not accepted (--strict)."""


#: spaces whose rows the host turns into motor turns as the device does
HOST_CHECKED_SPACES = ("motor_rev", "contraction_m", "length_m")


def _turns(traj: Trajectory, values: np.ndarray, params: Mapping[str, Any], ch: int) -> np.ndarray:
    if traj.space == "motor_rev":
        return values
    from tsactl.models import ModelDomainError, TSAParams, turns_from_contraction  # noqa: PLC0415

    kin = TSAParams(L0_m=float(params["tsa_L0_m"]), r0_m=float(params["tsa_r0_m"]),
                    variable_radius=bool(params["tsa_variable_radius"]))
    contraction = kin.L0_m - values if traj.space == "length_m" else values
    try:
        return np.asarray(turns_from_contraction(contraction, kin, int(params["tsa_direction"])), dtype=np.float64)
    except ModelDomainError as exc:
        raise TrajectoryError(f"channel {ch}: a {traj.space} setpoint has no motor turns on this channel's TSA "
                              f"(tsa_L0_m = {kin.L0_m:g}, tsa_r0_m = {kin.r0_m:g}): {exc}") from None


def clamped_rows(traj: Trajectory, channel_params: Mapping[int, Mapping[str, Any]], tick_period_s: float,
                 turns_only: bool | None = None) -> dict[int, dict[str, Any]]:
    """Per channel of ``traj`` (1-based): ``rows`` (sampled rows), ``clamped``, ``above``, ``below``
    (rows beyond limit_max_rev / limit_min_rev), the limits and the turns' range; for a model space
    ``clamped`` is None with the ``reason``. ``turns_only``: every channel streamed is in the turns
    space (STREAM_COUNTS; default: the trajectory's space is motor_rev)."""
    _, rows = traj.sample(tick_period_s)
    if turns_only is None:
        turns_only = traj.space == "motor_rev"
    out: dict[int, dict[str, Any]] = {}
    for j, ch in enumerate(traj.channels):
        params = channel_params[ch]
        lo, hi = np.float32(params["limit_min_rev"]), np.float32(params["limit_max_rev"])
        info: dict[str, Any] = {"rows": int(rows.shape[0]), "limit_min_rev": float(lo), "limit_max_rev": float(hi)}
        if traj.space == "volts":
            info.update(clamped=None, reason="open-loop volts: the device clamps them to the supply and stops the "
                                             "channel at a soft limit (see the SP_CLAMPED and LIMIT flags in the log)")
            out[ch] = info
            continue
        if traj.space not in HOST_CHECKED_SPACES:
            info.update(clamped=None, reason=f"the limits apply to the turns of the device's {traj.space} model "
                                             "(see the SP_CLAMPED flag in the log)")
            out[ch] = info
            continue
        turns = _turns(traj, rows[:, j], params, ch)
        if turns_only:  # STREAM_COUNTS: rounded counts against lrintf(limit * counts_per_rev)
            cpr = np.float32(params["counts_per_rev"])
            counts = np.rint(turns * float(cpr))
            above, below = counts > np.rint(hi * cpr), counts < np.rint(lo * cpr)
        else:
            t32 = turns.astype(np.float32)
            above, below = t32 > hi, t32 < lo
        info.update(clamped=int(np.count_nonzero(above | below)), above=int(np.count_nonzero(above)),
                    below=int(np.count_nonzero(below)), min_turns=float(turns.min()), max_turns=float(turns.max()))
        out[ch] = info
    return out


def warning_text(clamps: Mapping[int, Mapping[str, Any]]) -> str | None:
    """One line per channel with clamped rows (None when no row is clamped)."""
    parts = []
    for ch, c in sorted(clamps.items()):
        if not c.get("clamped"):
            continue
        sides = []
        if c["above"]:
            sides.append(f"{c['above']} above limit_max_rev {c['limit_max_rev']:g} (up to {c['max_turns']:.6g} rev)")
        if c["below"]:
            sides.append(f"{c['below']} below limit_min_rev {c['limit_min_rev']:g} (down to {c['min_turns']:.6g} rev)")
        parts.append(f"channel {ch}: {c['clamped']} of {c['rows']} rows clamped to the soft limits: " + ", ".join(sides))
    return "\n".join(parts) or None
