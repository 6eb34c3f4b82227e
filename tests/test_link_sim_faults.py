"""The link client with the fault-injecting transport between it and the simulated board.

Exactly-once is checked against the device's own count of commands it ran (STATUS
``commands_executed``: re-sends answered from the reply cache and stale copies are not counted),
and none lost against the stream row index (``stream_next_row`` advances by exactly the rows
sent) and the last setpoint held."""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

import pytest

from fakes.fake_device import FakeDevice
from fwutil import FwLink
from tsactl.device import protocol as p
from tsactl.device.board import Board, safe_window
from tsactl.device.link import LinkConfig
from tsactl.simboard.harness import SimulatedBoard
from tsactl.device.transport import FaultRates, FaultyTransport

ELF = Path(__file__).resolve().parent.parent / "build" / "firmware" / "tsa_firmware.elf"
# 1 % of bytes each dropped, corrupted, duplicated and delayed, both ways. A 29-byte SET_SETPOINT
# and its 21-byte ACK both arrive intact in only 1/4 of round trips, so a command takes about 4
# sends: make test runs 1,500 (about 40 s); TSACTL_SIM_FAULT_COMMANDS=10000 is the 4-minute run, which
# damages ~28,000 frames: with a CRC-16 (1 in 65,000 passes) one such run in four would execute a
# command never sent; frames carry a CRC-32 (docs/protocol.md, "Why 32 bits").
COUNT = int(os.environ.get("TSACTL_SIM_FAULT_COMMANDS", "1500"))
SIM_RATE = float(os.environ.get("TSACTL_SIM_FAULT_RATE", "0.01"))
# Every 100th command appends a stream row (a 93-byte frame: at 1 % each it arrives intact 1 time in
# 16, so it holds the window for ~30 sends); the previous one (100 back) is acknowledged by then.
STREAM_EVERY = 100
# Simulated seconds per wall second. Uncapped (5-7x) the device's 20 ms receive timeout is 3-4 ms of
# wall time: a byte held back 2 ms by the delay fault (plus the reader's 2 ms poll) would cut its
# frame (a loss, not a delay). At 2x it stays a delay, and the simulator leaves CPU to the host.
SIM_SPEED = float(os.environ.get("TSACTL_SIM_FAULT_SPEED", "2"))
pytestmark = pytest.mark.sim


def _connect(sim: SimulatedBoard, **link: float) -> tuple[Board, FaultyTransport]:
    sys.setswitchinterval(0.0005)
    wrapped: list[FaultyTransport] = []

    def wrap(t):
        wrapped.append(FaultyTransport(t, FaultRates(), seed=7))
        return wrapped[0]

    # The simulated board answers in 3-4 ms wall: the timeout is the RTT estimate (srtt + 4 rttvar,
    # >= 5 ms) capped at 15 ms, without back-off (a timeout on this line is a lost frame, not
    # congestion; 1,000 commands at 1 %: 22 s, against 27 s with a 30 ms cap and back-off 1.5).
    # Not lower: with a 6 ms cap the re-sends overrun the device's receive ring (1,063 bytes lost)
    # and it takes 48 s. give_up_after_s only bounds a dead link.
    cfg = LinkConfig(window=safe_window(p.LINK_REPLY_CACHE), max_tries=200, give_up_after_s=30.0,
                     **({"rto_initial_s": 0.015, "rto_min_s": 0.005, "rto_max_s": 0.015, "max_backoff": 1.0} | link))
    board = Board.connect(sim.url, reset=False, config=cfg, wrap=wrap, keepalive_s=None)
    # The lease off: the tests are about the link, and a re-send stall of the host is much longer in
    # simulated time; an expired lease latches LEASE, which refuses setpoints until CLEAR_FAULTS.
    board.set_params("global", {"lease_timeout_ms": 0})
    return board, wrapped[0]


