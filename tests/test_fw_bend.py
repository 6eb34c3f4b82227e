"""The arm's bending setpoint space on the device (firmware/src/bend_space.cpp): channels 0-2 in
TSA_SPACE_BEND take (beta_d, alpha_d) in channel 0's and 1's columns, and the device's turns
equal the host's three-TSA inverse (tsactl.models.three_tsa_inverse: tsa_manip_inverse3 compiled
for the host, Table 2.2) within float rounding and the encoder's count; beta_d beyond the safe
range pi/3 is clamped to it and flagged SP_CLAMPED; a mask that splits the arm is refused."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tsactl import models
from tsactl.device import protocol as p
from tsactl.simboard.harness import ARM_PLANTS, SimulatedBoard

from fwutil import FW_ELF, FwLink, Nak, require_sim

pytestmark = pytest.mark.sim

CPR = 2500
SP_CLAMPED = 0x01
COUNT_TURNS = 1.0 / CPR  # the tick holds setpoints in encoder counts


def bend_link(board: SimulatedBoard, tick_us: int = 1000) -> FwLink:
    link = FwLink(board)
    link.set_params("global", {"lease_timeout_ms": 0, "telemetry_decimation": 1, "tick_period_us": tick_us})
    for ch in (0, 1, 2):
        link.set_params("channel", {"enabled": 0, "stall_time_ms": 0, "limit_min_rev": -1.0, "limit_max_rev": 45.0,
                                    "setpoint_space": p.SETPOINT_SPACES["bend"]}, channel=ch)
    return link


def test_bend_setpoints_equal_the_host_inverse_and_clamp_beyond_the_safe_range() -> None:
    require_sim()
    grid = [(b, a) for b in (0.0, 0.2, 0.5, 0.9, math.pi / 3) for a in (-math.pi / 6, 0.3, math.pi / 2, 2.0, 3.6, 5.5)]
    results = []
    with SimulatedBoard(elf=FW_ELF, channel_plants=ARM_PLANTS) as board:
        link = bend_link(board)
        for beta, alpha in grid + [(1.3, 1.0), (2.5, 4.0)]:
            link.call("clear_faults", mask=0xF)
            link.call("set_setpoint", value=[beta, alpha, 0.0, 0.0], mask=0x7)
            link.wait_sim(0.003)
            s = link.status()
            results.append((beta, alpha, s["setpoint_turns"][:3], s["faults"][:3]))
        with pytest.raises(Nak):  # the arm's channels go together
            link.call("set_setpoint", value=[0.5, 1.0, 0.0, 0.0], mask=0x3)
        link.close()
    for beta, alpha, got, faults in results:
        safe = min(beta, math.pi / 3)
        want = models.three_tsa_inverse(safe, alpha)
        np.testing.assert_allclose(got, want, atol=COUNT_TURNS / 2 + 1e-4, err_msg=f"{beta} {alpha}")
        assert all(bool(f & SP_CLAMPED) == (beta > math.pi / 3) for f in faults), (beta, faults)
    assert max(max(r[2]) for r in results) > 10.0  # real bends, not all zero


def test_bend_stream_rows_play_the_host_inverse() -> None:
    require_sim()
    rows = [[0.1 * (k + 1), 0.4 * k, 0.0, 0.0] for k in range(5)]
    with SimulatedBoard(elf=FW_ELF, channel_plants=ARM_PLANTS) as board:
        # 8 ms ticks: a frame every tick with room on the line for the replies (at 1 kHz the
        # device may drop a telemetry frame for a reply, and a row would go unseen)
        link = bend_link(board, tick_us=8000)
        row0 = int(link.status()["stream_next_row"])
        link.telemetry.clear()
        link.call("stream_setpoints", rows=5, mask=0x7, first_row=row0, value=rows)
        link.wait_sim(0.1)
        tel = list(link.telemetry)
        link.close()
    played = []
    for t in tel:
        sp = t["setpoint_turns"][:3]
        if not played or sp != played[-1]:
            played.append(sp)
    want = models.three_tsa_inverse(np.array([r[0] for r in rows]), np.array([r[1] for r in rows]))
    got = np.array([r for r in played if any(v != 0.0 for v in r)][:5])
    assert got.shape == (5, 3), played
    np.testing.assert_allclose(got, want, atol=COUNT_TURNS / 2 + 1e-4)


def stream_bend(link: FwLink, pairs: list[tuple[float, float]], first_row: int, mask: int = 0x7,
                rows: int | None = None) -> dict:
    """One STREAM_BEND frame of (beta_d, alpha_d) rows (``rows``: the count it claims, default theirs)."""
    return link.call("stream_bend", rows=len(pairs) if rows is None else rows, mask=mask,
                     first_row=first_row & 0xFFFF, row=[list(pair) for pair in pairs])


def wrapped(alpha: np.ndarray) -> np.ndarray:
    """alpha_d in the inverse's domain [-pi/6, 11 pi/6)."""
    return (np.asarray(alpha) + math.pi / 6) % (2 * math.pi) - math.pi / 6


