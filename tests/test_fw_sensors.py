"""The firmware's sensors in the simulated rig: ADC0 (finger angle sensor) sampled every tick and
the SPS-L225-HALS length sensor read through the ADS1115 on TWI, both in telemetry.

References written here, independent of the firmware: the ATmega ADC transfer (code = V 1024 /
5 V, simavr within one LSB), the ADS1115 code (V / FSR 32768 at the rig's PGA setting), the rig's
sensor transfer functions (tsa/rig.h through tsactl.native.rig), and the plants' ground truth
(`board.truth()`: angle_deg, contraction_m, sensor_V)."""

from __future__ import annotations

import math
import time

import pytest

from tsactl.device import protocol as p
from tsactl.native.rig import RIG
from tsactl.simboard.harness import RIG_PLANTS, SimulatedBoard

from fwutil import FW_ELF, FwLink, require_sim

pytestmark = pytest.mark.sim
FINGER, TCS = RIG.finger_channel, RIG.tcs_channel
ADS_SPS = [8, 16, 32, 64, 128, 250, 475, 860]


def get_models(link: FwLink) -> dict:
    """MODELS reply (GET_MODELS): full-precision sensor and model fields."""
    link.seq = (link.seq + 1) & 0xFF
    seq = link.seq
    link.send_raw(p.encode_frame(seq, "get_models", b""))
    deadline = time.monotonic() + 10.0
    while time.monotonic() < deadline:
        link.pump()
        for i, r in enumerate(link.replies):
            if r.seq == seq and r.name == "models":
                del link.replies[i]
                return r.fields()
    raise TimeoutError("no MODELS reply")


def centi(v: int) -> float:
    return math.nan if v == -32768 else v / 100.0


def _rig_link(board: SimulatedBoard, tick_us: int = 8000, **global_values: float) -> FwLink:
    link = FwLink(board)
    link.set_params("global", {"lease_timeout_ms": 0, "telemetry_decimation": 1, "tick_period_us": tick_us,
                               **global_values})
    for ch in (FINGER, TCS):
        # Motors off: the sensor tests force the shafts (board.move_to); limits wide for the TCS.
        link.set_params("channel", {"enabled": 0, "limit_min_rev": -1.0, "limit_max_rev": 45.0,
                                    "stall_time_ms": 0}, channel=ch)
    return link


def _settle(link: FwLink, turns: dict[int, float]) -> dict:
    """Shafts forced to the given turns and held there (the plant sees exactly these inputs)."""
    for ch, t in turns.items():
        link.board.move_to(ch, t, rev_s=8.0)  # 20,000 edges/s: no lost counts
    held_from = link.status()["tick"]  # the reply comes after the telemetry queued during the move
    link.wait_sim(0.1)
    after = [t for t in link.telemetry if t["tick"] > held_from + 2]
    assert after, "no telemetry after the move"
    return after[-1] | {"models": get_models(link)}


def test_adc0_and_ads1115_follow_the_plants_ground_truth() -> None:
    require_sim()
    with SimulatedBoard(elf=FW_ELF, channel_plants=RIG_PLANTS, tcs_load_g=800) as board:
        link = _rig_link(board)
        rows = []
        for finger_turns, tcs_turns in [(0.0, 0.0), (6.0, 20.0), (14.0, 33.0), (22.0, 36.5), (9.0, 34.0)]:
            tel = _settle(link, {FINGER: finger_turns, TCS: tcs_turns})
            truth = board.truth()
            rows.append((tel, {k: v[-1] for k, v in truth.items()}))
        link.close()
    for tel, truth in rows:
        # The shafts are held: the last telemetry frame and the last truth sample see the same plant.
        assert abs(tel["measured_turns"][FINGER] - truth["turns"][FINGER]) < 1e-3
        assert abs(tel["measured_turns"][TCS] - truth["turns"][TCS]) < 1e-3
        v_finger = truth["sensor_V"][FINGER]
        assert v_finger == pytest.approx(RIG.finger_volts(truth["angle_deg"][FINGER]), abs=1e-6)
        m = tel["models"]  # read right after the frame, shafts still held
        code = m["adc0_code"]
        assert abs(code - math.floor(v_finger * 1024 / 5.0)) <= 1
        # The firmware's conversion is the rig's transfer function (its default parameters) of the code it reports...
        assert m["sensor_adc0"] == pytest.approx((code * 5.0 / 1024 - RIG.finger_v_at_0deg) / RIG.finger_v_per_deg,
                                                 abs=1e-4)
        assert centi(tel["sensor_adc0_centi"]) == pytest.approx(m["sensor_adc0"], abs=0.006)
        # ...and lands within one ADC step (0.11 deg) plus simavr's 1023/1024 scaling of the true angle.
        assert abs(m["sensor_adc0"] - truth["angle_deg"][FINGER]) < 0.25
        # TCS: the ADS1115 code of the sensor voltage, the length in mm through the SPS transfer.
        v_tcs = truth["sensor_V"][TCS]
        assert abs(m["ads_code"] - math.floor(v_tcs / RIG.ads1115_fsr_v * 32768)) <= 1
        position_mm = 20.0 + truth["contraction_m"][TCS] * 1e3  # sensor zero 20 mm + contraction
        assert abs(m["length_mm"] - RIG.sps_position_mm(v_tcs)) < 0.02  # 0.0105 mm per code
        assert abs(m["length_mm"] - position_mm) < 0.07 + 0.02  # the sensor's 0.14 mm steps
        assert tel["length_centi_mm"] / 100.0 == pytest.approx(m["length_mm"], abs=0.006)
        assert m["ads_errors"] == 0
    # The positions differ, so these are real readings, not a constant.
    lengths = [tel["models"]["length_mm"] for tel, _ in rows]
    assert max(lengths) - min(lengths) > 20.0
    angles = [tel["models"]["sensor_adc0"] for tel, _ in rows]
    assert max(angles) - min(angles) > 30.0


