"""The simulated board itself, exercised with its own test firmware (host/sim/testfw/harness_fw.c).

References are independent of the harness: the ATmega2560 datasheet's fast-PWM duty, a scipy
integration of (2.35) written here, the firmware's own quadrature decoding, and byte-exact UART
echoes."""

from __future__ import annotations

import json
import math
import os
import signal
import struct
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from tsactl.simboard.harness import SimulatedBoard, SimulatorError, find_harness, selftest_elf

pytestmark = pytest.mark.sim
TWO_PI = 2 * math.pi


@pytest.fixture(scope="module")
def fw() -> Path:
    elf = selftest_elf()
    if not elf.is_file():
        pytest.fail(f"{elf} missing: run `make sim`")
    return elf


def read_exact(port, n: int) -> bytes:
    data = port.read(n)
    assert len(data) == n, f"expected {n} bytes from UART0, got {data!r}"
    return data


def booted(board: SimulatedBoard):
    """A serial port on UART0 with the firmware freshly reset (its banner consumed)."""
    port = board.open_serial(timeout=10)
    # The start-up banner may or may not have reached us (we connected while it was sent):
    # let it go by and discard it, then reset for a banner we see whole.
    board.wait_sim_time(0.01)
    port.reset_input_buffer()
    board.reset()
    assert read_exact(port, 2)[:1] == b"Z"
    return port


def counts(port) -> tuple[list[int], int]:
    port.write(b"C")
    reply = read_exact(port, 21)
    assert reply[:1] == b"c"
    *c, invalid = struct.unpack("<4iI", reply[1:])
    return list(c), invalid


def test_uart_echo_is_byte_exact(fw: Path) -> None:
    rng = np.random.default_rng(1)
    payload = rng.integers(0, 256, 200, dtype=np.uint8).tobytes()
    with SimulatedBoard(elf=fw) as board:
        port = booted(board)
        port.write(b"".join(b"E" + bytes([b]) for b in payload))
        assert read_exact(port, len(payload)) == payload


def test_uart_flow_control_holds_bytes_while_firmware_is_not_reading(fw: Path) -> None:
    # The firmware stops reading for 30 ms while 600 bytes (52 ms at 115200 baud) arrive: far more
    # than simavr's 64-byte FIFO. Honouring XOFF, the harness must hold them and lose none.
    payload = bytes(range(256)) + bytes(range(44))
    with SimulatedBoard(elf=fw) as board:
        port = booted(board)
        port.write(b"D\x1e" + b"".join(b"E" + bytes([b]) for b in payload))
        assert read_exact(port, 1) == b"d"
        assert read_exact(port, len(payload)) == payload
        stats = board.stats()["uart"]
        assert stats["to_avr"] >= 2 + 2 * len(payload)


def fast_pwm_duty(byte: int) -> float:
    """harness_fw: OCR = byte*800//255 - 1 with TOP = ICR = 799; the datasheet's fast PWM output is
    high for OCR+1 of TOP+1 counts, and always high when OCR >= TOP."""
    if byte == 0:
        return 0.0
    ocr = byte * 800 // 255 - 1
    return 1.0 if ocr >= 799 else (ocr + 1) / 800


@pytest.mark.parametrize("channel", range(4))
def test_bridge_voltage_from_timer_registers(fw: Path, channel: int) -> None:
    with SimulatedBoard(elf=fw) as board:
        port = booted(board)
        for in1, in2 in [(200, 0), (0, 77), (255, 0)]:
            port.write(bytes([ord("P"), channel, in1, in2]))
            assert read_exact(port, 1) == b"p"
            t0 = board.sim_time_s()
            board.wait_sim_time(0.005)
            truth = board.truth()
            sel = truth["t_s"] > t0 + 0.001
            assert sel.sum() >= 3
            expected = (fast_pwm_duty(in1) - fast_pwm_duty(in2)) * 12.0
            np.testing.assert_allclose(truth["volts"][sel, channel], expected, atol=1e-9)
            np.testing.assert_allclose(truth["duty_in1"][sel, channel], fast_pwm_duty(in1), atol=1e-12)
            others = [c for c in range(4) if c != channel]
            assert np.all(truth["volts"][sel][:, others] == 0.0)


