"""`tsactl run` on the simulated board where it must be safe: latched faults, soft limits, the last
row, bad input files, a link that dies mid-stream. One subprocess of the real CLI per command."""

from __future__ import annotations

import json
import os
import re
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from tsactl.runs.logs import read_log
from tsactl.simboard.harness import SimulatedBoard

ROOT = Path(__file__).resolve().parent.parent
ELF = ROOT / "build" / "firmware" / "tsa_firmware.elf"
TSACTL = [sys.executable, "-m", "tsactl"]

pytestmark = pytest.mark.sim


def tsactl(*args: str, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run([*TSACTL, *args], capture_output=True, text=True, timeout=timeout, cwd=ROOT)


def status(url: str) -> dict:
    r = tsactl("status", "--port", url, "--json")
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout)


@pytest.fixture(scope="module")
def sim():
    if not ELF.is_file():
        pytest.fail(f"needs {ELF}: run `make firmware sim`")
    with SimulatedBoard(elf=ELF, truth=False) as board:
        yield board


def test_a_last_row_off_the_tick_grid_is_played(sim, tmp_path):
    csv = tmp_path / "off_grid.csv"
    csv.write_text("time_s,ch1_motor_rev\n0,3\n0.5,0\n")  # 0.5 s is 62.5 ticks of 8 ms
    log = tmp_path / "off_grid_log.csv"
    r = tsactl("run", str(csv), "--port", sim.url, "--log", str(log), "--no-plot", "--json")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["stream"]["rows_sent"] == 64  # ticks 0..63: the last (0.504 s) plays the row of 0.5 s
    assert out["stream"]["final_setpoints"] == {"1": 0.0}
    assert status(sim.url)["status"]["setpoint_turns"][0] == 0.0  # the channel holds 0, not 3
    cols, _ = read_log(log)
    assert cols["ch1_setpoint_rev"].max() == 3.0


def test_a_run_after_an_e_stop_is_refused_until_stop_clear(sim, tmp_path):
    r = tsactl("stop", "--port", sim.url)
    assert r.returncode == 0, r.stderr
    log = tmp_path / "refused.csv"
    r = tsactl("run", "steps:start=0,stop=1,step=1,pause_s=0.2", "--port", sim.url, "--log", str(log), "--no-plot")
    assert r.returncode == 5, r.stderr
    assert "the run refused: latched faults (channel 1: estop)" in r.stderr and "tsactl stop --clear" in r.stderr
    assert not log.exists()  # refused before anything was streamed
    st = status(sim.url)
    assert all("estop" in f for f in st["faults"].values())  # still latched: the run cleared nothing
    assert st["status"]["stream_rows"] == 0
    r = tsactl("stop", "--clear", "--port", sim.url)
    assert r.returncode == 0 and "faults cleared (channel 1: " in r.stdout and "estop" in r.stdout
    r = tsactl("run", "steps:start=0,stop=1,step=1,pause_s=0.2", "--port", sim.url, "--log", str(log), "--no-plot")
    assert r.returncode == 0, r.stderr
    cols, _ = read_log(log)
    # it ran: the step to 1 rev played, driven (effort) and with no fault left
    assert cols["ch1_setpoint_rev"].max() == 1.0 and np.abs(cols["ch1_effort_V"]).max() > 0.1
    assert not np.any(cols["ch1_faults_flags"].astype(int) & 0x20)