def _models_between_ticks(link: FwLink) -> tuple[int, dict, int]:
    """A MODELS sample bracketed by two device ticks: (tick before, models, tick after). MODELS
    carries no tick, so the sample's own tick is only known to lie in this bracket (its width is
    however long the host took, in simulated time)."""
    before = link.status()["tick"]
    models = get_models(link)
    return before, models, link.status()["tick"]


@pytest.mark.parametrize("tick_us,rate_code", [(1000, 7), (1000, 4), (8000, 5)])
def test_ads1115_sampled_at_the_configured_rate(tick_us: int, rate_code: int) -> None:
    """Reads per device tick, counted between two MODELS samples whose ticks are bracketed by
    status replies: the bounds hold however slowly the host answers (no wall-clock timing)."""
    require_sim()
    # One read per conversion period, rounded up to whole ticks (docs/firmware.md).
    period_ticks = max(1, math.ceil(math.ceil(1e6 / ADS_SPS[rate_code]) / tick_us))
    with SimulatedBoard(elf=FW_ELF, channel_plants=RIG_PLANTS) as board:
        link = _rig_link(board, tick_us=tick_us, ads_data_rate=rate_code, telemetry_decimation=10)
        link.wait_sim(0.3)
        a0, m0, b0 = _models_between_ticks(link)
        link.telemetry.clear()
        # The window grows until the brackets are under 2 % of it (a slow host widens them), so the
        # bounds below stay tight; at least 1 s of device time, ~120 read periods at the slowest case.
        min_ticks = max(round(1.0e6 / tick_us), 120 * period_ticks)
        reads, wanted = 0, min_ticks
        for _ in range(10):
            link.wait_sim(max(0.05, (wanted - (link.status()["tick"] - b0)) * tick_us * 1e-6))
            a1, m1, b1 = _models_between_ticks(link)
            reads += (m1["ads_samples"] - m0["ads_samples"]) & 0xFFFF  # the counter wraps at 16 bits
            m0 = m1
            inner, outer = a1 - b0, b1 - a0  # ticks surely inside / at most covering the sample window
            if inner >= min_ticks and outer - inner <= 0.02 * inner:
                break
            wanted = max(min_ticks, 60 * (outer - inner))
        tel = link.telemetry
        link.close()
    assert inner >= min_ticks and outer - inner <= 0.02 * inner, (inner, outer)
    # (a read is skipped when the previous transaction still holds the bus: at most a few %)
    assert 0.95 * inner / period_ticks - 2 <= reads <= outer / period_ticks + 2, (reads, inner, outer, period_ticks)
    assert tel and all(t["length_centi_mm"] != 65535 for t in tel)


def test_absent_ads1115_counts_errors_and_is_picked_up_when_it_returns() -> None:
    """The ADS1115 taken off the bus (its address NACKed, every TWI transaction ends at SLA):
    each due read counts an error and the length reads as none; put back, the firmware writes
    the config again and reads valid lengths with no further errors. At 860 SPS and an 8 ms tick
    a read is due every tick."""
    require_sim()
    with SimulatedBoard(elf=FW_ELF, channel_plants=RIG_PLANTS) as board:
        link = _rig_link(board, ads_data_rate=7)
        link.wait_sim(0.2)
        before = get_models(link)
        board.set_analog("ads0", present=False)
        t0 = link.status()["tick"]
        link.wait_sim(0.2)
        absent = get_models(link)
        t1 = link.status()["tick"]
        absent_tel = [t for t in link.telemetry if t["tick"] > t0 + 2]
        board.set_analog("ads0", present=True)
        link.wait_sim(0.2)
        back = get_models(link)
        link.wait_sim(0.2)
        later = get_models(link)
        back_tel = link.telemetry[-1]
        link.close()
    assert before["ads_errors"] == 0 and math.isfinite(before["length_mm"])
    errors = absent["ads_errors"] - before["ads_errors"]
    assert t1 - t0 >= 20
    assert 0.9 * (t1 - t0) <= errors <= t1 - t0 + 3, (errors, t1 - t0)  # one failed transaction per due read
    assert math.isnan(absent["length_mm"])
    assert absent_tel and all(t["length_centi_mm"] == 65535 for t in absent_tel)
    assert ((later["ads_samples"] - back["ads_samples"]) & 0xFFFF) >= 20
    assert later["ads_errors"] == back["ads_errors"]
    assert math.isfinite(later["length_mm"]) and back_tel["length_centi_mm"] != 65535


def test_sensors_off_read_nan_and_bad_transfer_is_refused() -> None:
    require_sim()
    with SimulatedBoard(elf=FW_ELF, channel_plants=RIG_PLANTS) as board:
        link = _rig_link(board, sensors_enabled=0)
        link.wait_sim(0.1)
        off = link.telemetry[-1]
        off_models = get_models(link)
        from fwutil import Nak

        with pytest.raises(Nak) as e:
            link.set_params("global", {"sps_v_at_0mm": 2.0, "sps_v_at_225mm": 2.05})
        link.close()
    assert off["sensor_adc0_centi"] == -32768 and off["length_centi_mm"] == 65535
    assert math.isnan(off_models["sensor_adc0"]) and math.isnan(off_models["length_mm"])
    assert e.value.error == "TSA_ERR_PARAM"
