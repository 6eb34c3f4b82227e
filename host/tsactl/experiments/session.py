"""A connected board set up for the experiment protocols, and what one streamed protocol records
(docs/cli.md "tsactl experiment", docs/tcs.md).

``TcsSession`` writes the channel's controller settings, streams a trajectory while collecting
telemetry and returns a ``Recording`` ready for ``tsactl identify tcs``: ``time_s`` (device
clock, 0 at the first played row), ``turns`` (the encoder's measured turns), ``contraction_mm``
(from the length sensor), plus ``setpoint_turns`` and ``effort_V``. The protocol families build
on it: ``characterisation`` (ch. 5), ``tcs`` (ch. 7), ``finger`` (ch. 3.5.1).

Where ``contraction_mm`` comes from, in this order:

1. a length-sensor field of the device telemetry (any field of ``tsa_msg_telemetry_t`` whose name
   holds ``contraction``, ``length`` or ``position``; the host learns the layout from the struct,
   so the column appears as soon as the firmware sends it). Units from the name's suffix
   (``_mm``, ``_um``, ``_m``; none: mm). contraction = +-(reading - reading at the reference),
   the sign fixed by the physics: twisting contracts, so the contraction rises with the turns;
2. on the simulated board, the ADS1115 sensor's noise-free output in the simulator's record
   (``sensor_V``, quantised to the sensor's 0.14 mm like the real part), converted back through
   the SPS-L225-HALS transfer, on the device clock (aligned by matching measured and true turns);
3. otherwise no contraction (the column is NaN and the sidecar says so).

The reference (zero contraction) is the reading of the untwisted string at the start of a
session (``TcsSession.reference``), so every log of a session shares one zero.
"""

from __future__ import annotations

import json
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from tsactl.device.board import TELEMETRY_DTYPE, TelemetryBuffer
from tsactl.device.protocol import SETPOINT_SPACES
from tsactl.native.rig import RIG
from tsactl.runs.trajectory import Trajectory

FloatArray = NDArray[np.float64]

#: the rig's TCS channel (tsa/rig.h), in the API's numbering 1..4
TCS_CHANNEL = RIG.tcs_channel + 1
#: the TCS channel's maximum turns (tsa/rig.h; its limit_max_rev in params/default.toml, docs/parameters.md)
TCS_MAX_TURNS = RIG.tcs_max_turns
#: controller settings the protocols use on the TCS channel: P + velocity feed-forward so the shaft
#: follows a 1.2 rev/s ramp closely (kff = nu 2 pi / Km^ of docs/simulator.md), limits over 0..40 turns
TCS_CHANNEL_PARAMS: dict[str, float] = {"kp_v_per_rev": 8.0, "kff_v_per_rps": 1.9, "limit_min_rev": -5.0,
                                        "limit_max_rev": TCS_MAX_TURNS, "setpoint_space": 0}
#: the control period a session sets on the simulated board unless told otherwise: half the rows
#: of the firmware's default 8 ms, so a Python host on a shared machine streams them with margin
SIM_TICK_PERIOD_US = 16000
LOG_COLUMNS = ["time_s", "turns", "contraction_mm", "setpoint_turns", "effort_V"]
_KNOWN_TLM = {"tick", "setpoint_counts", "measured_counts", "effort_mv", "faults"}  # decoded by TelemetryBuffer
_SENSOR_WORDS = ("contraction", "length", "position")
#: setpoint spaces whose values the device turns into motor turns with an uploaded model
#: (docs/protocol.md): trajectory space name -> the channel's setpoint_space code
MODEL_SPACES: dict[str, int] = {name: SETPOINT_SPACES[name] for name in ("hysteretic", "tcs_contraction")}


class ExperimentError(ValueError):
    """A protocol request or a run is not possible; the message names what and what is allowed."""


class ExperimentInterrupted(KeyboardInterrupt):
    """The session's ``stop`` was set (Ctrl-C, SIGTERM) during a stream: the channel holds where it
    was. ``recording``: what the interrupted run recorded (``meta["status"] == "interrupted"``),
    None for an unlogged move. A KeyboardInterrupt, so a protocol stops as at Ctrl-C."""

    def __init__(self, name: str, recording: Recording | None) -> None:
        super().__init__(f"{name} interrupted")
        self.name = name
        self.recording = recording


