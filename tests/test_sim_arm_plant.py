"""The arm plant (channels 0-2 = TSAs 1-3 bending one silicone arm) against independent
references: the FSR-404 divider against a numpy re-implementation of the FSR 400 series'
typical force-resistance curve (0.2 N 30 kOhm, 1 N 6 kOhm, 10 N 1 kOhm, 100 N 250 Ohm, log-log
between, open below 0.2 N) with the ATmega's ADC transfer; the bend against the shared forward
model (2.30)-(2.33) through tsactl.models (close at rest, not in transients, and measurably off
by the hysteresis and the stiffening the model leaves out); the step response of a P loop (the
harness firmware's 'K'/'G' at an 8 ms period) measured from the ground truth; the motor
constants against the seed's 3.6 V step (1.90 rev/s); the 97.4 deg bending limit."""

from __future__ import annotations

import math
import struct

import numpy as np
import pytest

from tsactl import models
from tsactl.native.rig import RIG
from tsactl.simboard.harness import ARM_PLANTS, SimulatedBoard, SimulatorError, selftest_elf

pytestmark = pytest.mark.sim

# the rig's divider and curve (tsa/rig.h; tests/test_rig.py checks them against the datasheet)
FSR_FORCE_N = np.array(RIG.fsr_curve_n)
FSR_OHM = np.array(RIG.fsr_curve_ohm)
FSR_RM_OHM = RIG.fsr_rm_ohm
VREF = 5.0
KP_MV_PER_REV = 3600  # the Kp this plant's motor constants are chosen for (docs/simulator.md)


def fsr_ohm(force_n: np.ndarray) -> np.ndarray:
    f = np.asarray(force_n, dtype=float)
    logf, logr = np.log(FSR_FORCE_N), np.log(FSR_OHM)
    slope_hi = (logr[-1] - logr[-2]) / (logf[-1] - logf[-2])
    lf = np.log(np.maximum(f, FSR_FORCE_N[0]))
    r = np.exp(np.where(lf > logf[-1], logr[-1] + slope_hi * (lf - logf[-1]), np.interp(lf, logf, logr)))
    return np.where(f >= FSR_FORCE_N[0], r, 1e7)


def fsr_volts(force_n: np.ndarray) -> np.ndarray:
    return VREF * FSR_RM_OHM / (FSR_RM_OHM + fsr_ohm(force_n))


def open_board(**kwargs):
    elf = selftest_elf()
    if not elf.is_file():
        pytest.fail(f"{elf} missing: run `make sim`")
    board = SimulatedBoard(elf=elf, channel_plants=ARM_PLANTS, **kwargs).start()
    port = board.open_serial(timeout=10)
    board.wait_sim_time(0.01)
    port.reset_input_buffer()
    board.reset()
    assert port.read(2)[:1] == b"Z"
    board.port_ = port
    return board


@pytest.fixture()
def board():
    b = open_board()
    yield b
    b.close()


def adc(board, pin: int) -> int:
    board.port_.write(bytes([ord("A"), pin]))
    reply = board.port_.read(3)
    assert reply[:1] == b"a", reply
    return struct.unpack("<H", reply[1:])[0]


def hold(board, targets: dict[int, float], rev_s: float, settle_s: float) -> None:
    for ch, turns in targets.items():
        board.move_to(ch, turns, rev_s=rev_s)
    board.wait_sim_time(settle_s)