def test_commands_through_faults_run_exactly_once_on_the_firmware():
    wall0 = time.monotonic()
    with SimulatedBoard(elf=ELF, truth=False, speed=SIM_SPEED) as sim:
        board, ft = _connect(sim)
        # Telemetry off: the test is about commands, and a Python host decoding a 7x-speed
        # telemetry stream on a loaded machine answers so late that every command times out.
        board.set_telemetry(0)
        board.hold({1: 0.0})
        st0 = board.status()
        row = st0["stream_next_row"]
        commands0 = board.link.stats.commands
        ft._tx.rates = ft._rx.rates = FaultRates.uniform(SIM_RATE, delay_s=0.002)  # faults from here on
        setpoint_id, stream_id = p.msg_id("set_setpoint"), p.msg_id("stream_setpoints")
        pending: list = []
        streams: list = []
        last_values: list[float] = []
        for i in range(COUNT):
            if i % STREAM_EVERY == STREAM_EVERY - 1:
                # Channel 1 streams one row per frame (played at one a tick: the ring never fills).
                # The window keeps at most 3 newer commands unacknowledged, so the previous row is
                # in when this one is sent: no gap, each frame is appended once (a frame executed
                # twice would not append twice either, the row index sees to that: the exactly-once
                # check is commands_executed; this one checks that no row is lost).
                assert i < STREAM_EVERY or streams[-1].done
                cmd = board.link.submit(stream_id, p.pack("stream_setpoints", rows=1, mask=0x2, first_row=row,
                                                          value=[[0.0, float(i) / COUNT, 0.0, 0.0]] + [[0.0] * 4] * 4))
                row = (row + 1) & 0xFFFF
                streams.append(cmd)
            else:
                last_values.append(float(i) / COUNT)
                cmd = board.link.submit(setpoint_id, p.pack("set_setpoint", value=[last_values[-1], 0, 0, 0], mask=0x1))
            pending.append(cmd)
        statuses = [c.result(120).status for c in pending]
        ft._tx.rates = ft._rx.rates = FaultRates()
        commands = board.link.stats.commands - commands0
        st = board.status()
        board.close()
    wall_s = time.monotonic() - wall0
    s = board.link.stats
    assert statuses.count(0) == COUNT and s.failed_commands == 0
    # None executed twice, none lost: the device ran the faulty stretch's commands once each, plus
    # the STATUS that reads the counter.
    counters = {k: st[k] - st0[k] for k in ("commands_executed", "duplicates", "stale_frames", "crc_errors",
                                              "length_errors", "truncated", "rx_overruns")}
    assert st["commands_executed"] - st0["commands_executed"] == commands + 1 == COUNT + 1, (counters, s.as_dict())
    assert (st["stream_next_row"] - st0["stream_next_row"]) & 0xFFFF == len(streams)
    # One of the last commands in flight is held (the last to arrive wins: a lost one re-sent
    # may land after a newer one); the device quantises it to encoder counts.
    window = board.link.config.window
    assert last_values[-window] - 1 / 2500 <= st["setpoint_turns"][0] <= last_values[-1] + 1 / 2500
    # the faults happened, both ways, and the link had to work for it
    for c in (ft.tx_faults, ft.rx_faults):
        assert min(c.dropped, c.corrupted, c.duplicated, c.delayed) > 0
    assert s.retransmissions > COUNT and st["duplicates"] > st0["duplicates"]
    print(f"\n{COUNT} commands ({len(streams)} stream rows) at {SIM_RATE:.1%} faults each way through the simulated "
          f"firmware: {wall_s:.1f} s wall, {s.retransmissions} retransmissions ({s.fast_retransmissions} fast), "
          f"device: {st['commands_executed'] - st0['commands_executed'] - 1} executed, "
          f"{st['duplicates'] - st0['duplicates']} duplicates answered again, "
          f"{st['stale_frames'] - st0['stale_frames']} stale frames dropped, "
          f"{st['rx_overruns'] - st0['rx_overruns']} RX ring overruns, {st['crc_errors'] - st0['crc_errors']} CRC errors, "
          f"{st['truncated'] - st0['truncated']} truncated; host SRTT {1e3 * (s.srtt_s or 0):.1f} ms")


def test_stream_through_faults_plays_every_row_once():
    # A streamed row executed twice would be played twice: the device's tick count from the first
    # push to the final hold, minus its underruns, counts the rows played.
    import numpy as np

    from tsactl.runs.trajectory import Trajectory

    with SimulatedBoard(elf=ELF) as sim:
        # 93-byte frames: at 1 % each a round trip survives ~5 % of the time
        board, ft = _connect(sim, rto_initial_s=0.05, rto_min_s=0.005, rto_max_s=0.3, max_backoff=2)
        ft._tx.rates = ft._rx.rates = FaultRates.uniform(0.002, delay_s=0.002)
        n = 600
        traj = Trajectory(np.arange(n) * 0.008, np.linspace(0.0, 3.0, n)[:, None], (1,))
        result = board.stream(traj)
        ft._tx.rates = ft._rx.rates = FaultRates()
        st = board.status()
        board.close()
    assert result.rows_sent == n
    assert result.rows_played == n
    assert board.link.stats.retransmissions > 0
    assert st["setpoint_turns"][0] == pytest.approx(3.0)