def test_a_stall_latched_on_a_channel_refuses_a_run_on_it(sim, tmp_path):
    # a channel whose shaft cannot turn latches STALL; a run on it is refused, one on another channel runs
    params = tmp_path / "stall.toml"
    params.write_text("[channel.2]\nkp_v_per_rev = 3.0\nstall_effort_v = 1.0\nstall_time_ms = 100\n")
    assert tsactl("params", "push", str(params), "--port", sim.url).returncode == 0
    sim.stall(1, True)
    try:
        r = tsactl("run", "steps:start=0,stop=2,step=2,pause_s=0.5", "--channels", "2", "--port", sim.url,
                   "--log", str(tmp_path / "s.csv"), "--no-plot")
        # the stall stops the channel during the run: the run says so (exit 5) and keeps its log
        assert r.returncode == 5, r.stderr
        assert "the run: a latched fault stopped a channel during it (channel 2: stall)" in r.stderr
        assert read_log(tmp_path / "s.csv")[1]["status"] == "faulted"
        assert "stall" in status(sim.url)["faults"]["2"]
        r = tsactl("run", "steps:start=0,stop=1,step=1,pause_s=0.2", "--channels", "2", "--port", sim.url,
                   "--log", str(tmp_path / "s2.csv"), "--no-plot")
        assert r.returncode == 5 and "channel 2: stall" in r.stderr, r.stderr
        r = tsactl("run", "steps:start=0,stop=1,step=1,pause_s=0.2", "--channels", "1", "--port", sim.url,
                   "--log", str(tmp_path / "s3.csv"), "--no-plot")
        assert r.returncode == 0, r.stderr
    finally:
        sim.stall(1, False)
        assert tsactl("stop", "--clear", "--port", sim.url).returncode == 0
        assert tsactl("params", "defaults", "--port", sim.url).returncode == 0
    assert "stall" not in status(sim.url)["faults"]["2"]


def test_an_experiment_after_an_e_stop_is_refused_unless_clear_faults_is_given(sim, tmp_path):
    args = ("experiment", "steps", "--port", sim.url, "--channel", "1", "--start", "0", "--stop", "1", "--step", "1",
            "--pause-s", "0.2", "--no-down", "--quiet", "--allow-underruns")
    assert tsactl("stop", "--port", sim.url).returncode == 0
    try:
        r = tsactl(*args, "--log", str(tmp_path / "refused.csv"))
        assert r.returncode == 5, r.stderr
        assert "the experiment refused: latched faults (channel 1: estop)" in r.stderr
        assert all("estop" in f for f in status(sim.url)["faults"].values())
        r = tsactl(*args, "--clear-faults", "--log", str(tmp_path / "cleared.csv"))
        assert r.returncode == 0, r.stderr
        assert "estop" not in status(sim.url)["faults"]["1"]
    finally:
        assert tsactl("stop", "--clear", "--port", sim.url).returncode == 0
        assert tsactl("params", "defaults", "--port", sim.url).returncode == 0


def test_rows_beyond_the_soft_limits_are_counted_and_strict_refuses_them(sim, tmp_path):
    csv = tmp_path / "far.csv"
    csv.write_text("time_s,ch1_motor_rev,ch2_motor_rev\n0,0,0\n0.2,50,-31\n0.4,10,5\n")  # limits -30..30 rev
    log = tmp_path / "far_log.csv"
    r = tsactl("run", str(csv), "--port", sim.url, "--log", str(log), "--no-plot", "--strict")
    assert r.returncode == 5, r.stderr
    assert "channel 1: 25 of 51 rows clamped to the soft limits: 25 above limit_max_rev 30 (up to 50 rev)" in r.stderr
    assert "channel 2: 25 of 51 rows clamped to the soft limits: 25 below limit_min_rev -30 (down to -31 rev)" in r.stderr
    assert "--strict refuses" in r.stderr and not log.exists()
    assert status(sim.url)["status"]["stream_rows"] == 0
    # without --strict: played, the device clamps, the warning and the sidecar count the rows
    r = tsactl("run", str(csv), "--port", sim.url, "--log", str(log), "--no-plot", "--json")
    assert r.returncode == 0, r.stderr
    assert "warning: channel 1: 25 of 51 rows clamped" in r.stderr
    cols, meta = read_log(log)
    clamps = meta["soft_limit_clamps"]
    assert clamps["1"]["clamped"] == clamps["1"]["above"] == 25 and clamps["1"]["below"] == 0
    assert clamps["2"]["clamped"] == clamps["2"]["below"] == 25 and clamps["2"]["limit_min_rev"] == -30.0
    assert json.loads(r.stdout)["soft_limit_clamps"]["1"]["clamped"] == 25
    assert cols["ch1_setpoint_rev"].max() == 30.0 and cols["ch2_setpoint_rev"].min() == -30.0  # what the device played
    assert meta["sp_clamped_rows_logged"]["1"] > 0  # and its SP_CLAMPED flag agrees
    assert "sp_clamped" in meta["faults_seen"]["1"] and "sp_clamped" in meta["faults_seen"]["2"]
    # a trajectory inside the limits: no warning, zero counts
    inside = tmp_path / "inside.csv"
    inside.write_text("time_s,ch1_motor_rev\n0,0\n0.2,30\n0.4,0\n")
    r = tsactl("run", str(inside), "--port", sim.url, "--log", str(log), "--no-plot", "--strict")
    assert r.returncode == 0 and "warning" not in r.stderr, r.stderr
    _, meta = read_log(log)
    assert meta["soft_limit_clamps"]["1"]["clamped"] == 0 and meta["sp_clamped_rows_logged"]["1"] == 0
    assert "sp_clamped" not in meta["faults_seen"]["1"]