def require_positive(**values: float) -> None:
    """Raises ExperimentError naming the first value that is not a finite number > 0."""
    for name, v in values.items():
        if not (np.isfinite(v) and v > 0):
            raise ExperimentError(f"{name} = {v}: must be a finite number > 0")


def ramp_trajectory(start: float, stop: float, rate_rev_s: float, *, hold_s: float = 0.0,
                    channel: int = TCS_CHANNEL) -> Trajectory:
    """A straight move start -> stop at ``rate_rev_s``, then held ``hold_s``."""
    require_positive(rate_rev_s=rate_rev_s)
    t1 = abs(stop - start) / rate_rev_s
    t = np.array([0.0, t1, t1 + max(hold_s, 0.0)])
    return Trajectory(t, np.array([[start], [stop], [stop]]), (channel,), "motor_rev", "linear",
                      f"ramp {start:g}->{stop:g} turns at {rate_rev_s:g} rev/s")


# ----------------------------------------------------------------------------- telemetry with sensors


def sensor_fields(dtype: np.dtype = TELEMETRY_DTYPE) -> list[str]:
    """Telemetry fields that look like a length sensor reading (see the module doc)."""
    return [n for n in dtype.names or () if n not in _KNOWN_TLM and any(w in n.lower() for w in _SENSOR_WORDS)
            and "desired" not in n]


def _unit_to_mm(name: str) -> float:
    lower = name.lower()
    if lower.endswith("_um"):
        return 1e-3
    if lower.endswith("_m"):
        return 1e3
    return 1.0


class FullTelemetryBuffer(TelemetryBuffer):
    """TelemetryBuffer whose ``take`` also returns every field it does not know (e.g. sensor
    readings the firmware adds to tsa_msg_telemetry_t), as float arrays, (n, k) for arrays.

    Every take has the same keys, also when no frame arrived since the last one (a stalled link
    or simulator), and all its columns come from one set of frames taken under the lock."""

    def take(self, clear: bool = True) -> dict[str, np.ndarray]:
        rec, out = self._decode(self._take_rows(clear))  # the base decoding, of exactly these frames
        for name in TELEMETRY_DTYPE.names or ():
            if name not in _KNOWN_TLM:
                out[name] = decode_field(name, rec[name])
        return out


def decode_field(name: str, raw: np.ndarray) -> np.ndarray:
    """A telemetry field as floats in its unit: ``*_centi*`` integers are hundredths, their
    TSA_TELEMETRY_NONE / _NONE_U sentinel (no reading) becomes NaN; ``*_ma`` (the motor current)
    stays in mA with the same sentinel as NaN."""
    values = raw.astype(float)
    if name.endswith("_ma") and raw.dtype.kind == "i":
        return np.where(raw == -32768, np.nan, values)
    if "centi" in name and raw.dtype.kind in "iu":
        none = -32768 if raw.dtype.kind == "i" else 65535
        values = np.where(raw == none, np.nan, values * 0.01)
    return values


# ----------------------------------------------------------------------------- recordings


class TelemetryRecorder:
    """Drains a board's telemetry on a thread (every 50 ms) while a stream plays, from an empty
    buffer; :meth:`stop` ends it and returns every frame taken as one array per field."""

    def __init__(self, board: Any, name: str = "tsactl-experiment-log") -> None:
        self.board = board
        self._chunks: list[dict[str, np.ndarray]] = []
        self._done = threading.Event()
        board.telemetry(clear=True)
        self._thread = threading.Thread(target=self._pump, daemon=True, name=name)
        self._thread.start()

    def _pump(self) -> None:
        while not self._done.wait(0.05):
            self._chunks.append(self.board.telemetry())
        self._chunks.append(self.board.telemetry())

    def stop(self) -> dict[str, np.ndarray]:
        self._done.set()
        self._thread.join(timeout=5)
        chunks = self._chunks
        return {k: np.concatenate([c[k] for c in chunks]) for k in chunks[-1]}  # every take has every key