def played_rows(tel: list[dict]) -> np.ndarray:
    """The distinct setpoints of channels 1-3 the telemetry shows, in order, the zero hold left out."""
    played: list[list[float]] = []
    for t in tel:
        sp = t["setpoint_turns"][:3]
        if not played or sp != played[-1]:
            played.append(sp)
    return np.array([r for r in played if any(v != 0.0 for v in r)])


def test_stream_bend_rows_play_the_host_inverse_in_row_order_clamped_and_wrapped() -> None:
    """STREAM_BEND frames (10 rows, then 3): every row plays, in order, the host inverse of its
    (min(beta_d, pi/3), alpha_d mod 2 pi); SP_CLAMPED only once a row's beta_d was beyond pi/3."""
    require_sim()
    first = [(0.05 + 0.08 * k, -0.5 + 0.7 * k) for k in range(10)]  # alpha_d through 5.8 rad
    second = [(0.5, 0.4 + 2 * math.pi), (0.7, -3.0), (1.4, 2.0)]  # wrapped twice, then a clamped bend
    with SimulatedBoard(elf=FW_ELF, channel_plants=ARM_PLANTS) as board:
        link = bend_link(board, tick_us=8000)  # telemetry every tick: each row is seen
        row0 = int(link.status()["stream_next_row"])
        link.telemetry.clear()
        ack1 = stream_bend(link, first, row0)
        link.wait_sim(0.1)
        after_first = link.status()
        ack2 = stream_bend(link, second, row0 + 10)
        link.wait_sim(0.06)
        after_second = link.status()
        tel = list(link.telemetry)
        link.close()
    assert ack1["next_row"] == (row0 + 10) & 0xFFFF and ack2["next_row"] == (row0 + 13) & 0xFFFF
    rows = np.array(first + second)
    want = models.three_tsa_inverse(np.minimum(rows[:, 0], math.pi / 3), wrapped(rows[:, 1]))
    got = played_rows(tel)
    assert got.shape == (13, 3), got
    np.testing.assert_allclose(got, want, atol=COUNT_TURNS / 2 + 1e-4)
    assert not any(f & SP_CLAMPED for f in after_first["faults"][:3])
    assert all(f & SP_CLAMPED for f in after_second["faults"][:3])
    assert after_second["stream_next_row"] == (row0 + 13) & 0xFFFF