def test_port_pins_drive_and_brake(fw: Path) -> None:
    with SimulatedBoard(elf=fw, supply_V=9.0) as board:
        port = booted(board)
        expected = {1: 9.0, 2: -9.0, 3: 0.0, 0: 0.0}  # IN1 high, IN2 high, both high (brake), both low
        for value, volts in expected.items():
            port.write(bytes([ord("O"), 1, value]))
            assert read_exact(port, 1) == b"o"
            t0 = board.sim_time_s()
            board.wait_sim_time(0.003)
            truth = board.truth()
            sel = truth["t_s"] > t0 + 0.0005
            assert sel.sum() >= 2
            np.testing.assert_allclose(truth["volts"][sel, 1], volts, atol=1e-12)
            both = (value == 3) * 1.0
            if value in (0, 3):
                assert np.all(truth["duty_in1"][sel, 1] == both) and np.all(truth["duty_in2"][sel, 1] == both)


def reference_2_35(p: dict[str, float], volts: float, theta0: float, omega0: float, t: np.ndarray) -> np.ndarray:
    """(2.35) with a constant radius, integrated by scipy: J0 theta'' = Km V - nu theta' - h Fz,
    h = r0^2 theta / sqrt(L0^2 - r0^2 theta^2), Fz = preload + a (L0 - sqrt(L0^2 - r0^2 theta^2))."""
    J, nu, km = p["inertia_kgm2"], p["damping_Nms"], p["torque_per_volt_NmV"]
    L0, r0, f0, a = p["L0_m"], p["r0_m"], p["preload_N"], p["stiffness_N_per_m"]

    def f(_t: float, x: np.ndarray) -> list[float]:
        length = math.sqrt(L0**2 - (r0 * x[0]) ** 2)
        h = r0**2 * x[0] / length
        fz = f0 + a * (L0 - length)
        return [x[1], (km * volts - nu * x[1] - h * fz) / J]

    sol = solve_ivp(f, (t[0], t[-1]), [theta0, omega0], t_eval=t, rtol=1e-10, atol=1e-12, method="DOP853")
    return sol.y[0]


def test_plant_follows_2_35_and_reaches_measured_speed(fw: Path) -> None:
    # Supply 3.6 V at 100 % duty: the dissertation's 3.6 V step, which measured a steady 1.90 rev/s.
    with SimulatedBoard(elf=fw, supply_V=3.6) as board:
        port = booted(board)
        params = board.plant_params(2)
        port.write(bytes([ord("P"), 2, 255, 0]))
        assert read_exact(port, 1) == b"p"
        board.wait_sim_time(1.5)
        truth = board.truth()
    on = truth["volts"][:, 2] > 3.5
    start = int(np.argmax(on))  # first record with the drive on (state at the start of that step)
    t = truth["t_s"][start:]
    ref = reference_2_35(params, 3.6, TWO_PI * truth["turns"][start, 2], truth["omega_rad_s"][start, 2], t)
    err_turns = np.abs(truth["turns"][start:, 2] - ref / TWO_PI)
    assert err_turns.max() < 2e-3, f"plant departs from (2.35) by {err_turns.max():.2e} rev"
    steady = truth["omega_rad_s"][start:, 2][t > t[0] + 0.8].mean() / TWO_PI
    # 1.90 rev/s is the unloaded design point; the string load at ~2 rev slows it by well under 1 %.
    assert steady == pytest.approx(1.90, rel=0.01)
    # the contraction reported is the kinematics (2.4) of the true angle
    theta = TWO_PI * truth["turns"][:, 2]
    np.testing.assert_allclose(
        truth["contraction_m"][:, 2], params["L0_m"] - np.sqrt(params["L0_m"] ** 2 - (params["r0_m"] * theta) ** 2),
        atol=2e-7,
    )
    # the encoder count is the floor of the angle in counts
    np.testing.assert_array_equal(truth["count"][:, 2], np.floor(truth["turns"][:, 2] * params["cpr"]).astype(np.int64))


def test_encoder_no_lost_counts_at_10k_edges_per_second_on_all_channels(fw: Path) -> None:
    with SimulatedBoard(elf=fw) as board:
        port = booted(board)
        rate_rev_s = 10_000 / 2500  # 10,000 edges/s at 2500 counts per revolution
        for ch, sign in enumerate([1, -1, 1, -1]):
            board.set_speed(ch, sign * rate_rev_s * (1 + 0.013 * ch))
        board.wait_sim_time(0.3)
        for ch in range(4):
            board.set_speed(ch, 0.0)
        board.wait_sim_time(0.002)
        fw_counts, invalid = counts(port)
        stats = board.stats()
    assert invalid == 0, "the firmware saw a two-state jump"
    assert fw_counts == stats["counts"]
    for ch in range(4):
        assert abs(stats["counts"][ch]) > 2900
        assert stats["edges"][ch] == abs(stats["counts"][ch])
        # edges evenly spaced at the plant's speed (16e6 / 10,400 cycles at the fastest), no bursts
        assert stats["min_edge_gap_cycles"][ch] > 0.95 * 16e6 / (10_000 * (1 + 0.013 * ch))