def played_window(tick: np.ndarray, first_push_tick: int | None, tick_period_s: float) -> tuple[np.ndarray, FloatArray]:
    """The frames of a stream (those after the tick of its first pushed row) and their device time from
    the first played row. No row pushed: from the first frame; none kept if there is none."""
    first = first_push_tick
    keep = tick > (first if first is not None else (tick[0] - 1 if tick.size else 0))
    zero = first + 1 if first is not None else (tick[keep][0] if keep.any() else 0)
    return keep, (tick[keep] - zero) * tick_period_s


@dataclass
class Recording:
    """One streamed protocol: rows on the device clock (time 0 at the first played row)."""

    name: str
    time_s: FloatArray
    turns: FloatArray
    setpoint_turns: FloatArray
    effort_V: FloatArray
    contraction_mm: FloatArray
    contraction_source: str
    meta: dict[str, Any] = field(default_factory=dict)
    #: a model-space stream's columns after LOG_COLUMNS: ``desired_scheduled`` (the trajectory at
    #: the row's time: after an underrun the device plays later rows later), and for the
    #: hysteretic space the device's ``device_desired`` / ``predicted`` (telemetry, the row played)
    extra: dict[str, FloatArray] = field(default_factory=dict)
    #: the log's name for the sensor column (``contraction_mm``; the finger's angle: ``angle_deg``)
    output_column: str = "contraction_mm"

    def write(self, path: str | Path) -> Path:
        """CSV (LOG_COLUMNS with the sensor column named ``output_column``, then the ``extra``
        columns) plus a JSON sidecar ``<path>.json``."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        columns = [self.output_column if c == "contraction_mm" else c for c in LOG_COLUMNS] + list(self.extra)
        data = np.column_stack([self.time_s, self.turns, self.contraction_mm, self.setpoint_turns, self.effort_V,
                                *self.extra.values()])
        np.savetxt(path, data, delimiter=",", header=",".join(columns), comments="", fmt="%.6f")
        side = {"protocol": self.name, "columns": columns, "rows": int(self.time_s.size),
                "contraction_source": self.contraction_source, **self.meta}
        path.with_suffix(path.suffix + ".json").write_text(json.dumps(side, indent=1, default=str) + "\n")
        return path


ProgressFn = Callable[[float, float], None]


class DeviceTime:
    """What the experiment sessions (TcsSession, the arm's ArmSession) share: waiting in device
    time, and the runs that underran."""

    sim: Any
    run_underruns: list[tuple[str, int]]

    def _wait(self, seconds: float) -> None:
        """Let ``seconds`` of device time pass: on the simulated board in simulated time (a paced
        simulator pauses while the host is silent, so a wall-clock sleep would not advance it)."""
        if self.sim is not None:
            self.sim.wait_sim_time(seconds)
        else:
            time.sleep(seconds)

    def underran(self) -> list[tuple[str, int]]:
        """The recorded runs that found the device's setpoint ring empty: (name, underrun ticks)."""
        return [(name, n) for name, n in self.run_underruns if n > 0]


class TcsSession(DeviceTime):
    """A connected board (and, on the simulated board, its simulator) set up for TCS protocols.

    ``sim`` is a ``tsactl.simboard.harness.SimulatedBoard`` or None (a real rig). Construction writes
    TCS_CHANNEL_PARAMS to the channel, switches telemetry on and records the reference reading
    of the (untwisted) string."""

    def __init__(self, board: Any, *, channel: int = TCS_CHANNEL, sim: Any = None,
                 channel_params: dict[str, float] | None = None, move_rate_rev_s: float = 4.0,
                 lease_timeout_ms: int | None = None, tick_period_us: int | None = None,
                 pipeline: int | None = None, sensor: str | None = None, relative: bool = True,
                 clear_faults: bool = False, extra_fields: tuple[str, ...] = (),
                 output_column: str = "contraction_mm") -> None:
        if not 1 <= channel <= 4:
            raise ExperimentError(f"channel {channel}: allowed 1..4")
        if clear_faults:  # the user's explicit choice (tsactl experiment --clear-faults)
            board.clear_faults([channel])
        else:  # FaultsLatched before anything changes when an e-stop, a limit or a stall is latched
            board.prepare_to_move([channel], "the experiment")
        self.board = board
        self.channel = channel
        self.sim = sim
        #: set it (a signal handler: tsactl experiment on Ctrl-C / SIGTERM) to end the stream in
        #: progress; the channel holds and the run raises ExperimentInterrupted with what it recorded
        self.stop = threading.Event()
        self.move_rate_rev_s = move_rate_rev_s
        self._sensor = sensor  # a telemetry field to read instead of the length-sensor search
        self.relative = relative  # contraction from the reference (TCS); False: the reading itself
        self.extra_fields = extra_fields  # telemetry fields every recording keeps (Recording.extra, decoded)
        self.output_column = output_column  # the logs' name for the sensor column (the finger: angle_deg)
        # two stream commands in flight on the simulated board (lossless local link: no reordering,
        # and StreamResult.reordered would show it); one on a real link
        self.pipeline = pipeline if pipeline is not None else (2 if sim is not None else 1)
        if not isinstance(board.tlm, FullTelemetryBuffer):
            buf = FullTelemetryBuffer()
            buf.decimation = board.tlm.decimation
            board.tlm = buf
        self.channel_params = dict(TCS_CHANNEL_PARAMS, **(channel_params or {}))
        board.set_params("channel", self.channel_params, channel=channel)
        if lease_timeout_ms is None and sim is not None:
            # the simulation runs ~7x real time: the 1 s device lease is ~0.14 s of host time, within
            # reach of a busy host's keep-alive; 10 s of simulated time is ~1.4 s of host time
            lease_timeout_ms = 10000
        if tick_period_us is None and sim is not None:
            # unthrottled (~7x real time) an 8 ms tick is ~900 rows/s of host time, more than a
            # shared host streams without underruns; the --sim commands also cap and pace the
            # simulator (tsactl.simboard.harness.scripted_board), the 16 ms tick keeps the host's share small
            tick_period_us = SIM_TICK_PERIOD_US
        values: dict[str, int] = {}
        if lease_timeout_ms is not None:
            values["lease_timeout_ms"] = int(lease_timeout_ms)
        if tick_period_us is not None:
            values["tick_period_us"] = int(tick_period_us)
        if values:
            board.set_params("global", values)
        board.set_telemetry(1)
        self._clock_offset_s: float | None = None  # simulated time - device time
        #: every recorded run in order: (name, underrun ticks); a repeated run appears again
        self.run_underruns: list[tuple[str, int]] = []
        self.move_underruns = 0  # underrun ticks of the unlogged moves between runs
        self.reference_mm: dict[str, float] = self._reading_now()  # zero contraction, per source

    # ---- sensor --------------------------------------------------------------------
    @property
    def sensor_field(self) -> str | None:
        if self._sensor is not None:
            return self._sensor
        names = sensor_fields()
        return names[0] if names else None

    def _sim_position_mm(self, sensor_v: FloatArray) -> FloatArray:
        p = self._sim_params()
        return (sensor_v - p["sensor_V_at_zero"]) / p["sensor_V_per_mm"]

    def _sim_params(self) -> dict[str, float]:
        if not hasattr(self, "_sim_params_cache"):
            self._sim_params_cache = self.sim.plant_params(self.channel - 1)
        return self._sim_params_cache

    def _telemetry_reading(self, tlm: dict[str, np.ndarray], rows: NDArray[np.bool_] | slice = slice(None)) -> FloatArray | None:
        """The sensor field's readings (mm) in ``tlm``, None if the field is absent or all NaN."""
        name = self.sensor_field
        if name is None or name not in tlm:
            return None
        values = tlm[name][rows]
        reading = (values[:, self.channel - 1] if values.ndim == 2 else values) * _unit_to_mm(name)
        return reading if reading.size and np.isfinite(reading).any() else None

    def _reading_now(self) -> dict[str, float]:
        """The readings now (mm) by source: "telemetry" (the sensor field), "sim" (the simulator)."""
        out: dict[str, float] = {}
        if self.sensor_field is not None:
            self.board.telemetry(clear=True)
            self._wait(max(0.1, 12 * self.board.tick_period_s))  # about a dozen telemetry frames
            reading = self._telemetry_reading(self.board.telemetry())
            if reading is not None:
                out["telemetry"] = float(np.nanmedian(reading[-10:]))
        if self.sim is not None and self.relative:
            truth = self.sim.truth()
            if truth["t_s"].size:
                out["sim"] = float(self._sim_position_mm(truth["sensor_V"][-1:, self.channel - 1])[0])
        return out

    # ---- streaming -----------------------------------------------------------------
    def measured_turns(self) -> float:
        return float(self.board.status()["measured_turns"][self.channel - 1])

    def move_to(self, turns: float, rate_rev_s: float | None = None, hold_s: float = 0.3) -> None:
        """Stream a ramp from the measured position to ``turns`` (not logged). Like every stream it
        refuses to start while the channel has an e-stop, a limit or a stall latched (FaultsLatched)."""
        here = self.measured_turns()
        if abs(here - turns) < 1e-3:
            return
        moved = self.board.stream(ramp_trajectory(here, turns, rate_rev_s or self.move_rate_rev_s, hold_s=hold_s,
                                                  channel=self.channel), pipeline=self.pipeline, stop=self.stop,
                                  wall_timeout_s=2.0 * abs(here - turns) / (rate_rev_s or self.move_rate_rev_s) + 60.0)
        self.move_underruns += int(moved.underruns)
        if moved.interrupted:
            raise ExperimentInterrupted(f"the move to {turns:g} turns", None)

    def run(self, traj: Trajectory, name: str, progress: ProgressFn | None = None,
            settle_s: float = 0.2) -> Recording:
        """Move to the trajectory's first setpoint, stream it while collecting telemetry, and
        return the recording (contraction from the sensor telemetry, else the simulator).

        A trajectory in a model space (MODEL_SPACES: desired outputs the device turns into motor
        turns) is streamed as it is, from where the channel is (the caller has put the channel
        in that space with its model; no move first)."""
        if traj.channels != (self.channel,) or not (traj.space == "motor_rev" or traj.space in MODEL_SPACES):
            raise ExperimentError(f"protocol trajectories are on channel {self.channel} in motor_rev or a model "
                                  f"space ({', '.join(MODEL_SPACES)}); got {traj.space} on {traj.channels}")
        board = self.board
        if traj.space == "motor_rev":
            self.move_to(float(traj.setpoints[0, 0]))
        recorder = TelemetryRecorder(board)
        n_rows = traj.sample_count(board.tick_period_s)
        try:
            result = board.stream(traj, pipeline=self.pipeline, wall_timeout_s=2.0 * traj.duration_s + 60.0, stop=self.stop,
                                  progress=None if progress is None else
                                  (lambda k, n: progress(k * board.tick_period_s, n_rows * board.tick_period_s)))
            if not result.interrupted:
                self._wait(settle_s)  # the last frames of the hold
        finally:
            tlm = recorder.stop()
        first = result.first_push_tick
        tick = tlm["tick"]
        keep, t_dev = played_window(tick, first, board.tick_period_s)
        c = self.channel - 1
        turns = tlm["measured_rev"][keep, c]
        contraction, source = self._contraction(tlm, keep, tick[keep], turns)
        meta = {"trajectory": traj.description, "duration_s": traj.duration_s, "channel": self.channel,
                "tick_period_s": board.tick_period_s, "first_push_tick": first, "underruns": result.underruns,
                "reordered": result.reordered, "pipeline": self.pipeline,
                "channel_params": self.channel_params, "reference_mm": self.reference_mm,
                "telemetry_tick_gaps": board.tlm.tick_gaps, "firmware_build_id": board.hello.get("build_id")}
        if self.sim is not None:
            meta["simulated_tcs_load_g"] = self._sim_params().get("load_g")
        extra: dict[str, FloatArray] = {}
        if traj.space in MODEL_SPACES:
            meta["space"] = traj.space
            extra["desired_scheduled"] = np.interp(t_dev, traj.time_s, traj.setpoints[:, 0])
            if traj.space == "hysteretic":
                extra["device_desired"] = tlm["hyst_desired_centi"][keep]
                extra["predicted"] = tlm["hyst_predicted_centi"][keep]
        for name in self.extra_fields:
            values = decode_field(name, tlm[name][keep])
            extra[name] = values[:, c] if values.ndim == 2 else values
        amps = tlm["current_A"][keep, c] if "current_A" in tlm else np.empty(0)
        if np.isfinite(amps).any():  # a G2 channel with telemetry_current: its motor current, A
            extra["current_A"] = amps
        meta["status"] = "interrupted" if result.interrupted else "complete"
        self.run_underruns.append((name, int(result.underruns)))
        rec = Recording(name, t_dev, turns, tlm["setpoint_rev"][keep, c], tlm["effort_V"][keep, c], contraction,
                        source, meta, extra, self.output_column)
        if result.interrupted:
            raise ExperimentInterrupted(name, rec)
        return rec

    def _contraction(self, tlm: dict[str, np.ndarray], keep: NDArray[np.bool_], tick: NDArray[np.int64],
                     turns: FloatArray) -> tuple[FloatArray, str]:
        reading = self._telemetry_reading(tlm, keep)
        if reading is not None and not self.relative:
            return reading, f"telemetry field {self.sensor_field}"
        if reading is not None:
            base = self.reference_mm.get("telemetry", float(reading[0]))
            diff = reading - base
            # twisting contracts: the contraction rises with the turns (fixes a length vs position reading)
            sign = -1.0 if np.ptp(turns) > 0 and np.corrcoef(np.nan_to_num(diff), turns)[0, 1] < 0 else 1.0
            return sign * diff, f"telemetry field {self.sensor_field}"
        if self.sim is not None and self.relative:
            truth = self.sim.truth()
            t_sim = truth["t_s"]
            if tick.size == 0 or t_sim.size == 0:  # nothing recorded yet (an interrupt at a cycle's start)
                return np.full(turns.shape, np.nan), "none: nothing recorded"
            true_turns = truth["turns"][:, self.channel - 1]
            t_dev = tick * self.board.tick_period_s
            off = self._clock_offset(t_dev, turns, t_sim, true_turns)
            pos = self._sim_position_mm(np.interp(t_dev + off, t_sim, truth["sensor_V"][:, self.channel - 1]))
            return pos - self.reference_mm.get("sim", float(pos[0])), \
                "simulator: ADS1115 sensor output (noise-free, 0.14 mm steps) through the SPS-L225-HALS transfer"
        return np.full(turns.shape, np.nan), "none: the telemetry carries no length sensor and this is not the simulator"

    def _clock_offset(self, t_dev: FloatArray, turns: FloatArray, t_sim: FloatArray, true_turns: FloatArray) -> float:
        """simulated time - device time, by matching the measured turns with the true ones (the
        firmware's tick clock starts at its boot; estimated once per session)."""
        from scipy.optimize import minimize_scalar  # noqa: PLC0415

        if self._clock_offset_s is not None and np.ptp(turns) < 0.5:
            return self._clock_offset_s
        guess = float(t_sim[-1] - t_dev[-1]) if self._clock_offset_s is None else self._clock_offset_s

        def cost(off: float) -> float:
            return float(np.mean((np.interp(t_dev + off, t_sim, true_turns) - turns) ** 2))

        grid = guess + np.linspace(-0.5, 0.5, 201)
        best = grid[int(np.argmin([cost(g) for g in grid]))]
        r = minimize_scalar(cost, bounds=(best - 0.01, best + 0.01), method="bounded", options={"xatol": 1e-5})
        self._clock_offset_s = float(r.x)
        return self._clock_offset_s

    def set_load(self, grams: float) -> None:
        if self.sim is None:
            raise ExperimentError("no simulator: the load is changed by the user on a real rig")
        self.sim.set_tcs_load(grams, channel=self.channel - 1)
        self._sim_params_cache = self.sim.plant_params(self.channel - 1)

    def reading_untwisted(self) -> float:
        """The sensor reading (mm) with the string held untwisted at 0 turns now (NaN: no sensor)."""
        self.move_to(0.0)
        self._wait(0.05)
        now = self._reading_now()
        return now.get("telemetry", now.get("sim", float("nan")))