def _setpoint_frame(seq: int, value: float) -> bytes:
    return p.encode_frame(seq, "set_setpoint", p.pack("set_setpoint", value=[value, 0, 0, 0], mask=0x1))


def test_a_stale_copy_after_its_reply_left_the_cache_is_not_run_again():
    # A copy of command 10 (a transport that reorders: delayed behind 8 newer commands) arrives
    # after 7 newer replies pushed its reply out of the cache. The firmware remembers the last 16
    # commands it ran by (SEQ, CRC): the copy is dropped unanswered, not run again (before, it ran:
    # the held setpoint went back to 1 turn).
    with SimulatedBoard(elf=ELF, truth=False) as sim:
        link = FwLink(sim, keep_telemetry=False)
        link.call("ping")  # a fresh session: sequence numbers from here
        link.set_params("global", {"lease_timeout_ms": 0, "telemetry_decimation": 0})
        old = _setpoint_frame(10, 1.0)
        link.send_raw(old)
        for seq in range(11, 19):
            link.send_raw(_setpoint_frame(seq, 2.0))
        link.wait_sim(0.03)  # STATUS reports the setpoint the last tick used
        st0 = link.request("get_status", seq=19).fields()
        link.send_raw(old)  # the stale copy, byte for byte
        link.wait_sim(0.03)
        st1 = link.request("get_status", seq=20).fields()  # answered after the copy was handled
        link.pump()
        answers = [r.seq for r in link.replies if r.name in ("ack", "nak")]
        link.close()
    assert answers.count(10) == 1  # the original's ACK only
    assert st0["setpoint_turns"][0] == pytest.approx(2.0, abs=1e-3)
    assert st1["setpoint_turns"][0] == pytest.approx(2.0, abs=1e-3)  # not back to 1.0
    assert st1["stale_frames"] == st0["stale_frames"] + 1
    assert st1["commands_executed"] == st0["commands_executed"] + 1  # the second STATUS only
    assert st0["commands_executed"] == 12  # PING not counted: GET_PARAMS, SET_PARAMS, 9 setpoints, the STATUS


def test_a_copy_within_the_reply_cache_is_answered_again_and_a_query_copy_runs_again():
    with SimulatedBoard(elf=ELF, truth=False) as sim:
        link = FwLink(sim, keep_telemetry=False)
        link.call("ping")
        link.set_params("global", {"lease_timeout_ms": 0, "telemetry_decimation": 0})
        first = link.request("set_setpoint", seq=30, value=[1.5, 0, 0, 0], mask=0x1)
        for seq in range(31, 37):  # six newer: the reply is still cached (2 W - 1 = 7 slots)
            link.send_raw(_setpoint_frame(seq, 2.5))
        again = link.request("set_setpoint", seq=30, value=[1.5, 0, 0, 0], mask=0x1)
        link.wait_sim(0.03)  # STATUS reports the setpoint the last tick used
        st0 = link.request("get_status", seq=37).fields()
        for seq in range(38, 48):  # ten newer: the STATUS reply is not kept, but the command is logged
            link.send_raw(_setpoint_frame(seq, 2.5))
        st1 = link.request("get_status", seq=37).fields()  # a copy of a query: answered afresh
        link.close()
    assert again.name == "ack" and again.payload == first.payload  # the stored reply, byte for byte
    assert st0["setpoint_turns"][0] == pytest.approx(2.5, abs=1e-3)
    assert st1["commands_executed"] == st0["commands_executed"] + 10  # the copy ran, but is not counted
    assert st1["duplicates"] == st0["duplicates"] + 1 and st1["stale_frames"] == st0["stale_frames"]


