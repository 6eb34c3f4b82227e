"""STATUS reports the setpoint ring as it was at the tick it names: the host adds one free slot
per tick since a report's tick (Board.stream_free_estimate), so a ring state fresher than its
tick would let it send a frame the ring cannot take (NAK SIZE, the run refused)."""

from __future__ import annotations

import time

import numpy as np
import pytest

from fwutil import FW_ELF, FwLink, require_sim
from test_fw_flush import push_rows, ramp
from tsactl.device import protocol as p
from tsactl.simboard.harness import SimulatedBoard

pytestmark = pytest.mark.sim


def status_burst(link: FwLink, n: int) -> list[dict]:
    """n GET_STATUS sent back to back (the main loop runs them one after the other, so they land
    at every point of a tick), their replies in order."""
    seqs = []
    for _ in range(n):
        link.seq = (link.seq + 1) & 0xFF
        seqs.append(link.seq)
        link.send_raw(p.encode_frame(link.seq, "get_status", b""))
    got: dict[int, dict] = {}
    deadline = time.monotonic() + 10.0
    while len(got) < n:
        assert time.monotonic() < deadline, f"{n - len(got)} of {n} STATUS replies missing"
        link.pump()
        for r in [r for r in link.replies if r.seq in seqs and r.name == "status"]:
            link.replies.remove(r)
            got[r.seq] = r.fields()
    return [got[s] for s in seqs]


def test_status_ring_state_is_of_its_tick_while_the_ring_drains() -> None:
    """No row pushed after the first STATUS: one row plays a tick, so stream_rows + tick stays
    the same in every STATUS until the ring is empty (1 ms ticks: each STATUS lands at a
    different point of its tick). Drains are repeated until STATUS has sampled them 80 times
    (about 60 a drain; fewer on a slow host)."""
    require_sim()
    drains: list[tuple[list[int], list[int]]] = []
    with SimulatedBoard(elf=FW_ELF, truth=False, speed=1.0) as board:  # real time: many samples a drain
        link = FwLink(board)
        link.set_params("global", {"lease_timeout_ms": 0, "telemetry_decimation": 0, "tick_period_us": 1000})
        link.call("set_setpoint", value=[0.0] * 4, mask=0xF)
        while len(drains) < 8 and sum(len(d[0]) for d in drains) < 80:
            push_rows(link, ramp(240, 1.0 + len(drains)), mask=0x3)
            sums, free = [], []
            drained = False
            for _ in range(1000):
                if drained:
                    break
                for st in status_burst(link, 4):
                    drained = drained or st["stream_rows"] == 0
                    if not drained:
                        sums.append(st["stream_rows"] + st["tick"])
                        free.append(st["stream_free"])
            assert drained, "the ring never drained"
            drains.append((sums, free))
        link.close()
    assert sum(len(sums) for sums, _ in drains) >= 80, [len(sums) for sums, _ in drains]
    for sums, free in drains:
        assert len(set(sums)) == 1, np.unique(sums, return_counts=True)
        assert np.all(np.diff(free) >= 0) and free[-1] > free[0]  # and the ring only emptied