def test_stream_bend_refuses_a_bad_frame_whole() -> None:
    """A NaN or infinite value anywhere, a mask other than the arm's three channels in the bending
    space, a row count beyond 1..10, a gap in the row index: NAKed, nothing appended; a frame
    appended already is acknowledged again; rows beyond the free slots: TSA_ERR_SIZE."""
    require_sim()
    good = [(0.3 + 0.01 * k, 1.0 + 0.01 * k) for k in range(10)]
    refusals: dict[str, Nak] = {}
    with SimulatedBoard(elf=FW_ELF, channel_plants=ARM_PLANTS) as board:
        link = bend_link(board, tick_us=40000)  # rows play slowly: the ring fills
        link.set_params("global", {"telemetry_decimation": 0})
        row0 = int(link.status()["stream_next_row"])
        cases = {"nan": (good[:6] + [(math.nan, 1.0)] + good[7:], row0, 0x7, 10),
                 "inf": (good[:9] + [(0.3, math.inf)], row0, 0x7, 10),
                 "split": (good, row0, 0x3, 10), "fourth": (good, row0, 0xF, 10), "gap": (good, row0 + 10, 0x7, 10),
                 "none": (good, row0, 0x0, 10), "eleven": (good, row0, 0x7, 11), "empty": (good, row0, 0x7, 0)}
        for name, (pairs, first_row, mask, rows) in cases.items():
            with pytest.raises(Nak) as refused:
                stream_bend(link, pairs, first_row, mask, rows)
            refusals[name] = refused.value
        untouched = link.status()
        ack = stream_bend(link, good, row0)
        again = stream_bend(link, good, row0)  # its reply lost, sent again: not appended twice
        first = row0 + 10
        with pytest.raises(Nak) as full:
            while True:
                stream_bend(link, good, first)
                first += 10
                assert first <= row0 + 400, "the ring never filled"
        st_full = link.status()
        for ch in (0, 1, 2):
            link.set_params("channel", {"setpoint_space": p.SETPOINT_SPACES["turns"]}, channel=ch)
        with pytest.raises(Nak) as turns_space:
            stream_bend(link, good, first)
        link.close()
    got = {name: (nak.error, nak.field_index) for name, nak in refusals.items()}
    assert got == {"nan": ("TSA_ERR_NAN", 0), "inf": ("TSA_ERR_NAN", 0), "split": ("TSA_ERR_STATE", 2),
                   "fourth": ("TSA_ERR_STATE", 3), "gap": ("TSA_ERR_SEQUENCE", p.NO_FIELD),
                   "none": ("TSA_ERR_STATE", 0), "eleven": ("TSA_ERR_SIZE", p.NO_FIELD),
                   "empty": ("TSA_ERR_SIZE", p.NO_FIELD)}
    assert refusals["gap"].fields["next_row"] == row0
    assert untouched["stream_next_row"] == row0 and untouched["stream_rows"] == 0
    assert ack["next_row"] == again["next_row"] == (row0 + 10) & 0xFFFF
    assert full.value.error == "TSA_ERR_SIZE" and full.value.fields["next_row"] == first & 0xFFFF
    assert full.value.fields["free_slots"] < 10 and st_full["stream_next_row"] == first & 0xFFFF
    assert (turns_space.value.error, turns_space.value.field_index) == ("TSA_ERR_STATE", 0)


def test_board_api_bends_the_arm() -> None:
    """Board.set_bend_space / Board.bend (host/tsactl/device/board.py) over the reliable link."""
    require_sim()
    from tsactl.device.board import Board

    with SimulatedBoard(elf=FW_ELF, channel_plants=ARM_PLANTS) as sim:
        with Board.connect(sim.url, reply_timeout_s=5.0) as board:
            board.set_bend_space()
            board.clear_faults()
            board.bend(0.5, 1.0)
            sim.wait_sim_time(0.05)
            held = board.status()
            board.bend(1.5, 1.0)
            sim.wait_sim_time(0.05)
            clamped = board.status()
            board.set_bend_space(False)
            spaces = [board.get_params("channel", ch)["setpoint_space"] for ch in (1, 2, 3)]
    np.testing.assert_allclose(held["setpoint_turns"][:3], models.three_tsa_inverse(0.5, 1.0),
                               atol=COUNT_TURNS / 2 + 1e-4)
    assert not any(f & SP_CLAMPED for f in held["faults"][:3])
    np.testing.assert_allclose(clamped["setpoint_turns"][:3], models.three_tsa_inverse(math.pi / 3, 1.0),
                               atol=COUNT_TURNS / 2 + 1e-4)
    assert all(f & SP_CLAMPED for f in clamped["faults"][:3])
    assert spaces == [p.SETPOINT_SPACES["turns"]] * 3


