"""The setpoint ring is emptied by FLUSH_SETPOINTS, ESTOP, a hold that ends the last stream and
a CLEAR_FAULTS that brings a stopped streaming channel back, so an interrupted run never plays on
and the next run starts from an empty ring. Streaming channels then hold where they are."""

from __future__ import annotations

import numpy as np
import pytest

from fwutil import FW_ELF, FwLink, Nak, require_sim
from tsactl.device import protocol as p
from tsactl.simboard.harness import SimulatedBoard

pytestmark = pytest.mark.sim
CPR = 2500
TICK_S = 0.008


def push_rows(link: FwLink, rows: np.ndarray, mask: int) -> dict:
    """Append rows (n x 4 turns) in frames of 5 from the device's next row; the last ACK."""
    row = link.status()["stream_next_row"]
    ack = {}
    for k in range(0, len(rows), p.STREAM_MAX_TICKS):
        part = rows[k : k + p.STREAM_MAX_TICKS]
        values = part.tolist() + [[0.0] * 4] * (p.STREAM_MAX_TICKS - len(part))
        ack = link.call("stream_setpoints", rows=len(part), mask=mask, first_row=(row + k) & 0xFFFF, value=values)
    return ack


def ramp(n: int, to: float, channels: tuple[int, ...] = (0, 1)) -> np.ndarray:
    rows = np.zeros((n, 4))
    for c in channels:
        rows[:, c] = np.linspace(0.0, to * (1 + c), n)
    return rows


def _board_link(board: SimulatedBoard) -> FwLink:
    link = FwLink(board)
    link.call("ping")
    link.set_params("global", {"lease_timeout_ms": 0, "telemetry_decimation": 1})
    return link


def _frame_at(link: FwLink, tick: int) -> dict:
    return next(t for t in link.telemetry if t["tick"] == tick)


def test_flush_empties_the_ring_and_streaming_channels_hold_where_they_are() -> None:
    require_sim()
    with SimulatedBoard(elf=FW_ELF, truth=False) as board:
        link = _board_link(board)
        link.call("set_setpoint", value=[0.0, 0.0, 1.5, 0.0], mask=0xF)  # channel 2 holds, 0 and 1 stream
        push_rows(link, ramp(200, 3.0), mask=0x3)
        link.wait_sim(0.3)
        before = link.status()
        ack = link.call("flush_setpoints")
        link.wait_sim(0.2)
        after = link.status()
        # A new stream after the flush plays exactly its own rows, from its first (narrow rows
        # decode from the right base: the last row appended before the flush, never played).
        new = np.round(ramp(60, -1.0) * CPR) / CPR
        ack2 = push_rows(link, new, mask=0x3)
        link.wait_sim(0.8)
        done = link.status()
        link.close()
    # Rows still queued at the flush, more than the 20 ticks checked below (how many of the 200 have
    # played by then depends on how long the host took to push them: simulated time runs meanwhile).
    assert before["stream_rows"] > 40 and before["mode"][:2] == [1, 1]
    assert ack["free_slots"] == 255 and after["stream_free"] == 255 and after["stream_rows"] == 0
    assert after["mode"] == [0, 0, 0, 0] and after["faults"] == [0, 0, 0, 0]
    # Held where it was at the flush: the measured position of the tick before it, give or take the
    # counts one tick moves (the flush lands between two ticks).
    f0, f1 = _frame_at(link, ack["tick"]), _frame_at(link, ack["tick"] + 1)
    for c in (0, 1):
        held = f1["setpoint_counts"][c]
        step = abs(f1["measured_counts"][c] - f0["measured_counts"][c]) + 1
        assert abs(held - f0["measured_counts"][c]) <= step, (c, held, f0["measured_counts"][c])
        later = [t["setpoint_counts"][c] for t in link.telemetry if ack["tick"] < t["tick"] <= ack["tick"] + 20]
        assert later == [held] * 20  # and it stays there: nothing of the old stream plays
    assert f1["setpoint_counts"][2] == 1.5 * CPR  # a holding channel is untouched
    # the new stream plays its rows in order, one a tick
    played = {t["tick"]: t["setpoint_counts"][:2] for t in link.telemetry}
    want = np.rint(new[:, :2] * CPR).astype(int).tolist()
    starts = [tick for tick in sorted(played) if tick > ack["tick"] + 20 and played[tick] == want[0]]
    assert starts, "the new stream's first row never played"
    t0 = starts[0]
    assert [played[t0 + k] for k in range(len(want))] == want
    assert t0 > ack2["tick"] - len(new) // p.STREAM_MAX_TICKS
    assert done["stream_rows"] == 0 and done["underruns"] > 0  # it ran dry at the end: all rows played


