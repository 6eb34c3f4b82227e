"""The simulated board from Python: start ``build/tsasim`` on a firmware ELF and talk to it.

``SimulatedBoard`` runs the harness as a child process. UART0 is served on
``socket://127.0.0.1:PORT`` (``board.url``, open it with ``serial.serial_for_url``); the harness
takes JSON-line commands on its stdin and answers on its stdout (docs/simulator.md). Simulated
time runs as fast as the host allows, so nothing here assumes wall-clock speed: waits are in
simulated seconds, and the only wall-clock limit is a stall detector (no simulated progress for
``stall_timeout_s`` wall seconds means the harness is hung).
"""

from __future__ import annotations

import json
import math
import os
import queue
import shutil
import subprocess
import tempfile
import threading
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from tsactl.native.rig import RIG

CHANNELS = 4
DEFAULT_ELF = Path("build/firmware/tsa_firmware.elf")
PLANT_KINDS = ("motor_tsa", "finger", "tcs", "arm", "compliant", "scp", "bicep", "scp_tcs")
#: The rig's layout (tsa/rig.h): the soft finger (angle sensor on an ADC pin) and the TCS (length
#: sensor on an ADS1115 input) on their channels; the other channels keep the motor + TSA plant.
RIG_PLANTS: dict[int, str] = RIG.plants
#: The soft manipulator of ch. 2 (tsa/rig.h): TSAs 1-3 bend one arm (FSRs on ADC1-ADC3, the BNO080
#: on the TWI bus); the other channel keeps the plain motor + TSA plant.
ARM_PLANTS: dict[int, str] = {c: "arm" for c in RIG.arm_channels}


class SimulatorError(RuntimeError):
    """The harness could not start, rejected a command, died or stopped making progress."""


def project_root() -> Path:
    """The checkout this package lives in (the directory holding the Makefile and host/sim)."""
    here = Path(__file__).resolve()
    for parent in here.parents:
        if (parent / "host" / "sim").is_dir() and (parent / "Makefile").is_file():
            return parent
    return Path.cwd()


def find_harness(path: str | os.PathLike[str] | None = None) -> Path:
    """The tsasim binary: ``path``, else $TSASIM, else <project>/build/tsasim."""
    candidates = [Path(path)] if path else []
    if not path and os.environ.get("TSASIM"):
        candidates.append(Path(os.environ["TSASIM"]))
    if not path:
        candidates.append(project_root() / "build" / "tsasim")
    for c in candidates:
        if c.is_file() and os.access(c, os.X_OK):
            return c
    raise SimulatorError(
        f"simulator harness not found (looked at {', '.join(str(c) for c in candidates)}); build it with `make sim`"
    )


def selftest_elf(name: str = "harness_fw") -> Path:
    """ELF of one of the harness's own test programs (host/sim/testfw/NAME.c, built by `make sim`)."""
    return project_root() / "build" / "sim" / "testfw" / f"{name}.elf"