def test_encoder_reverses_and_counts_back(fw: Path) -> None:
    with SimulatedBoard(elf=fw) as board:
        port = booted(board)
        board.set_speed(0, 3.0)
        board.wait_sim_time(0.1)
        board.set_speed(0, -3.0)
        board.wait_sim_time(0.15)
        board.set_speed(0, 0.0)
        board.wait_sim_time(0.001)
        fw_counts, invalid = counts(port)
        stats = board.stats()
        truth = board.truth()
    assert invalid == 0
    assert fw_counts[0] == stats["counts"][0] == truth["count"][-1, 0]
    assert fw_counts[0] < -100  # net backwards: 0.3 rev forward, 0.45 back (plus command slop)
    assert stats["edges"][0] > abs(fw_counts[0]) + 1000


def test_vcd_trace_shows_one_gray_step_at_a_time(fw: Path, tmp_path: Path) -> None:
    vcd = tmp_path / "trace.vcd"
    edges_per_s = 40_000
    with SimulatedBoard(elf=fw, vcd=vcd) as board:
        booted(board)
        board.set_speed(0, edges_per_s / 2500)
        board.wait_sim_time(0.02)
    text = vcd.read_text()
    ids = {}
    for line in text.splitlines():
        parts = line.split()
        if len(parts) >= 5 and parts[0] == "$var" and parts[4] in ("enc0_A", "enc0_B"):
            ids[parts[3]] = parts[4]
    assert set(ids.values()) == {"enc0_A", "enc0_B"}
    changes: dict[int, list[str]] = {}
    now = 0
    for line in text.splitlines():
        if line.startswith("#"):
            now = int(line[1:])
        elif line and line[0] in "01" and line[1:] in ids:
            changes.setdefault(now, []).append(ids[line[1:]])
    changes.pop(0, None)  # the initial values of every signal
    times = np.array(sorted(changes))
    assert all(len(v) == 1 for v in changes.values()), "two encoder lines changed at one instant"
    steady = np.diff(times[10:])  # VCD time unit: the header says; spacing must be uniform
    assert steady.size > 500
    assert steady.max() - steady.min() <= 0.1 * steady.mean() + 2


def test_stall_locks_the_shaft(fw: Path) -> None:
    with SimulatedBoard(elf=fw) as board:
        port = booted(board)
        board.stall(3, True)
        port.write(bytes([ord("P"), 3, 255, 0]))
        assert read_exact(port, 1) == b"p"
        board.wait_sim_time(0.2)
        truth = board.truth()
        assert np.all(truth["turns"][:, 3] == 0.0) and truth["volts"][-1, 3] == pytest.approx(12.0)
        board.stall(3, False)
        board.wait_sim_time(0.2)
        assert board.truth()["turns"][-1, 3] > 0.5


def test_reset_keeps_time_running_and_restarts_firmware(fw: Path) -> None:
    with SimulatedBoard(elf=fw) as board:
        port = booted(board)
        board.set_speed(1, 0.1003)  # leave the encoder in a state other than (A, B) = (0, 0)
        board.wait_sim_time(0.05)
        while board.stats()["counts"][1] % 4 == 0:
            board.wait_sim_time(0.001)
        board.set_speed(1, 0.0)
        before = board.stats()["counts"][1]
        assert before % 4 != 0
        t0 = board.sim_time_s()
        board.reset()
        assert read_exact(port, 2) == b"Z\x00"
        assert board.sim_time_s() >= t0
        assert board.stats()["resets"] >= 2
        # The lines keep their level through the reset: the restarted firmware counts from there.
        board.set_speed(1, -0.5)
        board.wait_sim_time(0.05)
        board.set_speed(1, 0.0)
        board.wait_sim_time(0.001)
        fw_counts, invalid = counts(port)
        assert invalid == 0
        assert fw_counts[1] == board.stats()["counts"][1] - before