def test_bend_trajectory_file_streams_through_the_device_inverse(tmp_path) -> None:
    """A ``time_s,bend_deg,direction_deg`` file (tsactl run's bending columns) played by
    Board.stream: every tick's setpoint of channels 1-3 is the host inverse of one of its rows."""
    require_sim()
    from tsactl.device.board import Board
    from tsactl.runs.trajectory import read_csv

    rows_deg = [(0.0, 5.0, 90.0), (0.2, 15.0, 200.0), (0.4, 25.0, -20.0), (0.6, 30.0, 45.0)]
    path = tmp_path / "bend.csv"
    path.write_text("time_s,bend_deg,direction_deg\n" + "".join(f"{t},{b},{a}\n" for t, b, a in rows_deg))
    traj = read_csv(path)
    assert traj.channels == (1, 2, 3) and traj.space == "bend_rad"
    with SimulatedBoard(elf=FW_ELF, channel_plants=ARM_PLANTS) as sim:
        with Board.connect(sim.url, reply_timeout_s=5.0) as board:
            board.set_bend_space()
            board.set_telemetry(1)
            board.stream(traj)
            tlm = board.telemetry()
    want = models.three_tsa_inverse(np.radians([r[1] for r in rows_deg]), np.radians([r[2] for r in rows_deg]))
    sp = np.asarray(tlm["setpoint_rev"])[:, :3]
    moving = sp[np.any(sp != 0.0, axis=1)]
    dist = np.abs(moving[:, None, :] - want[None, :, :]).max(axis=2)  # (ticks, rows)
    assert np.all(dist.min(axis=1) <= COUNT_TURNS / 2 + 1e-4)
    assert set(dist.argmin(axis=1).tolist()) == set(range(len(rows_deg)))  # every row played


def test_bend_stream_at_1khz_plays_the_device_inverse_of_each_row() -> None:
    """A 1 ms tick, a new (beta_d, alpha_d) row every tick across three direction regions, telemetry
    every 10th tick: each telemetry tick's setpoints of channels 1-3 are the host inverse of one
    streamed row (within docs/manipulator.md's bound for the device's inverse and half an encoder
    count), in row order. (The stream's underruns at 1 kHz are bench/firmware.py's figure.)"""
    require_sim()
    from tsactl.device.board import Board
    from tsactl.runs.trajectory import Trajectory

    t = np.arange(0.0, 0.4, 0.001)
    beta = 0.3 + 0.6 * t / t[-1]
    alpha = -0.4 + 4.4 * t / t[-1]  # through the TSA directions pi/2 and 7pi/6
    with SimulatedBoard(elf=FW_ELF, channel_plants=ARM_PLANTS) as sim:
        with Board.connect(sim.url, reply_timeout_s=5.0) as board:
            board.set_params("global", {"lease_timeout_ms": 0, "telemetry_decimation": 10, "tick_period_us": 1000})
            board.set_bend_space()
            board.set_telemetry(10)  # the bench's load (bench/firmware.py): every tick's would hold the link back
            res = board.stream(Trajectory(t, np.column_stack([beta, alpha, np.zeros_like(t)]), (1, 2, 3), "bend_rad",
                                          "hold"))
            tlm = board.telemetry()
    # every row 1e-3 rad or more from a TSA direction: there the device's inverse is within 5e-5 turns
    # of tsa_manip_inverse3 (tests/test_manip_inverse_device.py)
    assert np.min(np.abs(alpha[:, None] - np.array([math.pi / 2, 7 * math.pi / 6])[None, :])) >= 1e-3
    want = models.three_tsa_inverse(beta, alpha)
    sp = np.asarray(tlm["setpoint_rev"])[:, :3]
    moving = sp[np.any(sp != 0.0, axis=1)]
    assert moving.shape[0] >= 35  # the telemetry ticks of the stream
    dist = np.abs(moving[:, None, :] - want[None, :, :]).max(axis=2)  # (ticks, rows)
    row = dist.argmin(axis=1)
    assert np.all(dist.min(axis=1) <= COUNT_TURNS / 2 + 1e-4)
    assert np.all(np.diff(row) >= 0)  # played in order
    assert len(set(row.tolist())) >= 35  # a new row at each of them