class SimulatedBoard:
    """An ATmega2560 running ``elf`` with four motor/TSA plants on its pins.

    Parameters: ``eeprom`` an EEPROM image file (loaded at start if it exists, saved at exit and
    by :meth:`eeprom_save`), ``vcd`` a VCD trace file, ``params`` plant constants applied at start
    (``{"damping_Nms": 0.02}`` for every channel or ``{0: {...}, 2: {...}}`` per channel),
    ``pty`` to also expose UART0 as a pseudo-terminal (``board.pty_path``), ``realtime`` to
    throttle to wall-clock speed, ``speed`` a speed cap in simulated seconds per wall second (the
    simulator runs as fast as the host allows but no faster; ``realtime`` is ``speed=1``; change it
    later with :meth:`set_speed_cap`), ``host_lead_s`` to pause simulated time while a connected
    host has sent nothing for that long in simulated time (a host process stalled on a loaded
    machine then costs wall time, not underruns; ``stats()["host_pauses"]`` counts the pauses;
    waits in simulated time (:meth:`wait_sim_time`) run regardless), ``crash_policy`` "halt" or "reset" (what the board does when
    the CPU crashes or stops), ``truth_csv`` a CSV copy of the ground truth, ``truth=False`` to
    record no ground truth (long interactive sessions: the record grows by 392 bytes per sample),
    ``channel_plants`` the plant kind per channel (e.g. RIG_PLANTS, the rig's layout; unlisted
    channels keep "motor_tsa"), ``tcs_load_g`` the TCS channel's load at start.
    """

    def __init__(
        self,
        elf: str | os.PathLike[str] | None = None,
        eeprom: str | os.PathLike[str] | None = None,
        vcd: str | os.PathLike[str] | None = None,
        *,
        harness: str | os.PathLike[str] | None = None,
        port: int = 0,
        pty: bool = False,
        params: Mapping[Any, Any] | None = None,
        truth: bool = True,
        truth_rate_hz: float = 1000.0,
        truth_csv: str | os.PathLike[str] | None = None,
        plant_step_us: float = 20.0,
        supply_V: float = 12.0,
        realtime: bool = False,
        speed: float | None = None,
        host_lead_s: float | None = None,
        crash_policy: str = "halt",
        stall_timeout_s: float = 20.0,
        channel_plants: Mapping[int, str] | None = None,
        tcs_load_g: float | None = None,
    ) -> None:
        elf_path = Path(elf) if elf is not None else project_root() / DEFAULT_ELF
        if not elf_path.is_file():
            raise SimulatorError(f"firmware ELF {elf_path} does not exist (build it with `make firmware`)")
        if crash_policy not in ("halt", "reset"):
            raise ValueError(f"crash_policy must be 'halt' or 'reset', got {crash_policy!r}")
        if not 0 <= port <= 65535:
            raise ValueError(f"port must be 0..65535, got {port}")
        self.elf = elf_path
        self.eeprom = Path(eeprom) if eeprom is not None else None
        self.vcd = Path(vcd) if vcd is not None else None
        self._harness = find_harness(harness)
        self._tmp = Path(tempfile.mkdtemp(prefix="tsasim-"))
        self._truth_path = self._tmp / "truth.bin"
        self._log_path = self._tmp / "tsasim.log"
        args = [
            str(self._harness), "--elf", str(self.elf), "--port", str(port),
            *(["--truth", str(self._truth_path)] if truth else []), "--truth-rate", repr(float(truth_rate_hz)),
            "--step-us", repr(float(plant_step_us)), "--supply", repr(float(supply_V)),
            "--crash-policy", crash_policy,
        ]  # fmt: skip
        if pty:
            args.append("--pty")
        if realtime and speed is not None and speed != 1.0:
            raise ValueError(f"realtime=True means speed=1; got speed={speed!r} too")
        cap = 1.0 if realtime else _check_speed(speed)
        if cap:
            args += ["--speed", repr(cap)]
        self.speed_cap = cap
        if host_lead_s is not None:
            lead = float(host_lead_s)
            if not (math.isfinite(lead) and 0.0 <= lead <= 3600.0):
                raise ValueError(f"host_lead_s must be 0..3600 simulated seconds (0: never pause), got {host_lead_s!r}")
            args += ["--host-lead", repr(lead)]
        if self.eeprom is not None:
            args += ["--eeprom", str(self.eeprom)]
        if self.vcd is not None:
            args += ["--vcd", str(self.vcd)]
        if truth_csv is not None:
            args += ["--truth-csv", str(truth_csv)]
        self.channel_plants: dict[int, str] = {c: "motor_tsa" for c in range(CHANNELS)}
        for ch, kind in (channel_plants or {}).items():
            if kind not in PLANT_KINDS:
                raise ValueError(f"plant kind of channel {ch} must be one of {', '.join(PLANT_KINDS)}, got {kind!r}")
            self.channel_plants[_check_channel(ch)] = kind
            args += ["--plant", f"{int(ch)}={kind}"]
        if tcs_load_g is not None:
            tcs = [c for c, k in self.channel_plants.items() if k == "tcs"]
            if not tcs:
                raise ValueError(f"tcs_load_g needs a TCS channel: channel_plants={{{RIG.tcs_channel}: 'tcs'}}")
            for c in tcs:
                args += ["--set", f"{c}.load_g={_check_load_g(tcs_load_g)!r}"]
        for spec in _param_specs(params or {}):
            args += ["--set", spec]
        self._args = args
        self._truth_enabled = truth
        self.stall_timeout_s = stall_timeout_s
        self._proc: subprocess.Popen[str] | None = None
        self._replies: dict[int, queue.Queue[dict[str, Any]]] = {}
        self._lock = threading.Lock()
        self._next_id = 1
        self.events: list[dict[str, Any]] = []
        self.info: dict[str, Any] = {}
        self._reader: threading.Thread | None = None

    # ---- life cycle ----
    def start(self) -> SimulatedBoard:
        if self._proc is not None:
            return self
        self._log = open(self._log_path, "w")  # noqa: SIM115 - closed in close()
        self._proc = subprocess.Popen(
            self._args, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=self._log, text=True, bufsize=1
        )
        self._replies[0] = queue.Queue()
        self._reader = threading.Thread(target=self._read_loop, name="tsasim-control", daemon=True)
        self._reader.start()
        self.info = self._await(0, timeout_s=30.0)
        return self

    def __enter__(self) -> SimulatedBoard:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Stops the harness (it saves the EEPROM image) and removes the temporary files."""
        proc = self._proc
        if proc is None:
            return
        if proc.poll() is None:
            try:
                assert proc.stdin is not None
                proc.stdin.write(json.dumps({"id": -2, "cmd": "quit"}) + "\n")
                proc.stdin.flush()
                proc.stdin.close()
            except (BrokenPipeError, OSError, ValueError):
                pass
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(timeout=10)
        if self._reader is not None:
            self._reader.join(timeout=5)
        self._log.close()
        self._proc = None
        shutil.rmtree(self._tmp, ignore_errors=True)

    def __del__(self) -> None:
        proc = getattr(self, "_proc", None)
        if proc is not None and proc.poll() is None:
            proc.kill()

    @property
    def running(self) -> bool:
        return self._proc is not None and self._proc.poll() is None

    def harness_cpu_s(self) -> float:
        """CPU seconds (user + system) the harness process has used so far (Linux /proc): a load-
        independent measure of simulation cost."""
        if self._proc is None:
            raise SimulatorError("the simulated board is not started")
        fields = Path(f"/proc/{self._proc.pid}/stat").read_text().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")

    def log_tail(self, lines: int = 20) -> str:
        """The last lines the harness wrote to its log (simavr messages, errors)."""
        try:
            return "\n".join(self._log_path.read_text(errors="replace").splitlines()[-lines:])
        except OSError:
            return ""

    # ---- control channel ----
    def _read_loop(self) -> None:
        assert self._proc is not None and self._proc.stdout is not None
        for line in self._proc.stdout:
            try:
                msg = json.loads(line)
            except json.JSONDecodeError:
                continue
            if "event" in msg:
                self.events.append(msg)
                continue
            q = self._replies.get(int(msg.get("id", -1)))
            if q is not None:
                q.put(msg)

    def _send(self, cmd: str, **fields: Any) -> int:
        proc = self._proc
        if proc is None:
            raise SimulatorError("the simulated board is not started (use `with SimulatedBoard(...)` or .start())")
        with self._lock:
            ident = self._next_id
            self._next_id += 1
            self._replies[ident] = queue.Queue()
            line = json.dumps({"id": ident, "cmd": cmd, **fields})
            try:
                assert proc.stdin is not None
                proc.stdin.write(line + "\n")
                proc.stdin.flush()
            except (BrokenPipeError, OSError, ValueError) as e:
                raise self._died(f"could not send {cmd!r}") from e
        return ident

    def _died(self, what: str) -> SimulatorError:
        rc = self._proc.poll() if self._proc else None
        return SimulatorError(f"{what}: the harness exited (status {rc}); its log ends:\n{self.log_tail()}")

    def _await(self, ident: int, timeout_s: float | None = None) -> dict[str, Any]:
        """Waits for the reply to ``ident``. Without timeout_s it waits as long as simulated time
        keeps advancing (checked every second of wall time)."""
        q = self._replies[ident]
        deadline = None if timeout_s is None else time.monotonic() + timeout_s
        last_progress = time.monotonic()
        last_sim = -1.0
        while True:
            try:
                msg = q.get(timeout=1.0)
                break
            except queue.Empty:
                if not self.running:
                    raise self._died("no reply") from None
                now = time.monotonic()
                if deadline is not None and now > deadline:
                    raise SimulatorError(f"no reply from the harness within {timeout_s} s") from None
                if deadline is None:
                    t = self._quick_time()
                    if t > last_sim:
                        last_sim, last_progress = t, now
                    elif now - last_progress > self.stall_timeout_s:
                        raise SimulatorError(
                            f"simulated time stopped advancing for {self.stall_timeout_s} s of wall time"
                        ) from None
        del self._replies[ident]
        if not msg.get("ok", False):
            raise SimulatorError(f"harness rejected the command: {msg.get('error', msg)}")
        return msg

    def _quick_time(self) -> float:
        ident = self._send("time")
        return float(self._await(ident, timeout_s=self.stall_timeout_s)["sim_s"])

    def command(self, cmd: str, **fields: Any) -> dict[str, Any]:
        """Sends one control command and returns its reply (raises SimulatorError on refusal)."""
        return self._await(self._send(cmd, **fields), timeout_s=None if cmd == "wait" else self.stall_timeout_s)

    # ---- the API the tests use ----
    @property
    def url(self) -> str:
        """pyserial URL of UART0: ``serial.serial_for_url(board.url)``."""
        return str(self.info["url"])

    @property
    def port(self) -> int:
        return int(self.info["port"])

    @property
    def pty_path(self) -> str | None:
        return self.info.get("pty")

    def open_serial(self, timeout: float = 5.0, **kwargs: Any) -> Any:
        """A pyserial port on UART0 (timeouts are wall-clock: the simulation runs faster than real time)."""
        import serial

        return serial.serial_for_url(self.url, timeout=timeout, **kwargs)

    def sim_time_s(self) -> float:
        return float(self.command("time")["sim_s"])

    def wait_sim_time(self, seconds: float) -> float:
        """Blocks until simulated time advanced by ``seconds``; returns the new simulated time."""
        if not (seconds >= 0 and math.isfinite(seconds)):
            raise ValueError(f"seconds must be a finite number >= 0, got {seconds}")
        return float(self.command("wait", sim_s=float(seconds))["sim_s"])

    def wait_until(self, sim_s: float) -> float:
        """Blocks until the simulated clock reads ``sim_s``."""
        if not (sim_s >= 0 and math.isfinite(sim_s)):
            raise ValueError(f"sim_s must be a finite number >= 0, got {sim_s}")
        return float(self.command("wait", until_s=float(sim_s))["sim_s"])

    def reset(self) -> None:
        """External reset of the AVR (EEPROM and the plants' state are kept)."""
        self.command("reset")

    def set_params(self, channel: int | None = None, **params: float) -> None:
        """Overrides plant constants of one channel (None: all), e.g. damping_Nms=0.02, cpr=2500."""
        fields: dict[str, Any] = {"channel": _check_channel(channel) if channel is not None else None}
        fields.update({k: float(v) for k, v in params.items()})
        self.command("set", **fields)

    def set_load(self, channel: int, **params: float) -> None:
        """Changes the string load of a channel: preload_N, stiffness_N_per_m (and any plant constant)."""
        self.set_params(channel, **params)

    def plant_params(self, channel: int) -> dict[str, float]:
        """All constants of a channel's plant, plus cpr, invert, supply_V and plant_step_s."""
        return {k: float(v) for k, v in self.command("params", channel=_check_channel(channel))["params"].items()}

    def stall(self, channel: int, on: bool = True) -> None:
        """Locks (or releases) a motor shaft."""
        self.command("stall", channel=_check_channel(channel), on=bool(on))

    def set_speed(self, channel: int, rev_s: float | None) -> None:
        """Forces a shaft to turn at rev_s whatever the drive (None: back to the dynamics)."""
        self.command("speed", channel=_check_channel(channel), rev_s=None if rev_s is None else float(rev_s))

    def stats(self, reset_latency: bool = False) -> dict[str, Any]:
        """Harness counters: edges per channel, UART bytes and RX interrupt latency, resets, speed.
        reset_latency starts a new RX-latency window after this reading."""
        return self.command("stats", reset_latency=bool(reset_latency))

    def set_speed_cap(self, sim_per_wall: float | None) -> None:
        """At most ``sim_per_wall`` simulated seconds per wall second from now on (None or 0: as
        fast as possible). The cap counts from the moment it is set: no burst to catch up."""
        cap = _check_speed(sim_per_wall)
        self.command("speed_cap", sim_per_wall=cap)
        self.speed_cap = cap

    def eeprom_save(self, path: str | os.PathLike[str] | None = None) -> None:
        self.command("eeprom_save", **({"path": str(path)} if path is not None else {}))

    def set_crash_policy(self, policy: str) -> None:
        self.command("crash_policy", policy=policy)

    def imu(self, *, reset: bool = False, nak: int | None = None, sleep: bool | None = None) -> dict[str, Any]:
        """The arm's BNO080 (TWI 0x4B while a channel carries the arm): state ("absent",
        "booting", "ready"), features, last reported quaternion and counters. ``reset=True``
        power-cycles it; ``nak=n`` makes it refuse its next n address phases; ``sleep=True`` puts
        it to sleep (acknowledging, no reports: a silent part), ``sleep=False`` wakes it."""
        fields: dict[str, Any] = {"reset": True} if reset else {}
        if nak is not None:
            fields["nak"] = int(nak)
        if sleep is not None:
            fields["sleep"] = bool(sleep)
        return self.command("imu", **fields)

    def set_analog(
        self,
        input: str,
        volts: float | None = None,
        *,
        channel: int | None = None,
        offset_V: float = 0.0,
        V_per_turn: float = 0.0,
        present: bool | None = None,
    ) -> dict[str, Any]:
        """Source of an analog input: "adc0".."adc15" (ATmega ADC pins, 0..5 V) or "ads0".."ads3"
        (ADS1115 AIN0..3 on TWI). Either a constant ``volts`` or, with ``channel``,
        offset_V + V_per_turn * (that channel's true turns). Without either it only reports
        (``volts_now`` and conversion counters). ``present`` (an ADS1115 input): False takes the
        ADS1115 off the bus (its address NACKed), True puts it back."""
        if volts is not None and channel is not None:
            raise ValueError("give either volts (constant) or channel (linear in its turns), not both")
        fields: dict[str, Any] = {"input": input}
        if present is not None:
            fields["present"] = bool(present)
        if volts is not None:
            fields["volts"] = float(volts)
        if channel is not None:
            fields.update(channel=_check_channel(channel), offset_V=float(offset_V), V_per_turn=float(V_per_turn))
        return self.command("analog", **fields)

    def set_plant(self, channel: int, kind: str) -> dict[str, float]:
        """Gives a channel another plant kind ("motor_tsa", "finger", "tcs"); the new plant takes
        over the shaft angle (the finger starts untouched, the string untwisted at that angle).
        Returns the new plant's constants."""
        if kind not in PLANT_KINDS:
            raise ValueError(f"plant kind must be one of {', '.join(PLANT_KINDS)}, got {kind!r}")
        reply = self.command("plant", channel=_check_channel(channel), kind=kind)
        self.channel_plants[int(channel)] = kind
        return {k: float(v) for k, v in reply["params"].items()}

    def plant_channel(self, kind: str) -> int:
        """The channel with plant ``kind`` (the first one if several)."""
        for ch in range(CHANNELS):
            if self.channel_plants[ch] == kind:
                return ch
        raise SimulatorError(f"no channel has a {kind!r} plant; start with channel_plants={{...: {kind!r}}}")

    def set_tcs_load(self, grams: float, channel: int | None = None) -> None:
        """Changes the TCS channel's hanging load (50..5000 g), allowed mid-run: the coils formed
        stay, their lengths and the onset and transition follow the new load, and the motor's
        string tension becomes m g. channel None: the TCS channel."""
        ch = self.plant_channel("tcs") if channel is None else _check_channel(channel)
        self.set_params(ch, load_g=_check_load_g(grams))

    def move_to(self, channel: int, turns: float, rev_s: float = 5.0) -> float:
        """Turns a shaft at a forced speed to exactly ``turns`` and holds it there (the step that
        reaches it lands on it); blocks in simulated time until then. Returns the simulated time."""
        if not (math.isfinite(turns) and math.isfinite(rev_s) and rev_s > 0):
            raise ValueError(f"turns must be finite and rev_s > 0, got turns={turns}, rev_s={rev_s}")
        ch = _check_channel(channel)
        now = self.shaft_turns(ch)
        if turns == now:
            self.set_speed(ch, 0.0)
            return self.sim_time_s()
        signed = math.copysign(rev_s, turns - now)
        self.command("speed", channel=ch, rev_s=float(signed), until_turns=float(turns))
        # the harness lands on the target inside the plant step that reaches it
        return self.wait_sim_time(abs(turns - now) / rev_s + 2 * float(self.info.get("plant_step_s", 2e-5)))

    def shaft_turns(self, channel: int) -> float:
        """The true shaft angle of a channel now, in turns."""
        return float(self.command("shaft", channel=_check_channel(channel))["turns"])

    @property
    def truth_channel_fields(self) -> tuple[str, ...]:
        """The names of one channel's values in the truth record, in record order, as the harness
        reports them (its info reply: ``t_s``, then ``ch<c>.<name>`` per channel)."""
        return truth_channel_fields(self.info.get("truth_fields") or [], CHANNELS)

    @property
    def records_truth(self) -> bool:
        """The board keeps its ground-truth record (not started with ``truth=False``)."""
        return self._truth_enabled

    def truth(self) -> dict[str, np.ndarray]:
        """Ground truth sampled at truth_rate_hz: ``t_s`` (n,), and (n, 4) arrays per channel:
        turns, omega_rad_s, contraction_m, force_N, volts, count (true encoder count, int64),
        duty_in1, duty_in2, then the sensed values: angle_deg (finger: true fingertip angle),
        length_mm (TCS: true loaded string length), coils (TCS: coils formed), sensor_V (the
        plant's sensor output, noise-free; arm: the FSR divider voltage), bend_deg and
        direction_deg (arm: the true bend beta and direction alpha, the same in each arm
        column), temp_C, strain_pct, resistance_ohm (SCP: the actuator's); NaN where a plant has
        no such value. Column c is channel c."""
        if not self._truth_enabled:
            raise SimulatorError("this board records no ground truth (started with truth=False)")
        names = self.truth_channel_fields
        records = int(self.command("truth_flush")["records"])
        width = 1 + CHANNELS * len(names)
        data = np.fromfile(self._truth_path, dtype="<f8", count=records * width).reshape(records, width)
        out: dict[str, np.ndarray] = {"t_s": data[:, 0].copy()}
        per = data[:, 1:].reshape(records, CHANNELS, len(names))
        for j, name in enumerate(names):
            col = per[:, :, j].copy()
            out[name] = col.astype(np.int64) if name == "count" else col
        return out

    def run_forever(self, url_file: str | os.PathLike[str] | None = None) -> None:
        """Serves until the harness stops or KeyboardInterrupt (for `tsactl sim`): prints the URL."""
        if url_file is not None:
            Path(url_file).write_text(self.url + "\n")
        print(f"simulated board: UART0 at {self.url}" + (f" and {self.pty_path}" if self.pty_path else ""), flush=True)
        try:
            while self.running:
                time.sleep(0.5)
        except KeyboardInterrupt:
            pass


# ---- scripted runs (tsactl demo, tsactl experiment --sim) ----

#: Rows per wall second a scripted run asks of the host: the speed cap is this times the tick
#: (4 simulated s per wall s at the firmware's 8 ms tick, 8 at 16 ms). Unthrottled the simulator
#: runs 5-9x real time and a Python host on a loaded 2-core machine falls behind the device's rows
#: (underruns); capped so and paced (scripted_board) it keeps up (docs/cli.md, `make demo`).
SCRIPTED_ROWS_PER_WALL_S = 500.0
#: The firmware's default control period (params/default.toml tick_period_us = 8000).
DEFAULT_TICK_PERIOD_S = 0.008
#: The speed cap of a scripted run at the default tick (`tsactl demo --speed`).
SCRIPTED_SPEED = SCRIPTED_ROWS_PER_WALL_S * DEFAULT_TICK_PERIOD_S


def scripted_speed(tick_period_s: float = DEFAULT_TICK_PERIOD_S) -> float:
    """The speed cap of a scripted run at ``tick_period_s``: SCRIPTED_ROWS_PER_WALL_S rows per wall second."""
    return SCRIPTED_ROWS_PER_WALL_S * _check_tick(tick_period_s)


def scripted_host_lead_s(tick_period_s: float = DEFAULT_TICK_PERIOD_S) -> float:
    """The host lead of a scripted run: two STREAM_COUNTS frames' rows of simulated time (20
    ticks, 160 ms at 8 ms). A streaming host sends a frame each time that many slots are free (10
    rows of a turns stream), so the simulator pauses only when the host is late; a lead of one
    5-row frame would pause it before every 10-row frame until the host's keep-alive. The ring's
    255 slots (2 s at 8 ms) hold the lead many times over, so a host that keeps talking but sends
    its rows late still does not underrun."""
    from tsactl.native._tsa_c import lib  # noqa: PLC0415 - cffi, only when a board starts

    return 2 * int(lib.TSA_STREAM_COUNTS_MAX_ROWS) * _check_tick(tick_period_s)


def scripted_board(*, speed: float | None = None, tick_period_s: float = DEFAULT_TICK_PERIOD_S,
                   host_lead_s: float | None = None, **kwargs: Any) -> SimulatedBoard:
    """A SimulatedBoard (not started: use it in ``with``) for a scripted run that streams rows at
    ``tick_period_s``: at most ``speed`` simulated seconds per wall second (default
    ``scripted_speed(tick_period_s)``; 0: as fast as possible), paused while the connected host
    has been silent for ``host_lead_s`` simulated seconds (default
    ``scripted_host_lead_s(tick_period_s)``; 0: never pause), so a host descheduled on a loaded
    machine costs wall time, not underruns. ``kwargs`` go to SimulatedBoard (plants, truth, ...).
    The one place `tsactl demo` and `tsactl experiment --sim` start their board."""
    cap = scripted_speed(tick_period_s) if speed is None else speed
    lead = scripted_host_lead_s(tick_period_s) if host_lead_s is None else host_lead_s
    return SimulatedBoard(speed=cap, host_lead_s=lead, **kwargs)


def pacing_stats(sim: SimulatedBoard) -> dict[str, float]:
    """The simulator's pacing figures now: speed cap, host lead, pauses begun and wall seconds
    spent paused (cumulative since start; subtract two readings for one run)."""
    st = sim.stats()
    return {"speed_cap": float(st["speed_cap"]), "host_lead_s": float(st["host_lead_s"]),
            "host_pauses": int(st["host_pauses"]), "host_paused_wall_s": float(st["host_paused_wall_s"]),
            "sim_s": float(st["sim_s"]), "wall_s": float(st["wall_s"])}


def _check_tick(tick_period_s: float) -> float:
    tick = float(tick_period_s)
    if not (math.isfinite(tick) and 0.001 <= tick <= 0.040):
        raise ValueError(f"tick_period_s must be 0.001..0.040 s (the firmware's tick_period_us range), got {tick_period_s!r}")
    return tick


def _check_channel(channel: int) -> int:
    if not isinstance(channel, (int, np.integer)) or not 0 <= int(channel) < CHANNELS:
        raise ValueError(f"channel must be an integer 0..{CHANNELS - 1}, got {channel!r}")
    return int(channel)


def _check_speed(speed: float | None) -> float:
    if speed is None:
        return 0.0
    x = float(speed)
    if not (math.isfinite(x) and 0.0 <= x <= 1000.0):
        raise ValueError(f"speed cap must be 0..1000 simulated seconds per wall second (0 or None: as fast as possible), got {speed!r}")
    return x


def _check_load_g(grams: float) -> float:
    g = float(grams)
    if not (math.isfinite(g) and 50.0 <= g <= 5000.0):
        raise ValueError(f"TCS load must be 50..5000 g, got {grams!r}")
    return g


def truth_channel_fields(fields: list[str], channels: int = CHANNELS) -> tuple[str, ...]:
    """One channel's field names from the harness's record layout ``fields`` (``t_s``, then
    ``ch<c>.<name>`` for every channel in turn); SimulatorError if the layout is not that."""
    per, rest = divmod(len(fields) - 1, channels)
    names = tuple(f.partition(".")[2] for f in fields[1:1 + per])
    expected = ["t_s", *(f"ch{c}.{n}" for c in range(channels) for n in names)]
    if rest or not per or list(fields) != expected or len(set(names)) != per:
        raise SimulatorError(f"unexpected truth record layout from the harness: {fields}")
    return names


def _param_specs(params: Mapping[Any, Any]) -> list[str]:
    """``--set`` arguments from {"name": v} (all channels) or {channel: {"name": v}}."""
    specs: list[str] = []
    for key, value in params.items():
        if isinstance(value, Mapping):
            ch = _check_channel(key)
            specs += [f"{ch}.{k}={float(v)!r}" for k, v in value.items()]
        else:
            specs.append(f"{key}={float(value)!r}")
    return specs


def _layout_text(plants: Mapping[int, str]) -> str:
    return " ".join(f"{c}={k}" for c, k in sorted(plants.items()))


def main(argv: list[str] | None = None) -> int:
    """``python -m tsactl.simboard.harness ELF``: serve a simulated board until Ctrl-C (manual use; the CLI's
    ``tsactl sim`` is the user-facing command)."""
    import argparse

    parser = argparse.ArgumentParser(prog="python -m tsactl.simboard.harness", description=main.__doc__)
    parser.add_argument("elf", nargs="?", default=None, help=f"firmware ELF (default {DEFAULT_ELF})")
    parser.add_argument("--port", type=int, default=0, help="UART0 TCP port (0: a free one)")
    parser.add_argument("--pty", action="store_true", help="also expose UART0 as a pseudo-terminal")
    parser.add_argument("--eeprom", help="EEPROM image file (loaded at start, saved at exit)")
    parser.add_argument("--vcd", help="VCD trace file")
    parser.add_argument("--url-file", help="write the UART0 URL to this file")
    parser.add_argument("--fast", action="store_true", help="run as fast as possible instead of real time")
    parser.add_argument("--speed", type=float, default=None,
                        help="speed cap in simulated seconds per wall second (default 1: real time; with --fast: none)")
    parser.add_argument(
        "--plant", action="append", default=[], metavar="C=KIND",
        help=f"plant of channel C ({', '.join(PLANT_KINDS)}); repeatable; --rig: {_layout_text(RIG_PLANTS)}",
    )  # fmt: skip
    parser.add_argument("--rig", action="store_true", help=f"the rig's layout: {_layout_text(RIG_PLANTS)}")
    parser.add_argument("--tcs-load-g", type=float, default=None, help="TCS load in grams (50..5000)")
    args = parser.parse_args(argv)
    plants: dict[int, str] = dict(RIG_PLANTS) if args.rig else {}
    for spec in args.plant:
        ch, sep, kind = spec.partition("=")
        if not sep or not ch.isdigit():
            parser.error(f"--plant {spec!r}: expected CHANNEL=KIND, e.g. 3=tcs")
        plants[int(ch)] = kind
    with SimulatedBoard(
        elf=args.elf, eeprom=args.eeprom, vcd=args.vcd, port=args.port, pty=args.pty,
        speed=args.speed if args.speed is not None else (0.0 if args.fast else 1.0), truth=False, channel_plants=plants, tcs_load_g=args.tcs_load_g,
    ) as board:  # fmt: skip
        board.run_forever(url_file=args.url_file)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