def test_eeprom_image_persists_across_runs(fw: Path, tmp_path: Path) -> None:
    image = tmp_path / "eeprom.bin"
    with SimulatedBoard(elf=fw, eeprom=image) as board:
        port = booted(board)
        port.write(b"w\x05\xa7")
        assert read_exact(port, 1) == b"k"
    assert image.read_bytes()[5] == 0xA7 and len(image.read_bytes()) == 4096
    with SimulatedBoard(elf=fw, eeprom=image) as board:
        port = booted(board)
        port.write(b"R\x05R\x06")
        assert read_exact(port, 2) == b"\xa7\xff"


def test_watchdog_reset_is_reported(fw: Path) -> None:
    with SimulatedBoard(elf=fw) as board:
        port = booted(board)
        port.write(b"W")
        banner = read_exact(port, 2)
        assert banner[:1] == b"Z" and banner[1] & 0x08, "MCUSR.WDRF set after a watchdog reset"
        assert board.stats()["watchdog_resets"] == 1


@pytest.mark.parametrize("command, state", [(b"X", "crashed"), (b"S", "done")])
def test_dead_cpu_does_not_hang_the_host(fw: Path, command: bytes, state: str) -> None:
    with SimulatedBoard(elf=fw) as board:
        port = booted(board)
        port.write(command)
        t = board.wait_sim_time(0.05)
        assert board.wait_sim_time(0.05) >= t + 0.05  # time and plants keep going
        assert board.stats()["cpu_state"] == state
        assert any(e.get("state") == state for e in board.events)
        board.set_crash_policy("reset")  # the board restarts a dead CPU after 16 ms
        assert read_exact(port, 2)[:1] == b"Z"


def test_control_errors_name_the_problem(fw: Path) -> None:
    with SimulatedBoard(elf=fw) as board:
        with pytest.raises(SimulatorError, match="damping_Nms"):
            board.set_params(0, no_such_constant=1.0)
        with pytest.raises(SimulatorError, match=r"r0_m must be in"):
            board.set_params(1, r0_m=-1.0)
        with pytest.raises(ValueError, match="channel must be"):
            board.stall(7, True)
        board.set_load(2, preload_N=10.0, stiffness_N_per_m=500.0)
        p = board.plant_params(2)
        assert p["preload_N"] == 10.0 and p["stiffness_N_per_m"] == 500.0
        assert board.plant_params(1)["preload_N"] == pytest.approx(4.57)


def test_harness_exits_when_its_stdin_closes(fw: Path) -> None:
    proc = subprocess.Popen(
        [str(find_harness()), "--elf", str(fw)], stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL
    )
    assert proc.stdout is not None and proc.stdin is not None
    ready = json.loads(proc.stdout.readline())
    assert ready["url"].startswith("socket://127.0.0.1:")
    proc.stdin.close()
    assert proc.wait(timeout=10) == 0


def test_context_exit_leaves_no_process(fw: Path) -> None:
    board = SimulatedBoard(elf=fw)
    with board:
        proc = board._proc
        assert proc is not None and proc.poll() is None
    assert proc.poll() is not None


def test_harness_exits_cleanly_when_its_parent_dies(fw: Path, tmp_path: Path) -> None:
    # A parent process starts the board and is killed with SIGKILL: no chance to clean up. The
    # harness must notice (PR_SET_PDEATHSIG / stdin EOF), exit, and still save the EEPROM image.
    image = tmp_path / "ee.bin"
    pid_file = tmp_path / "harness.pid"
    script = (
        "import sys, time\n"
        "from tsactl.simboard.harness import SimulatedBoard\n"
        f"b = SimulatedBoard(elf={str(fw)!r}, eeprom={str(image)!r}).start()\n"
        f"open({str(pid_file)!r}, 'w').write(str(b._proc.pid))\n"
        "time.sleep(60)\n"
    )
    parent = subprocess.Popen([sys.executable, "-c", script])
    try:
        for _ in range(200):
            if pid_file.is_file() and pid_file.read_text():
                break
            time.sleep(0.05)
        harness_pid = int(pid_file.read_text())
        os.kill(parent.pid, signal.SIGKILL)
        parent.wait(timeout=10)
        for _ in range(200):
            if not Path(f"/proc/{harness_pid}").exists() or "Z" in _proc_state(harness_pid):
                break
            time.sleep(0.05)
        assert not Path(f"/proc/{harness_pid}").exists() or "Z" in _proc_state(harness_pid), "harness outlived its parent"
        assert image.is_file() and len(image.read_bytes()) == 4096
    finally:
        if parent.poll() is None:
            parent.kill()