@pytest.mark.parametrize("cut", ["payload_byte", "len_byte"])
def test_a_frame_cut_short_then_its_resend_is_answered_without_another_send(cut):
    # A dropped payload byte: the re-send's first byte completes the cut frame (CRC error) and the
    # decoder's rescan finds the re-send among the bytes it holds. A dropped LEN byte with SEQ 90:
    # SEQ is read as LEN 90, more than the re-send brings; the receive timeout (20 ms, 2-3 ticks,
    # counted from the last byte fed) drops the cut frame and the rescan finds the re-send. Either
    # way one re-send is answered: the link never waits for a third copy.
    with SimulatedBoard(elf=ELF, truth=False, speed=1.0) as sim:
        link = FwLink(sim, keep_telemetry=False)
        link.call("ping")
        link.set_params("global", {"lease_timeout_ms": 0, "telemetry_decimation": 0})
        tick_period_us = link.get_params("global")["tick_period_us"]
        frame = _setpoint_frame(90, 1.25)
        cut_at = 10 if cut == "payload_byte" else 2
        tick0 = link.status()["tick"]
        link.send_raw(frame[:cut_at] + frame[cut_at + 1 :] + frame)
        t_end = sim.sim_time_s() + 0.2
        acks = []
        while not acks and sim.sim_time_s() < t_end:
            link.pump()
            acks = [r.fields() for r in link.replies if r.seq == 90 and r.name == "ack"]
        link.wait_sim(0.05)
        st = link.status()
        link.close()
    assert len(acks) == 1
    rx_timeout_ticks = max(2, 20_000 // tick_period_us) + 1  # the firmware's: more than 20 ms of ticks
    # answered at once (payload byte) or once the receive timeout ran out (LEN byte), plus the
    # host's own latency between the STATUS and the send at real-time speed
    assert acks[0]["tick"] - tick0 <= (1 if cut == "payload_byte" else rx_timeout_ticks) + 2
    # GET_PARAMS, SET_PARAMS, GET_PARAMS, STATUS, the setpoint once, the last STATUS
    assert st["commands_executed"] == 6
    assert st["crc_errors"] + st["truncated"] + st["length_errors"] == 1  # the cut frame, counted once


def _duplicate_rule_script() -> list[bytes]:
    """Frames exercising every branch of the duplicate rule: a new command, a re-send answered from
    the cache, a copy whose reply is gone (stale), a query copy (run again), PING clearing both."""
    frames = [p.encode_frame(1, "ping", b""), _setpoint_frame(10, 1.0), _setpoint_frame(10, 1.0)]
    frames += [_setpoint_frame(seq, 2.0) for seq in range(11, 19)]
    status = p.encode_frame(19, "get_status", b"")
    frames += [status, _setpoint_frame(10, 1.0), status, _setpoint_frame(20, 3.0)]
    frames += [p.encode_frame(21, "ping", b""), _setpoint_frame(10, 1.0), p.encode_frame(22, "get_status", b"")]
    return frames


def _answers(data: bytes) -> tuple[list[tuple[int, str]], dict]:
    frames = p.FrameDecoder().feed(data)
    replies = [(f.seq, f.name) for f in frames if f.name not in ("telemetry", "boot")]
    return replies, frames[-1].fields()


def test_the_fake_device_applies_the_firmware_duplicate_rule():
    script = _duplicate_rule_script()
    with SimulatedBoard(elf=ELF, truth=False) as sim:
        link = FwLink(sim, keep_telemetry=False)
        link.set_params("global", {"lease_timeout_ms": 0, "telemetry_decimation": 0})
        link.replies.clear()
        raw = bytearray()
        for f in script:
            link.send_raw(f)
            link.wait_sim(0.01)  # one at a time, as the fake handles them
            link.pump()
        t_end = sim.sim_time_s() + 0.5
        while sim.sim_time_s() < t_end and not any(r.seq == 22 for r in link.replies):
            link.pump()
        for r in link.replies:
            raw += p.encode_frame(r.seq, r.type, r.payload)
        link.close()
    out = bytearray()
    fake = FakeDevice(decimation=0, serve=False, on_output=out.extend)
    for f in script:
        fake.receive(f)
    fw_replies, fw_status = _answers(bytes(raw))
    fake_replies, fake_status = _answers(bytes(out))
    assert fw_replies == fake_replies
    # the two stale copies of seq 10 are not answered; the last one after a PING runs (a new session)
    assert [n for s, n in fw_replies if s == 10] == ["ack", "ack", "ack"]
    for key in ("commands_executed", "stale_frames"):
        assert fw_status[key] - 2 * (key == "commands_executed") == fake_status[key], key  # fw: + GET/SET_PARAMS
    assert fake_status["stale_frames"] == 1 and fake_status["commands_executed"] == 13