def _start_run(url: str, log: Path, *extra: str) -> subprocess.Popen:
    proc = subprocess.Popen([*TSACTL, "run", "steps:start=1,stop=3,step=1,pause_s=3", "--port", url, "--log", str(log),
                             "--no-plot", "-q", *extra], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and (not log.exists() or len(log.read_text().splitlines()) < 50):
        assert proc.poll() is None, proc.communicate()
        time.sleep(0.05)
    return proc


def _finish(proc: subprocess.Popen, timeout: float = 60) -> tuple[str, str]:
    """The process's output once it exits; a process still running after ``timeout`` is killed (and the test fails)."""
    try:
        return proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.communicate()
        raise


def test_a_board_silenced_mid_run_ends_the_run_with_exit_4(sim, tmp_path):
    log = tmp_path / "silent.csv"
    proc = _start_run(sim.url, log)
    os.kill(sim._proc.pid, signal.SIGSTOP)  # the simulated board stops: no telemetry, no answers
    try:
        t0 = time.monotonic()
        _, err = _finish(proc)
        waited = time.monotonic() - t0
    finally:
        os.kill(sim._proc.pid, signal.SIGCONT)
    assert proc.returncode == 4, err
    assert "the link to the board ended mid-run" in err and "the log keeps the" in err
    assert waited < 10, f"the run took {waited:.1f} s to notice"  # the link's 2 s reply timeout, then the exit
    cols, meta = read_log(log)
    assert cols["time_s"].size >= 49 and meta["status"] == "error" and "LinkTimeout" in meta["error"]


def test_another_host_taking_the_socket_ends_the_run_with_exit_4(sim, tmp_path):
    log = tmp_path / "taken.csv"
    proc = _start_run(sim.url, log)
    host, port = sim.url.removeprefix("socket://").split(":")
    with socket.create_connection((host, int(port))):  # the simulator serves the newest connection
        _, err = _finish(proc)
    assert proc.returncode == 4, err
    assert "the link to the board ended mid-run" in err
    cols, meta = read_log(log)
    assert cols["time_s"].size >= 49 and meta["status"] == "error" and "LinkClosed" in meta["error"]


def test_after_a_host_killed_mid_run_the_next_commands_work(sim, tmp_path):
    proc = _start_run(sim.url, tmp_path / "killed.csv")
    proc.kill()  # SIGKILL: no handler runs, the board is left with a stream and its lease
    proc.communicate(timeout=30)
    st = status(sim.url)
    assert st["hello"]["boot_counter"] == st["status"]["boot_counter"]  # no reset
    log = tmp_path / "after.csv"
    r = tsactl("run", "steps:start=0,stop=1,step=1,pause_s=0.5", "--port", sim.url, "--log", str(log), "--no-plot", "--json")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["status"] == "complete" and out["stream"]["final_setpoints"] == {"1": 0.0}
    assert status(sim.url)["status"]["setpoint_turns"][0] == 0.0


def test_sigterm_mid_run_holds_and_keeps_the_log_like_ctrl_c(sim, tmp_path):
    log = tmp_path / "term.csv"
    proc = _start_run(sim.url, log)
    proc.send_signal(signal.SIGTERM)
    out, err = _finish(proc)
    assert proc.returncode == 143, err
    assert "interrupted: channels hold" in out
    cols, meta = read_log(log)
    assert meta["status"] == "interrupted" and meta["signal"] == "SIGTERM" and cols["time_s"].size >= 49
    st = status(sim.url)["status"]
    assert st["mode"][0] == 0  # holding, not streaming


def test_monitor_table_and_footer_describe_the_same_frame_with_fault_names(sim):
    assert tsactl("stop", "--port", sim.url).returncode == 0
    try:
        r = subprocess.run([*TSACTL, "monitor", "--port", sim.url, "--duration", "1"], capture_output=True, text=True,
                           timeout=120, cwd=ROOT, env={**os.environ, "COLUMNS": "200"})
    finally:
        assert tsactl("stop", "--clear", "--port", sim.url).returncode == 0
    assert r.returncode == 0, r.stderr
    last = r.stdout[r.stdout.rindex("frames since the last update"):]  # the final screen
    rows = [line for line in last.splitlines() if re.match(r"^\W+[1-4] \W", line)]
    assert len(rows) == 4 and all(re.search(r"\bestop\b", row) for row in rows), last
    words = " ".join(last.split())  # the caption wraps at the table's width
    assert "frame of tick" in words and "link errors: none" in words and "faults {" not in words


def test_monitor_of_a_board_that_goes_silent_exits_4(sim):
    proc = subprocess.Popen([*TSACTL, "monitor", "--port", sim.url], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    connections = sim.stats()["uart"]["connections"]
    deadline = time.monotonic() + 60
    while sim.stats()["uart"]["connections"] == connections and time.monotonic() < deadline:
        time.sleep(0.05)
    time.sleep(1.5)  # past the greeting (PING, parameters): monitoring
    os.kill(sim._proc.pid, signal.SIGSTOP)
    try:
        _, err = _finish(proc)
    finally:
        os.kill(sim._proc.pid, signal.SIGCONT)
    assert proc.returncode == 4, err
    assert "stopped answering" in err


def test_a_trajectory_too_long_for_the_boards_tick_is_refused_before_any_effect(tmp_path):
    from fakes.fake_device import QUERIES, FakeDevice

    csv = tmp_path / "long.csv"
    csv.write_text("time_s,ch1_motor_rev\n0,0\n20000,1\n")  # 2,500,001 rows at the 8 ms tick
    with FakeDevice() as dev:
        r = tsactl("run", str(csv), "--port", dev.url, "--no-plot", "--log", str(tmp_path / "l.csv"), timeout=60)
        executed = [name for name, _ in dev.executed]
    assert r.returncode == 7, r.stderr
    assert "20000 s at the 8 ms tick are 2,500,001 rows, more than 2,000,000" in r.stderr
    assert executed and set(executed) <= QUERIES, executed  # only questions reached the board


def test_ctrl_c_flushes_the_ring_and_the_next_run_starts_from_an_empty_one(sim, tmp_path):
    log = tmp_path / "int.csv"
    proc = _start_run(sim.url, log)
    proc.send_signal(signal.SIGINT)
    out, err = _finish(proc)
    assert proc.returncode == 130, err
    st = status(sim.url)["status"]
    assert st["stream_rows"] == 0 and st["mode"][0] == 0  # nothing left to play; holding
    csv = tmp_path / "next.csv"
    csv.write_text("time_s,ch1_motor_rev\n0,-2\n0.3,-2\n")
    log2 = tmp_path / "next_log.csv"
    r = tsactl("run", str(csv), "--port", sim.url, "--log", str(log2), "--no-plot", "--json")
    assert r.returncode == 0, r.stderr
    cols, _ = read_log(log2)
    played = cols["ch1_setpoint_rev"][cols["time_s"] >= 0]
    assert np.all(played[:-1] == -2.0)  # the new rows from the first tick: none of the interrupted run's


def test_an_exception_on_the_host_mid_stream_flushes_the_ring(sim):
    from tsactl.device.board import Board
    from tsactl.runs.trajectory import steps

    class HostFailure(RuntimeError):
        pass

    def progress(done: int, total: int) -> None:
        if done > 600:
            raise HostFailure("the script failed mid-stream")

    with Board.connect(sim.url) as board:
        with pytest.raises(HostFailure):
            board.stream(steps(0, 2, 1, 3.0), progress=progress)
        st = board.status()
    assert st["stream_rows"] == 0 and st["mode"][0] == 0


def test_flush_empties_the_ring_a_dead_host_left(sim, tmp_path):
    import threading

    from tsactl.device.board import Board
    from tsactl.runs.trajectory import steps

    assert tsactl("params", "set", "lease_timeout_ms=0", "--port", sim.url).returncode == 0  # no lease expiry
    try:
        errors: list[BaseException] = []
        board = Board.connect(sim.url, keepalive_s=None)

        def stream() -> None:
            try:
                board.stream(steps(0, 2, 1, 5.0))
            except BaseException as exc:  # noqa: BLE001 - the socket is taken from it below
                errors.append(exc)

        th = threading.Thread(target=stream, daemon=True)
        th.start()
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and (board.stream_first_tick is None or board.tlm.last_tick is None):
            time.sleep(0.01)
        r = tsactl("flush", "--port", sim.url)  # its connection replaces the streaming one
        th.join(timeout=30)
        board.close()
        assert r.returncode == 0, r.stderr
        m = re.search(r"setpoint ring emptied \((\d+) rows were queued, 0 now\)", r.stdout)
        assert m and int(m.group(1)) > 0, r.stdout
        assert errors  # the streaming host lost its link
        assert status(sim.url)["status"]["stream_rows"] == 0
    finally:
        assert tsactl("params", "defaults", "--port", sim.url).returncode == 0


def _interrupt_run(url: str, csv: Path, log: Path, rows: int) -> tuple[str, str]:
    """`tsactl run CSV` until its log holds ``rows`` rows, then Ctrl-C (SIGINT): exit 130."""
    env = {**os.environ, "TSACTL_PORT": url}
    proc = subprocess.Popen([*TSACTL, "run", str(csv), "--interpolate", "linear", "--log", str(log), "--no-plot", "-q"],
                            cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and (not log.exists() or len(log.read_text().splitlines()) < rows):
        assert proc.poll() is None, proc.communicate()
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    out, err = _finish(proc)
    assert proc.returncode == 130, err
    assert "interrupted: channels hold" in out
    return out, err


def test_ctrl_c_holds_a_voltage_or_bending_run_where_it_is(tmp_path):
    """Ctrl-C in a run of the voltage space stops the motor where it is (it does not drive on at
    the last volts sent ahead of the stop), and in the arm's bending space the motors hold where
    they are (they do not move on to a row sent ahead of the stop): with the lease off, nothing
    else would stop them."""
    with SimulatedBoard(elf=ELF, truth=False) as board:
        env = {**os.environ, "TSACTL_PORT": board.url}

        def call(*args: str) -> None:
            r = subprocess.run([*TSACTL, *args], capture_output=True, text=True, timeout=60, cwd=ROOT, env=env)
            assert r.returncode == 0, r.stderr

        def turns(key: str) -> np.ndarray:
            return np.asarray(status(board.url)["status"][key])

        call("params", "set", "lease_timeout_ms=0")
        call("params", "set", "--channel", "4", "setpoint_space=6")
        volts = tmp_path / "volts.csv"
        volts.write_text("time_s,ch4_volts\n0,3.0\n20,3.0\n")  # 3 V: ~1.6 rev/s at the default plant
        _interrupt_run(board.url, volts, tmp_path / "volts_log.csv", 100)
        stopped = turns("measured_turns")[3]
        board.wait_sim_time(1.0)
        assert abs(turns("measured_turns")[3] - stopped) < 0.05, "the motor drove on after Ctrl-C"
        assert abs(turns("setpoint_turns")[3] - stopped) < 0.05  # it holds where it was stopped

        for ch in ("1", "2", "3"):
            call("params", "set", "--channel", ch, "setpoint_space=5")
        bend = tmp_path / "bend.csv"
        bend.write_text("time_s,bend_deg,direction_deg\n0,0,90\n20,55,90\n")  # TSA 1 (at 90 deg) twists
        _interrupt_run(board.url, bend, tmp_path / "bend_log.csv", 250)
        held, at_stop = turns("setpoint_turns")[:3], turns("measured_turns")[:3]
        board.wait_sim_time(1.0)
        assert held[0] > 1.0  # the arm was bending
        np.testing.assert_allclose(turns("setpoint_turns")[:3], held)  # no row after the stop
        np.testing.assert_allclose(held, at_stop, atol=0.05)  # held where the motors were
        np.testing.assert_allclose(turns("measured_turns")[:3], at_stop, atol=0.05)
