"""The link client with the fault-injecting transport between it and the simulated board."""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from tsactl import protocol as p
from tsactl.board import Board, safe_window
from tsactl.link import LinkConfig
from tsactl.sim import SimulatedBoard
from tsactl.trajectory import Trajectory
from tsactl.transport import FaultRates, FaultyTransport

ELF = Path(__file__).resolve().parent.parent / "build" / "firmware" / "tsa_firmware.elf"
COUNT = int(os.environ.get("TSACTL_SIM_FAULT_COMMANDS", "3000"))  # 10000: the count, ~145 s
# 0.3 % of bytes each dropped, corrupted, duplicated and delayed, both ways (about one round trip
# in four damaged): 3,000 commands take about 45 s, 10,000 took 145 s. At 1 % host -> device the firmware falls into
# a retransmission backlog and a command goes unanswered (docs/cli.md, "Known limits"), so
# TSACTL_SIM_FAULT_RATE=0.01 is the figure still to reach.
SIM_RATE = float(os.environ.get("TSACTL_SIM_FAULT_RATE", "0.003"))
pytestmark = pytest.mark.sim


def _connect(sim: SimulatedBoard, rates: FaultRates) -> tuple[Board, FaultyTransport]:
    sys.setswitchinterval(0.0005)
    wrapped: list[FaultyTransport] = []

    def wrap(t):
        wrapped.append(FaultyTransport(t, FaultRates(), seed=7))
        return wrapped[0]

    cfg = LinkConfig(window=safe_window(p.LINK_REPLY_CACHE), max_tries=80, rto_initial_s=0.05, rto_min_s=0.005,
                     rto_max_s=0.3, max_backoff=2)
    board = Board.connect(sim.url, reset=False, config=cfg, wrap=wrap, keepalive_s=None)
    wrapped[0]._tx.rates = wrapped[0]._rx.rates = rates  # faults from here on
    return board, wrapped[0]


def test_commands_through_faults_to_the_firmware():
    wall0 = time.monotonic()
    with SimulatedBoard(elf=ELF, truth=False) as sim:
        board, ft = _connect(sim, FaultRates.uniform(SIM_RATE, delay_s=0.002))
        dup0 = board.status()["duplicates"]
        sid = p.msg_id("set_setpoint")
        pending = [board.link.submit(sid, p.pack("set_setpoint", value=[float(i) / COUNT, 0, 0, 0], mask=1))
                   for i in range(COUNT)]
        assert all(c.result(120).status == 0 for c in pending)
        ft._tx.rates = ft._rx.rates = FaultRates()
        st = board.status()
        board.close()
    assert board.link.stats.failed_commands == 0 and board.link.stats.retransmissions > 0
    assert st["duplicates"] - dup0 > 0  # the firmware saw re-sent commands and did not run them again
    # the last of the two commands in flight wins; the device quantises setpoints to encoder counts
    assert st["setpoint_turns"][0] == pytest.approx((COUNT - 1) / COUNT, abs=1 / COUNT + 1 / 2500)
    assert min(ft.tx_faults.dropped, ft.tx_faults.corrupted, ft.tx_faults.duplicated, ft.tx_faults.delayed) > 0
    assert min(ft.rx_faults.dropped, ft.rx_faults.corrupted, ft.rx_faults.duplicated, ft.rx_faults.delayed) > 0
    s = board.link.stats
    print(f"\n{COUNT} commands at {SIM_RATE:.1%} faults each way through the simulated firmware: "
          f"{time.monotonic() - wall0:.1f} s wall, {s.retransmissions} retransmissions, "
          f"{st['duplicates'] - dup0} duplicates recognised by the device")


def test_stream_through_faults_plays_every_row_once():
    # A streamed row executed twice would be played twice: the device's tick count from the first
    # push to the final hold, minus its underruns, counts the rows played.
    with SimulatedBoard(elf=ELF) as sim:
        board, ft = _connect(sim, FaultRates.uniform(0.002, delay_s=0.002))  # 91-byte frames: 1 % each loses ~95 %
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