def model_bend(turns: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Forward model (2.30)-(2.33) in degrees: (beta, alpha)."""
    alpha, _, beta = models.three_tsa_forward(turns)
    return np.degrees(beta), np.degrees(alpha)


def settling(t: np.ndarray, y: np.ndarray, t0: float, t1: float) -> tuple[float, float, float]:
    """5 % settling time, overshoot and the following undershoot (fractions of the step)."""
    m = (t >= t0) & (t < t1)
    tt, yy = t[m] - t0, y[m]
    e = (yy - yy[-1]) / (yy[-1] - yy[0])
    out = np.nonzero(np.abs(e) > 0.05)[0]
    ts = float(tt[out[-1] + 1]) if len(out) else 0.0
    k = int(np.argmax(e))
    return ts, float(e.max()), float(-e[k:].min())


def test_fsr_dividers_follow_the_fsr_400_curve(board) -> None:
    hold(board, {0: 14.0, 2: 8.0}, rev_s=4.0, settle_s=1.0)
    truth = board.truth()
    forces = truth["force_N"][-1, :3]
    assert forces[1] == 0.0 and 10.0 < forces[0] < 16.0 and 6.0 < forces[2] < 9.0
    for ch in range(3):  # FSR of TSA ch+1 on ADC(ch+1), AVCC reference, ADC = V 1024 / 5
        expected = math.floor(float(fsr_volts(forces[ch])) * 1024 / VREF)
        assert abs(adc(board, ch + 1) - expected) <= 1
    # the noise-free sensor voltage over the whole run: 0 N (open), the actuation step, 1 N, 10 N
    f, v = truth["force_N"][:, :3].ravel(), truth["sensor_V"][:, :3].ravel()
    assert f.min() == 0.0 and f.max() > 10.0 and np.any((f > 0.2) & (f < 1.0))
    assert np.allclose(v, fsr_volts(f), rtol=1e-9, atol=1e-12)


def test_rest_agrees_with_the_forward_model_transients_do_not() -> None:
    """Random setpoints on TSAs 1 and 3 (ch. 2.5.2: [3, 18] turns, pre-twist 3)."""
    rng = np.random.default_rng(7)
    board = open_board()
    try:
        hold(board, {0: 3.0, 2: 3.0}, rev_s=4.0, settle_s=0.5)
        ends = []
        for a, b in rng.uniform(3.0, 18.0, size=(6, 2)):
            hold(board, {0: float(a), 2: float(b)}, rev_s=6.0, settle_s=3.0)
            ends.append(board.sim_time_s())
        truth = board.truth()
    finally:
        board.close()
    t = truth["t_s"]
    beta, alpha = truth["bend_deg"][:, 0], truth["direction_deg"][:, 0]
    m_beta, m_alpha = model_bend(truth["turns"][:, :3])
    rest = np.array([np.nonzero(t <= e)[0][-1] for e in ends])
    err = beta[rest] - m_beta[rest]
    assert np.max(np.abs(err)) < 1.6  # close at rest: friction and string stretch only
    assert np.mean(np.abs(err)) > 0.2  # but not the model: the loop and the stretch show
    big = rest[m_beta[rest] > 10.0]
    assert len(big) and np.max(np.abs(alpha[big] - m_alpha[big])) < 3.0
    moving = t > 0.6
    assert np.max(np.abs(beta[moving] - m_beta[moving])) > 3.0  # the bend lags and rings


def test_twist_untwist_hysteresis_and_stiffening(board) -> None:
    levels = list(range(3, 19)) + list(range(17, 2, -1))
    hold(board, {0: 3.0}, rev_s=4.0, settle_s=0.5)
    rows = []
    for level in levels:
        hold(board, {0: float(level)}, rev_s=2.0, settle_s=1.5)
        tr = board.truth()
        rows.append((level, tr["bend_deg"][-1, 0], tr["force_N"][-1, 0], tr["contraction_m"][-1, 0]))
    rows_a = np.array(rows)
    up, down = rows_a[:16], rows_a[15:][::-1]
    assert np.array_equal(up[:, 0], down[:, 0])
    force_loop = up[:, 2] - down[:, 2]
    assert 1.25 < force_loop.max() < 1.5  # ch. 2.2: about 1.37 N
    assert force_loop[0] < 0.5 * force_loop.max() and force_loop[-1] == 0.0  # closed at both ends
    bend_loop = down[:, 1] - up[:, 1]
    assert bend_loop[5:14].min() > 0.5  # untwisting bends further than twisting did
    m_up, _ = model_bend(np.column_stack([up[:, 0], np.zeros(16), np.zeros(16)]))
    assert np.max(np.abs(up[:, 1] - m_up)) > 0.5  # the model has no loop
    # the identified linear law over the cycle, and the stiffening around it (dF/dC grows)
    slope, intercept = np.polyfit(rows_a[:, 3], rows_a[:, 2], 1)
    assert abs(slope - 884.91) < 60 and abs(intercept - 4.57) < 0.5
    low = np.polyfit(up[2:5, 3], up[2:5, 2], 1)[0]  # 5-7 turns
    high = np.polyfit(up[13:16, 3], up[13:16, 2], 1)[0]  # 16-18 turns
    assert high / low > 1.2  # the linear law: 1


def test_p_loop_step_response(board) -> None:
    """Fig. 2.2-like 1-turn steps: the motor settles inside the seed's 2 s pause, slightly
    under-damped; at low angles the bend rings about one period and settles in about 2.6 s; at
    high angles the stiffened arm follows the motor."""
    board.move_to(0, 4.0, rev_s=4.0)
    board.set_speed(0, None)
    kp = KP_MV_PER_REV
    board.port_.write(bytes([ord("K"), 0, kp & 0xFF, kp >> 8, 8]))
    assert board.port_.read(1) == b"k"
    board.wait_sim_time(3.5)  # the arm comes to rest at 4 turns
    starts = {}
    for level, dwell in ((5, 5.0), (17, 6.0), (18, 4.0)):
        board.port_.write(bytes([ord("G"), 0]) + struct.pack("<i", level * 2500))
        assert board.port_.read(1) == b"g"
        starts[level] = board.sim_time_s()
        board.wait_sim_time(dwell)
    truth = board.truth()
    t, turns, bend = truth["t_s"], truth["turns"][:, 0], truth["bend_deg"][:, 0]
    ts_m, os_m, _ = settling(t, turns, starts[5], starts[5] + 5.0)
    assert ts_m < 2.0 and 0.005 < os_m < 0.05
    ts_b, os_b, us_b = settling(t, bend, starts[5], starts[5] + 5.0)
    # one period of ringing: over- and undershoot leave the 5 % band, what follows stays inside
    assert os_b > 0.10 and us_b > 0.05
    assert 2.2 < ts_b < 3.1
    ts_m18, _, _ = settling(t, turns, starts[18], starts[18] + 4.0)
    ts_b18, os_b18, _ = settling(t, bend, starts[18], starts[18] + 4.0)
    assert os_b18 < 0.05 and abs(ts_b18 - ts_m18) < 0.4


def test_motor_constants_give_the_seeds_3_6_volt_speed(board) -> None:
    """3.6 V on the bridge: 1.90 rev/s (ch. 2.5.1) less the string load, reached with the
    mechanical time constant J / nu of the arm channels' motor."""
    params = board.plant_params(0)
    board.port_.write(b"P\x00\x4d\x00")  # IN1 duty 77/255 -> OCR 240: 241/800 of the 12 V supply
    assert board.port_.read(1) == b"p"
    t_on = board.sim_time_s()
    board.wait_sim_time(2.5)
    truth = board.truth()
    volts = float(np.median(truth["volts"][truth["t_s"] > t_on + 0.1, 0]))
    assert abs(volts - 12.0 * 241 / 800) < 1e-9
    t, rev_s = truth["t_s"] - t_on, truth["omega_rad_s"][:, 0] / (2 * math.pi)
    steady = float(np.mean(rev_s[(t > 1.5) & (t < 2.5)]))
    assert abs(steady - 1.90 * volts / 3.6) / (1.90 * volts / 3.6) < 0.01
    tau = params["inertia_kgm2"] / params["damping_Nms"]
    at_tau = float(np.interp(tau, t, rev_s))
    assert abs(at_tau / steady - (1 - math.exp(-1))) < 0.03


def test_bending_limit(board) -> None:
    hold(board, {0: 25.0}, rev_s=4.0, settle_s=1.5)
    truth = board.truth()
    assert abs(truth["bend_deg"][-1, 0] - 97.4) < 1e-6
    linear_law = 4.57 + 884.91 * truth["contraction_m"][-1, 0]
    assert truth["force_N"][-1, 0] > linear_law + 50.0  # the strings stretch against the stop
    with pytest.raises(ValueError):
        models.three_tsa_forward(np.array([25.0, 0.0, 0.0]))  # the model stops at pi/2


def test_arm_channels_and_detaching(board) -> None:
    with pytest.raises(SimulatorError, match="channels 0..2"):
        board.set_plant(3, "arm")
    hold(board, {0: 12.0, 1: 12.0}, rev_s=4.0, settle_s=2.0)
    both = board.truth()["direction_deg"][-1, 0]
    assert abs(both - 150.0) < 1.0  # between TSA 1 (90 deg) and TSA 2 (210 deg)
    board.set_plant(1, "motor_tsa")
    board.wait_sim_time(2.0)
    truth = board.truth()
    assert abs(truth["direction_deg"][-1, 0] - 90.0) < 1e-4  # only TSA 1 pulls now
    assert math.isnan(truth["bend_deg"][-1, 1])  # channel 1 is a plain motor + TSA again