def test_a_hold_that_ends_the_last_stream_drops_its_rest() -> None:
    # A host interrupted mid-run (Ctrl-C) holds its channels: the rest of the run must not stay
    # queued and play first in the next stream.
    require_sim()
    with SimulatedBoard(elf=FW_ELF, truth=False) as board:
        link = _board_link(board)
        push_rows(link, ramp(200, 2.0), mask=0x3)
        link.wait_sim(0.3)
        link.call("set_setpoint", value=[0.5, 0.0, 0.0, 0.0], mask=0x1)  # channel 1 still streams
        mid = link.status()
        link.call("set_setpoint", value=[0.5, 0.5, 0.0, 0.0], mask=0x3)  # now none streams
        end = link.status()
        link.close()
    assert mid["stream_rows"] > 100 and mid["mode"][:2] == [0, 1]
    assert end["stream_rows"] == 0 and end["stream_free"] == 255 and end["mode"][:2] == [0, 0]


def test_estop_empties_the_ring_and_after_the_clear_a_new_stream_starts_from_an_empty_ring() -> None:
    require_sim()
    with SimulatedBoard(elf=FW_ELF, truth=False) as board:
        link = _board_link(board)
        push_rows(link, ramp(250, 2.0), mask=0x3)
        link.wait_sim(0.3)
        link.call("estop")
        stopped = link.status()
        link.wait_sim(0.1)
        with pytest.raises(Nak):  # latched: no setpoint until CLEAR_FAULTS
            link.call("set_setpoint", value=[1.0] * 4, mask=0x1)
        ack = link.call("clear_faults", mask=0xF, keep=0)
        cleared = link.status()
        link.wait_sim(0.1)
        running = link.status()
        first = push_rows(link, ramp(5, 1.0), mask=0x3)
        link.wait_sim(0.2)
        link.close()
    assert stopped["stream_rows"] == 0 and stopped["stream_free"] == 255
    assert all(f & p.FAULT_BITS["estop"] for f in stopped["faults"])
    assert [p.drive_name(d) for d in stopped["drive"]] == ["braked"] * 4
    assert cleared["faults"] == [0, 0, 0, 0] and cleared["mode"] == [0, 0, 0, 0]
    assert [p.drive_name(d) for d in running["drive"]] == ["running"] * 4
    # after the clear the channels hold where they were braked
    f = _frame_at(link, ack["tick"] + 1)
    assert all(abs(s - m) <= 2 for s, m in zip(f["setpoint_counts"][:2], f["measured_counts"][:2]))
    # the new stream's rows play at once: nothing of the stopped run was left before them
    played = [t["setpoint_counts"][1] for t in link.telemetry if t["tick"] > first["tick"]][:5]
    assert played == [round(v * CPR) for v in ramp(5, 1.0)[:, 1]]


def test_clearing_a_stall_of_the_only_streaming_channel_empties_the_ring() -> None:
    require_sim()
    with SimulatedBoard(elf=FW_ELF, truth=False) as board:
        link = _board_link(board)
        link.set_params("channel", {"kp_v_per_rev": 2.0, "stall_effort_v": 0.5, "stall_time_ms": 100}, channel=1)
        board.stall(1, True)
        push_rows(link, ramp(250, 3.0, channels=(1,)), mask=0x2)
        link.wait_sim(0.4)
        stalled = link.status()
        board.stall(1, False)
        link.call("clear_faults", mask=0x2)
        cleared = link.status()
        link.close()
    assert stalled["faults"][1] & p.FAULT_BITS["stall"] and p.drive_name(stalled["drive"][1]) == "coasting"
    assert stalled["stream_rows"] > 100  # the rows went on being taken, unplayed, by the stopped channel
    assert cleared["stream_rows"] == 0 and cleared["mode"][1] == 0 and cleared["faults"][1] == 0


def test_board_flush_empties_the_ring() -> None:
    from tsactl.device.board import Board

    require_sim()
    with SimulatedBoard(elf=FW_ELF, truth=False) as sim:
        board = Board.connect(sim.url, reset=False)
        row = board.status()["stream_next_row"]
        for k in range(20):
            values = [[0.01 * (5 * k + r), 0.0, 0.0, 0.0] for r in range(5)]
            board.link.command(p.msg_id("stream_setpoints"),
                               p.pack("stream_setpoints", rows=5, mask=0x1, first_row=(row + 5 * k) & 0xFFFF, value=values))
        before = board.status()
        board.flush()
        sim.wait_sim_time(0.05)  # STATUS reports the setpoint the last tick used
        after = board.status()
        board.close()
    assert before["stream_rows"] > 50 and before["mode"][0] == 1
    assert after["stream_rows"] == 0 and after["stream_free"] == 255 and after["mode"][0] == 0
    assert after["setpoint_turns"][0] == pytest.approx(after["measured_turns"][0], abs=0.01)