def _proc_state(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/stat").read_text().split()[2]
    except OSError:
        return "gone"


def test_pty_url_file_and_truth_csv(fw: Path, tmp_path: Path) -> None:
    import serial

    url_file = tmp_path / "url"
    csv = tmp_path / "truth.csv"
    proc = subprocess.Popen(
        [str(find_harness()), "--elf", str(fw), "--pty", "--url-file", str(url_file), "--truth-csv", str(csv),
         "--truth-rate", "500"],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True,
    )
    assert proc.stdin is not None and proc.stdout is not None
    def ctl(ident: int, **cmd: object) -> dict:
        proc.stdin.write(json.dumps({"id": ident, **cmd}) + "\n")
        proc.stdin.flush()
        while True:
            reply = json.loads(proc.stdout.readline())
            if reply.get("id") == ident:
                return reply

    try:
        ready = json.loads(proc.stdout.readline())
        assert url_file.read_text().strip() == ready["url"]
        with serial.Serial(ready["pty"], timeout=10) as port:  # a plain serial device path
            # the start-up banner may sit in the pty or have been flushed by opening it: drop it
            ctl(1, cmd="wait", sim_s=0.01)
            port.reset_input_buffer()
            ctl(2, cmd="reset")
            assert port.read(2) == b"Z\x00"
            port.write(b"Eq")
            assert port.read(1) == b"q"
        assert ctl(3, cmd="wait", sim_s=0.05)["sim_s"] > 0.06
        ctl(4, cmd="quit")
        assert proc.wait(timeout=20) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
    lines = csv.read_text().splitlines()
    header = lines[0].split(",")
    expected = ("turns", "omega_rad_s", "contraction_m", "force_N", "volts", "count", "duty_in1", "duty_in2", "current_A",
                "g2_awake", "angle_deg", "length_mm", "coils", "sensor_V", "bend_deg", "direction_deg", "temp_C",
                "strain_pct", "resistance_ohm")  # docs/simulator.md
    assert header[0] == "t_s" and len(header) == 1 + 4 * len(expected)
    assert header[1 : 1 + len(expected)] == [f"ch0.{name}" for name in expected]
    t = np.array([float(r.split(",")[0]) for r in lines[1:]])
    assert t.size > 20
    np.testing.assert_allclose(np.diff(t), 1 / 500, atol=2e-5)


def test_variable_radius_contraction_matches_2_4_with_2_5(fw: Path) -> None:
    with SimulatedBoard(elf=fw, params={2: {"variable_radius": 1}}) as board:
        booted(board)
        board.set_speed(2, 10.0)
        board.wait_sim_time(1.2)
        board.set_speed(2, 0.0)
        p = board.plant_params(2)
        truth = board.truth()
    theta = TWO_PI * truth["turns"][:, 2]
    assert theta.max() > TWO_PI * 10
    L0, r0 = p["L0_m"], p["r0_m"]
    # (2.4) with r from (2.5): L = sqrt(L0^2 - theta^2 r0^2 L0 / L), the largest root of
    # L^3 - L0^2 L + theta^2 r0^2 L0 = 0, solved here by numpy for each sample
    expected = np.array([L0 - max(np.roots([1.0, 0.0, -L0**2, (th * r0) ** 2 * L0]).real) for th in theta[::50]])
    np.testing.assert_allclose(truth["contraction_m"][::50, 2], expected, atol=2e-6)


def test_coast_uses_the_coast_damping_and_brake_the_full_damping(fw: Path) -> None:
    # Spin channel 0 up at 12 V, then release the bridge: both inputs low (coast) decays with
    # J0 / coast_damping_Nms, both high (brake) with J0 / damping_Nms (string load negligible).
    with SimulatedBoard(elf=fw, params={0: {"coast_damping_Nms": 0.004}}) as board:
        port = booted(board)
        p = board.plant_params(0)
        taus = {}
        for value, name in [(0, "coast"), (3, "brake")]:
            port.write(bytes([ord("P"), 0, 255, 0]))
            assert read_exact(port, 1) == b"p"
            board.wait_sim_time(0.3)
            port.write(bytes([ord("O"), 0, value]))
            assert read_exact(port, 1) == b"o"
            board.wait_sim_time(0.05)
            truth = board.truth()
            # The release instant from the bridge record, not from the host's clock: the
            # simulator runs on while the host reads the reply.
            d1, d2 = truth["duty_in1"][:, 0], truth["duty_in2"][:, 0]
            last_driven = np.flatnonzero((d1 > 0.9) & (d2 < 0.1))[-1]
            released = (d1 > 0.9) & (d2 > 0.9) if value == 3 else (d1 < 0.1) & (d2 < 0.1)
            released[: last_driven + 1] = False
            t0 = truth["t_s"][np.flatnonzero(released)[0]]
            sel = (truth["t_s"] > t0 + 0.002) & (truth["t_s"] < t0 + 0.04)
            w = truth["omega_rad_s"][sel, 0]
            assert w.size > 20 and np.all(w > 0)
            slope = np.polyfit(truth["t_s"][sel], np.log(w), 1)[0]
            taus[name] = -1 / slope
    assert taus["coast"] == pytest.approx(p["inertia_kgm2"] / 0.004, rel=0.05)
    assert taus["brake"] == pytest.approx(p["inertia_kgm2"] / p["damping_Nms"], rel=0.05)


def test_full_twist_is_a_hard_stop(fw: Path) -> None:
    # A thick, unloaded string reaches the kinematic limit theta r0 < L0 within a few turns: the
    # shaft stops at theta_limit_fraction of it instead of leaving the model's domain.
    with SimulatedBoard(elf=fw, params={1: {"r0_m": 0.01, "preload_N": 0.0, "stiffness_N_per_m": 0.0}}) as board:
        port = booted(board)
        p = board.plant_params(1)
        port.write(bytes([ord("P"), 1, 255, 0]))
        assert read_exact(port, 1) == b"p"
        board.wait_sim_time(1.5)
        truth = board.truth()
    limit_turns = p["theta_limit_fraction"] * p["L0_m"] / p["r0_m"] / TWO_PI
    assert truth["turns"][:, 1].max() <= limit_turns + 1e-9
    assert truth["turns"][-1, 1] == pytest.approx(limit_turns, rel=1e-3)
    assert truth["omega_rad_s"][-1, 1] == 0.0
    assert np.all(np.isfinite(truth["force_N"][:, 1]))


def test_inverted_encoder_counts_the_other_way(fw: Path) -> None:
    with SimulatedBoard(elf=fw, params={2: {"invert": 1, "cpr": 1000}}) as board:
        port = booted(board)
        board.set_speed(2, 1.0)
        board.wait_sim_time(0.2)
        board.set_speed(2, 0.0)
        board.wait_sim_time(0.001)
        fw_counts, invalid = counts(port)
        truth = board.truth()
    assert invalid == 0
    assert truth["count"][-1, 2] == np.floor(truth["turns"][-1, 2] * 1000) > 150
    assert fw_counts[2] == -truth["count"][-1, 2]


def test_a_new_connection_replaces_the_old_one(fw: Path) -> None:
    with SimulatedBoard(elf=fw) as board:
        first = booted(board)
        second = board.open_serial(timeout=10)
        board.wait_sim_time(0.001)
        second.write(b"E7")
        assert read_exact(second, 1) == b"7"
        import serial

        with pytest.raises(serial.SerialException, match="disconnected"):
            first.read(1)  # the board closed the old connection
        assert board.stats()["uart"]["connections"] == 2


def test_control_channel_rejects_bad_lines_with_reasons(fw: Path) -> None:
    proc = subprocess.Popen(
        [str(find_harness()), "--elf", str(fw)], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL, text=True,
    )
    assert proc.stdin is not None and proc.stdout is not None
    try:
        json.loads(proc.stdout.readline())
        proc.stdin.write('not json\n{"id":7,"cmd":"fly"}\n{"id":8,"cmd":"stall","channel":9,"on":true}\n'
                         '{"id":9,"cmd":"wait"}\n')
        proc.stdin.flush()
        replies = [json.loads(proc.stdout.readline()) for _ in range(4)]
    finally:
        proc.stdin.close()
        proc.wait(timeout=10)
    assert not any(r["ok"] for r in replies)
    assert "JSON object" in replies[0]["error"]
    assert replies[1]["id"] == 7 and "allowed: ping" in replies[1]["error"]
    assert replies[2]["id"] == 8 and "integer 0..3" in replies[2]["error"]
    assert replies[3]["id"] == 9 and "sim_s" in replies[3]["error"]


def test_board_without_ground_truth_says_so(fw: Path) -> None:
    with SimulatedBoard(elf=fw, truth=False) as board:
        board.wait_sim_time(0.01)
        with pytest.raises(SimulatorError, match="truth=False"):
            board.truth()
