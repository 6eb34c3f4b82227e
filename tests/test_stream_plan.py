"""How Board.stream cuts a trajectory into frames and counts ring slots (tsactl.device.board._stream_plan),
against the rule written out here: turns-space rows go as STREAM_COUNTS, 10 a frame, a change beyond
int16 starting a new frame; a row costs one slot only when it surely is narrow on the device (a
change from the row before within int16), else two; other spaces go as STREAM_SETPOINTS, 5 a frame,
two slots a row."""

from __future__ import annotations

import numpy as np

from tsactl.device import protocol as p
from tsactl.native._tsa_c import ffi
from tsactl.device.board import _stream_plan

CPR = (2500.0, 2500.0, 1000.0, 2500.0)


def _unpack(msg: int, payload: bytes) -> dict:
    name = p.MSG_NAMES[msg]
    buf = ffi.new(f"{p.struct_name(name)} *")
    ffi.memmove(buf, payload, len(payload))
    return {"name": name, "msg": buf}


def test_turns_rows_go_as_counts_ten_a_frame_and_break_at_changes_beyond_int16() -> None:
    n = 47
    full = np.zeros((n, 4))
    full[:, 0] = 0.01 * np.arange(n)
    full[:, 2] = -0.3 * np.arange(n)
    full[15:, 1] = 14.0  # +35,000 counts at row 15: beyond int16
    plan = _stream_plan(full, CPR, turns_only=True)
    counts = np.rint(full * np.array(CPR)).astype(np.int64)
    starts, start = [], 0
    while start < n:
        k = plan.frame_rows(start)
        msg, payload = plan.frame(start, k, 0xF, start & 0xFFFF)
        f = _unpack(msg, payload)["msg"]
        assert p.MSG_NAMES[msg] == "stream_counts" and f.rows == k and f.first_row == start
        rebuilt = np.array([list(f.first)] + [list(f.change[i]) for i in range(k - 1)]).cumsum(axis=0)
        assert np.array_equal(rebuilt, counts[start : start + k])
        starts.append(start)
        start += k
    assert starts == [0, 10, 15, 25, 35, 45]  # the frame from row 10 stops before the jump
    costs = np.diff(plan.cum_slots)
    want = np.ones(n, int)
    want[0] = want[15] = 2  # the first row (unknown base) and the jump
    assert np.array_equal(costs, want)


def test_other_spaces_go_as_setpoints_five_a_frame_two_slots_a_row() -> None:
    full = np.linspace(0.0, 0.01, 12)[:, None] * np.ones((1, 4))
    plan = _stream_plan(full, CPR, turns_only=False)
    assert plan.frame_rows(0) == p.STREAM_MAX_TICKS and plan.frame_rows(10) == 2
    msg, payload = plan.frame(10, 2, 0x3, 10)
    f = _unpack(msg, payload)["msg"]
    assert p.MSG_NAMES[msg] == "stream_setpoints" and f.rows == 2
    assert np.allclose([list(f.value[i]) for i in range(2)], full[10:12], atol=1e-7)
    assert np.array_equal(np.diff(plan.cum_slots), np.full(12, 2))


def test_the_arms_bending_rows_go_as_stream_bend_ten_a_frame_two_slots_a_row() -> None:
    """The arm's three channels in the bending space: STREAM_BEND, beta_d and alpha_d (channel 1's
    and 2's columns) of each row, 10 a frame; a row costs two slots (the device's inverse decides
    narrow or wide)."""
    n = 23
    full = np.zeros((n, 4))
    full[:, 0] = 0.5 + 0.01 * np.arange(n)
    full[:, 1] = -0.2 + 0.3 * np.arange(n)
    full[:, 2] = 9.0  # channel 3's column: not sent
    plan = _stream_plan(full, CPR, turns_only=False, bend_only=True)
    start, starts = 0, []
    while start < n:
        k = plan.frame_rows(start)
        msg, payload = plan.frame(start, k, 0x7, (600 + start) & 0xFFFF)
        f = _unpack(msg, payload)["msg"]
        assert p.MSG_NAMES[msg] == "stream_bend" and f.rows == k and f.mask == 0x7 and f.first_row == 600 + start
        got = np.array([[f.row[i].beta_rad, f.row[i].alpha_rad] for i in range(k)])
        np.testing.assert_allclose(got, full[start : start + k, :2], rtol=1e-7)
        assert all(f.row[i].beta_rad == 0.0 and f.row[i].alpha_rad == 0.0 for i in range(k, 10))
        starts.append(start)
        start += k
    assert starts == [0, 10, 20]
    assert np.array_equal(np.diff(plan.cum_slots), np.full(n, 2))


def test_board_streams_a_bending_trajectory_as_stream_bend_frames_to_the_fake_device() -> None:
    """Board.stream over the link to the test double: the arm's channels in the bending space go
    as STREAM_BEND frames, 10 rows each, and the double plays every (beta_d, alpha_d) once, in order;
    channels 1-2 in the turns space go as STREAM_COUNTS."""
    from fakes.fake_device import FakeDevice

    from tsactl.device.board import Board
    from tsactl.runs.trajectory import Trajectory

    t = np.arange(0.0, 0.025, 0.001)
    rows = np.column_stack([0.2 + 0.01 * np.arange(t.size), 1.0 - 0.02 * np.arange(t.size), np.zeros_like(t)])
    with FakeDevice(tick_s=0.001, decimation=10) as dev:
        with Board.connect(dev.url, reply_timeout_s=5.0) as board:
            board.set_params("global", {"tick_period_us": 1000, "telemetry_decimation": 10})
            board.set_bend_space()
            board.stream(Trajectory(t, rows, (1, 2, 3), "bend_rad", "hold"))
            bend_frames = [f for name, f in dev.executed if name == "stream_bend"]
            played = [r[:2] for r in dev.streamed_rows]
            board.set_bend_space(False)
            dev.executed.clear()
            board.stream(Trajectory(t, rows[:, :2], (1, 2), "motor_rev", "hold"))
            turns_frames = {name for name, _ in dev.executed if name.startswith("stream_")}
    assert [f["rows"] for f in bend_frames] == [10, 10, rows.shape[0] - 20]
    assert all(f["mask"] == 0x7 for f in bend_frames)
    np.testing.assert_allclose(played[: rows.shape[0]], rows[:, :2], rtol=1e-6)
    assert turns_frames == {"stream_counts"}
