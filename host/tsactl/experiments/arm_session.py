"""A connected board set up for the soft manipulator's experiments (dissertation ch. 2), and what
one streamed protocol records (docs/manipulator.md).

``ArmSession`` puts the arm's channels (TSAs 1-3, ``tsa/rig.h``) under P control, switches on
the arm's sensors (BNO080 IMU, FSR-404s) and telemetry, streams a trajectory in the motor turns,
bending or voltage space and returns an ``ArmRecording``: per telemetry frame the three motors'
measured and set turns and effort, the IMU's bend beta and direction alpha (derived on the host
from the telemetry's roll, pitch and yaw), the three FSR forces (``fsr1_N`` .. ``fsr3_N``, from
the telemetry's FSR codes) and, on the simulated board, the plant's
ground truth at the same instants (``true_*`` columns, for the tests and the summaries' "against
the truth" figures; a real rig has none). Nothing here reads a plant constant: the analysis works
on what a real rig records too.
"""

from __future__ import annotations

import json
import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from tsactl.device import protocol as p
from tsactl.device.board import SPACE_CODES
from tsactl.device.telemetry import tip_bend_direction_centideg
from tsactl.experiments.session import (DeviceTime, ExperimentError, ExperimentInterrupted, FloatArray,
                                       FullTelemetryBuffer, TelemetryRecorder, played_window)
from tsactl.native.rig import RIG
from tsactl.runs.trajectory import BEND_SPACE, Trajectory

#: the arm's channels (TSAs 1-3) in the API's numbering 1..4
ARM_CHANNELS: tuple[int, ...] = tuple(c + 1 for c in RIG.arm_channels)
#: the voltage setpoint space's trajectory name (open-loop effort per channel, V)
VOLTS_SPACE = "volts"
#: the telemetry's "no reading" value of a signed field
TELEMETRY_NONE = int(p.lib.TSA_TELEMETRY_NONE)
#: sensors_enabled bits of the arm's sensors (docs/firmware.md "Arm sensors")
IMU_BIT, FSR_BIT = 0x04, 0x08
#: P control of the arm's motors during the protocols: the Kp the simulator's motor constants are
#: chosen for (docs/simulator.md "Motor constants of the arm channels": 1-turn steps settle in
#: ~1.1 s, slightly under-damped), limits 0..21 turns (ch. 2.2: 97.4 deg at 21 rev, the safe limit)
ARM_CHANNEL_PARAMS: dict[str, float] = {"kp_v_per_rev": 3.6, "kff_v_per_rps": 0.0, "limit_min_rev": -1.0,
                                        "limit_max_rev": 21.0, "setpoint_space": 0}
#: the names of the FSR force columns (from the telemetry's FSR codes, N)
FSR_COLUMNS = tuple(f"fsr{k}_N" for k in (1, 2, 3))
#: the telemetry's IMU orientation fields (Tait-Bryan angles, decoded to degrees, NaN without a reading)
IMU_ANGLE_FIELDS = ("imu_roll_centideg", "imu_pitch_centideg", "imu_yaw_centideg")


def imu_bend_direction_deg(tlm: dict[str, np.ndarray]) -> tuple[FloatArray, FloatArray]:
    """The tip's bend beta and direction alpha (deg, NaN without an IMU reading) from a
    FullTelemetryBuffer take's roll, pitch and yaw (tsactl.device.telemetry derives them as for
    single frames); all NaN when the telemetry has no IMU angles."""
    n = tlm["tick"].shape[0]
    if not all(f in tlm for f in IMU_ANGLE_FIELDS):
        return np.full(n, np.nan), np.full(n, np.nan)
    angles = [np.asarray(tlm[f], float) for f in IMU_ANGLE_FIELDS]
    none = ~np.all([np.isfinite(a) for a in angles], axis=0)
    centi = [np.where(none, TELEMETRY_NONE, np.rint(np.nan_to_num(a) * 100.0)) for a in angles]
    bend, direction = tip_bend_direction_centideg(*centi)
    return np.where(none, np.nan, bend / 100.0), np.where(none, np.nan, direction / 100.0)


# ----------------------------------------------------------------------------- recordings


@dataclass
class ArmRecording:
    """One streamed protocol on the arm: named columns on the device clock (0 at the first
    played row). Columns: ``time_s``; ``ch<k>_turns``, ``ch<k>_setpoint_turns``, ``ch<k>_effort_V``
    (k = 1..3); ``imu_bend_deg``, ``imu_direction_deg``, ``imu_age_ms``; ``fsr<k>_N``;
    ``desired_bend_deg``, ``desired_direction_deg`` (bending space, the
    trajectory at the row's time); ``true_*`` (simulated board: turns, bend, direction, force)."""

    name: str
    columns: dict[str, FloatArray]
    meta: dict[str, Any] = field(default_factory=dict)

    def __getitem__(self, key: str) -> FloatArray:
        return self.columns[key]

    def __contains__(self, key: str) -> bool:
        return key in self.columns

    @property
    def time_s(self) -> FloatArray:
        return self.columns["time_s"]

    def turns(self) -> FloatArray:
        """(n, 3) measured turns of TSAs 1-3."""
        return np.column_stack([self.columns[f"ch{k}_turns"] for k in ARM_CHANNELS])

    def forces(self) -> FloatArray | None:
        if all(c in self.columns for c in FSR_COLUMNS):
            return np.column_stack([self.columns[c] for c in FSR_COLUMNS])
        return None

    def write(self, path: str | Path) -> Path:
        """CSV of every column plus a JSON sidecar ``<path>.json``."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        names = list(self.columns)
        data = np.column_stack([self.columns[n] for n in names]) if names else np.empty((0, 0))
        np.savetxt(path, data, delimiter=",", header=",".join(names), comments="", fmt="%.6f")
        side = {"protocol": self.name, "columns": names, "rows": int(self.time_s.size), **self.meta}
        path.with_suffix(path.suffix + ".json").write_text(json.dumps(side, indent=1, default=str) + "\n")
        return path

    @classmethod
    def read(cls, path: str | Path) -> ArmRecording:
        """A recording written by ``write`` (the sidecar is optional)."""
        path = Path(path)
        try:
            header = path.read_text().splitlines()[0].split(",")
            data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
        except (OSError, IndexError, ValueError) as exc:
            raise ExperimentError(f"{path}: not an arm recording ({exc})") from None
        if "time_s" not in header or data.shape[1] != len(header):
            raise ExperimentError(f"{path}: not an arm recording (header {','.join(header)[:80]})")
        side = Path(str(path) + ".json")
        meta = json.loads(side.read_text()) if side.is_file() else {}
        return cls(str(meta.get("protocol", path.stem)), {n: data[:, k] for k, n in enumerate(header)}, meta)


ProgressFn = Callable[[float, float], None]  # (device seconds played, of total)


class ArmSession(DeviceTime):
    """A connected board (and on the simulated board its simulator) set up for the arm protocols.

    Construction refuses latched faults (unless ``clear_faults``), writes ARM_CHANNEL_PARAMS (with
    ``channel_params`` over it) to TSAs 1-3, switches on the IMU and the FSRs and telemetry."""

    def __init__(self, board: Any, *, sim: Any = None, channel_params: dict[str, float] | None = None,
                 tick_period_us: int | None = None, lease_timeout_ms: int | None = None, pipeline: int | None = None,
                 clear_faults: bool = False, move_rate_rev_s: float = 3.0) -> None:
        if clear_faults:
            board.clear_faults(list(ARM_CHANNELS))
        else:
            board.prepare_to_move(list(ARM_CHANNELS), "the experiment")
        self.board = board
        self.sim = sim
        self.stop = threading.Event()
        self.move_rate_rev_s = move_rate_rev_s
        self.pipeline = pipeline if pipeline is not None else (2 if sim is not None else 1)
        if not isinstance(board.tlm, FullTelemetryBuffer):
            buf = FullTelemetryBuffer()
            buf.decimation = board.tlm.decimation
            board.tlm = buf
        self.channel_params = dict(ARM_CHANNEL_PARAMS, **(channel_params or {}))
        for ch in ARM_CHANNELS:
            board.set_params("channel", self.channel_params, channel=ch)
        g = board.get_params("global")
        values: dict[str, int] = {"sensors_enabled": int(g.get("sensors_enabled", 0)) | IMU_BIT | FSR_BIT}
        if lease_timeout_ms is None and sim is not None:
            lease_timeout_ms = 10000  # simulated time runs faster than the host's keep-alive (TcsSession)
        if lease_timeout_ms is not None:
            values["lease_timeout_ms"] = int(lease_timeout_ms)
        if tick_period_us is not None:
            values["tick_period_us"] = int(tick_period_us)
        board.set_params("global", values)
        board.set_telemetry(1)
        self._clock_offset_s: float | None = None
        self.run_underruns: list[tuple[str, int]] = []
        self.move_underruns = 0
        self.bend_loop_values: dict[str, Any] | None = None
        self._wait(0.3)  # the IMU's first reports (it asks for them once enabled)

    def set_bend_loop(self, values: dict[str, Any] | None) -> None:
        """The bending space's IMU loop (parameter block ``bend``, firmware/include/bend_loop.h) on
        with ``values`` over the board's block, or off (None)."""
        self.board.set_params("bend", {**(values or {}), "enabled": 1 if values is not None else 0})
        self.bend_loop_values = None if values is None else self.board.get_params("bend")

    # ---- moves -----------------------------------------------------------------------
    def measured_turns(self) -> FloatArray:
        return np.asarray(self.board.status()["measured_turns"], float)[[c - 1 for c in ARM_CHANNELS]]

    def _stream(self, traj: Trajectory, progress: ProgressFn | None = None) -> Any:
        board = self.board
        n_rows = traj.sample_count(board.tick_period_s)
        return board.stream(traj, pipeline=self.pipeline, stop=self.stop, wall_timeout_s=2.0 * traj.duration_s + 60.0,
                            progress=None if progress is None else
                            (lambda k, n: progress(k * board.tick_period_s, n_rows * board.tick_period_s)))

    def move_to(self, turns: dict[int, float], rate_rev_s: float | None = None, hold_s: float = 0.3) -> None:
        """Ramp each given channel (1-based) from its measured turns to ``turns[ch]`` together, at
        ``rate_rev_s`` for the longest move, then hold ``hold_s`` (not logged)."""
        here = dict(zip(ARM_CHANNELS, self.measured_turns()))
        chans = tuple(sorted(turns))
        dist = max(abs(turns[c] - here[c]) for c in chans)
        if dist < 1e-3:
            return
        rate = rate_rev_s or self.move_rate_rev_s
        t1 = dist / rate
        sp = np.array([[here[c] for c in chans], [turns[c] for c in chans], [turns[c] for c in chans]])
        traj = Trajectory(np.array([0.0, t1, t1 + hold_s]), sp, chans, "motor_rev", "linear", "move")
        moved = self._stream(traj)
        self.move_underruns += int(moved.underruns)
        if moved.interrupted:
            raise ExperimentInterrupted("the move", None)

    # ---- recording -------------------------------------------------------------------
    def run(self, traj: Trajectory, name: str, progress: ProgressFn | None = None, settle_s: float = 0.3,
            move_first: bool = True) -> ArmRecording:
        """Stream ``traj`` (motor_rev on arm channels, the bending space on 1-3, or the voltage
        space) while collecting telemetry; a motor_rev trajectory is first ramped to (``move_first``).
        The bending or voltage space is switched on for the run and off after it (holding where
        the motors are)."""
        if not set(traj.channels) <= set(ARM_CHANNELS):
            raise ExperimentError(f"arm protocols run on channels {ARM_CHANNELS}; got {traj.channels}")
        if traj.space not in ("motor_rev", BEND_SPACE, VOLTS_SPACE):
            raise ExperimentError(f"arm protocols stream motor_rev, {BEND_SPACE} or {VOLTS_SPACE}; got {traj.space}")
        board = self.board
        if traj.space == "motor_rev" and move_first:
            self.move_to({c: float(traj.setpoints[0, k]) for k, c in enumerate(traj.channels)})
        space_code = SPACE_CODES.get(traj.space)
        if space_code is None:
            raise ExperimentError(f"the board's protocol has no {traj.space!r} setpoint space")
        switched = [c for c in traj.channels if space_code != 0]
        if traj.space == BEND_SPACE:
            board.set_bend_space(True)
        elif switched:
            for c in switched:
                board.set_params("channel", {"setpoint_space": space_code}, channel=c)
        recorder = TelemetryRecorder(board, name="tsactl-arm-log")
        try:
            result = self._stream(traj, progress)
            if not result.interrupted:
                self._wait(settle_s)
        finally:
            tlm = recorder.stop()
            loop_state = self.board.bend_loop() if traj.space == BEND_SPACE and self.bend_loop_values else None
            if traj.space == BEND_SPACE:
                self._leave_bend_space()
            elif switched:
                self._leave_space(switched)
        first = result.first_push_tick
        tick = tlm["tick"]
        keep, t_dev = played_window(tick, first, board.tick_period_s)
        cols: dict[str, FloatArray] = {"time_s": t_dev}
        for c in ARM_CHANNELS:
            cols[f"ch{c}_turns"] = tlm["measured_rev"][keep, c - 1]
            cols[f"ch{c}_setpoint_turns"] = tlm["setpoint_rev"][keep, c - 1]
            cols[f"ch{c}_effort_V"] = tlm["effort_V"][keep, c - 1]
        bend, direction = imu_bend_direction_deg(tlm)
        cols["imu_bend_deg"], cols["imu_direction_deg"] = bend[keep], direction[keep]
        if "imu_age_ms" in tlm:
            age = tlm["imu_age_ms"][keep].astype(float)
            cols["imu_age_ms"] = np.where(age >= 255, np.nan, age)
        for k, col in enumerate(FSR_COLUMNS):  # NaN where the device had no reading (FSRs off)
            cols[col] = tlm["fsr_N"][keep, k]
        if traj.space == BEND_SPACE:
            cols["desired_bend_deg"] = np.degrees(np.interp(t_dev, traj.time_s, traj.setpoints[:, 0]))
            cols["desired_direction_deg"] = np.degrees(np.interp(t_dev, traj.time_s, traj.setpoints[:, 1]))
            if traj.interpolation == "hold":
                idx = np.clip(np.searchsorted(traj.time_s, t_dev + 1e-12, side="right") - 1, 0, None)
                cols["desired_bend_deg"] = np.degrees(traj.setpoints[idx, 0])
                cols["desired_direction_deg"] = np.degrees(traj.setpoints[idx, 1])
        if self.sim is not None and t_dev.size:
            cols.update(self._truth_columns(tick[keep], cols))
        meta = {"trajectory": traj.description, "space": traj.space, "duration_s": traj.duration_s,
                "channels": list(traj.channels), "tick_period_s": board.tick_period_s, "first_push_tick": first,
                "underruns": result.underruns, "reordered": result.reordered, "pipeline": self.pipeline,
                "channel_params": self.channel_params, "telemetry_tick_gaps": board.tlm.tick_gaps,
                "firmware_build_id": board.hello.get("build_id"), "fsr_source": "telemetry",
                "status": "interrupted" if result.interrupted else "complete"}
        if loop_state is not None:
            meta["bend_loop"] = {"params": self.bend_loop_values, "state": int(loop_state["state"]),
                                 "updates": int(loop_state["updates"]),
                                 "correction_deg": [v / 100.0 for v in loop_state["correction_centideg"]],
                                 "error_deg": [v / 100.0 for v in loop_state["error_centideg"]]}
        self.run_underruns.append((name, int(result.underruns)))
        rec = ArmRecording(name, cols, meta)
        if result.interrupted:
            raise ExperimentInterrupted(name, rec)
        return rec

    def _leave_bend_space(self) -> None:
        """Back to the turns space, holding where the motors are."""
        self.board.set_bend_space(False)
        self.board.hold(dict(zip(ARM_CHANNELS, self.measured_turns().tolist())))

    def _leave_space(self, channels: list[int]) -> None:
        here = dict(zip(ARM_CHANNELS, self.measured_turns().tolist()))
        for c in channels:
            self.board.set_params("channel", {"setpoint_space": 0}, channel=c)
        self.board.hold({c: here[c] for c in channels})

    # ---- the simulator's ground truth ------------------------------------------------
    def _truth_columns(self, tick: np.ndarray, cols: dict[str, FloatArray]) -> dict[str, FloatArray]:
        if not getattr(self.sim, "records_truth", True):  # a board started without its ground-truth record
            return {}
        truth = self.sim.truth()
        t_sim = truth["t_s"]
        if t_sim.size == 0:
            return {}
        idx = [c - 1 for c in ARM_CHANNELS]
        t_dev = tick * self.board.tick_period_s
        measured = np.column_stack([cols[f"ch{c}_turns"] for c in ARM_CHANNELS])
        off = self._clock_offset(t_dev, measured, t_sim, truth["turns"][:, idx])
        at = t_dev + off
        out = {f"true_ch{c}_turns": np.interp(at, t_sim, truth["turns"][:, c - 1]) for c in ARM_CHANNELS}
        out["true_bend_deg"] = np.interp(at, t_sim, truth["bend_deg"][:, idx[0]])
        # the direction wraps: interpolate its unit vector
        a = np.radians(truth["direction_deg"][:, idx[0]])
        out["true_direction_deg"] = np.degrees(np.arctan2(np.interp(at, t_sim, np.sin(a)), np.interp(at, t_sim, np.cos(a))))
        for c in ARM_CHANNELS:
            out[f"true_force{c}_N"] = np.interp(at, t_sim, truth["force_N"][:, c - 1])
            out[f"true_ch{c}_volts"] = np.interp(at, t_sim, truth["volts"][:, c - 1])
        if "imu_age_ms" in cols:  # the true bend when the IMU's report was sampled
            age = np.nan_to_num(cols["imu_age_ms"], nan=0.0) * 1e-3
            out["true_bend_at_imu_deg"] = np.interp(at - age, t_sim, truth["bend_deg"][:, idx[0]])
        return out

    def _clock_offset(self, t_dev: FloatArray, turns: FloatArray, t_sim: FloatArray, true_turns: FloatArray) -> float:
        """simulated time - device time, matching measured and true turns of the three motors
        (the firmware's tick clock starts at its boot); kept once found over a run that moved."""
        from scipy.optimize import minimize_scalar  # noqa: PLC0415

        if self._clock_offset_s is not None and float(np.ptp(turns, axis=0).max()) < 0.5:
            return self._clock_offset_s
        guess = float(t_sim[-1] - t_dev[-1]) if self._clock_offset_s is None else self._clock_offset_s

        def cost(off: float) -> float:
            return float(np.mean([(np.interp(t_dev + off, t_sim, true_turns[:, k]) - turns[:, k]) ** 2
                                  for k in range(turns.shape[1])]))

        grid = guess + np.linspace(-0.5, 0.5, 201)
        best = grid[int(np.argmin([cost(g) for g in grid]))]
        r = minimize_scalar(cost, bounds=(best - 0.01, best + 0.01), method="bounded", options={"xatol": 1e-5})
        if float(np.ptp(turns, axis=0).max()) >= 0.5 or self._clock_offset_s is None:
            self._clock_offset_s = float(r.x)
        return float(r.x)
