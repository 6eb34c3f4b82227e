"""The link client over a transport that drops, corrupts, duplicates and delays 1 % of bytes
each: every command executes exactly once (FakeDevice applies the firmware's duplicate rule).

10,000 commands run in virtual time: the link without its reader thread, the fake
device without its socket, both ends of the faulty line driven by one loop that jumps to the next
event (a byte due, a retransmission due). The same link code runs over real sockets and threads
in the shorter real-time test."""

from __future__ import annotations

import math
import os
import random
import sys
import time

import pytest

from fakes.fake_device import FakeDevice
from tsactl.device import protocol as p
from tsactl.device.board import Board, WireCodec, safe_window
from tsactl.device.link import Link, LinkConfig, LinkTimeout
from tsactl.device.transport import FaultChannel, FaultRates, FaultyTransport

# Real sockets and threads: 150 commands in make test (TSACTL_FAULT_COMMANDS=N for more; 10,000 take
# about 7 minutes). Virtual time: 10,000 in make test (TSACTL_VIRTUAL_FAULT_COMMANDS).
QUICK_COUNT = int(os.environ.get("TSACTL_FAULT_COMMANDS", "150"))
VIRTUAL_COUNT = int(os.environ.get("TSACTL_VIRTUAL_FAULT_COMMANDS", "10000"))
ONE_WAY_S = 0.0005  # latency of each direction in the virtual line (USB frames, host scheduling)


class VirtualClock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


class VirtualLine:
    """Host side of a faulty line in virtual time (the link's transport); ``down`` carries
    host -> device bytes, ``up`` device -> host."""

    timeout = None

    def __init__(self, clock: VirtualClock, rates: FaultRates, seed: int) -> None:
        self.clock = clock
        self.down = FaultChannel(rates, random.Random(seed))
        self.up = FaultChannel(rates, random.Random(seed + 1))

    def write(self, data: bytes) -> int:
        self.down.inject(bytes(data), self.clock.t + ONE_WAY_S)
        return len(data)

    def device_output(self, data: bytes) -> None:
        self.up.inject(bytes(data), self.clock.t + ONE_WAY_S)

    def close(self) -> None:
        pass


def _run_virtual(count: int, rates: FaultRates, seed: int) -> tuple[FakeDevice, Link, VirtualLine, float, list]:
    """Submit ``count`` SET_SETPOINT commands as the window allows, deliver bytes and
    retransmissions at their due times; returns when every command is acknowledged or failed."""
    clock = VirtualClock()
    line = VirtualLine(clock, rates, seed)
    dev = FakeDevice(decimation=0, serve=False, on_output=line.device_output)
    cfg = LinkConfig(window=safe_window(p.LINK_REPLY_CACHE), max_tries=60, rto_initial_s=0.05, rto_min_s=0.004,
                     rto_max_s=0.2, max_backoff=2)
    link = Link(line, WireCodec(clock=clock), cfg, clock=clock, start_reader=False)
    sid = p.msg_id("set_setpoint")
    pending = []
    while True:
        while len(pending) < count and link.has_room():
            i = len(pending)
            pending.append(link.submit(sid, p.pack("set_setpoint", value=[float(i), 0, 0, 0], mask=1)))
        due = line.down.take_due(clock.t, 1 << 30)
        if due:
            dev.receive(due)
        link.feed(line.up.take_due(clock.t, 1 << 30))  # acknowledgements, then retransmissions due
        if len(pending) == count and all(c.done for c in pending[-cfg.window:]) and link.in_flight == 0:
            break
        if len(pending) < count and link.has_room():
            continue  # acknowledgements just made room: submit before time moves on
        events = [q.pending[0][0] for q in (line.down, line.up) if q.pending]
        deadline = link.next_deadline()
        nxt = min(events + ([deadline] if deadline is not None else []), default=math.inf)
        assert nxt < math.inf, (f"nothing due at {clock.t:.3f} s, yet {len(pending)}/{count} submitted, "
                                f"{link.in_flight} in flight, {sum(not c.done for c in pending)} not done")
        clock.t = max(clock.t, nxt)
    return dev, link, line, clock.t, pending


def test_10000_commands_exactly_once_through_1_percent_faults_in_virtual_time():
    rates = FaultRates.uniform(0.01, delay_s=0.002)
    wall0 = time.monotonic()
    dev, link, line, virtual_s, pending = _run_virtual(VIRTUAL_COUNT, rates, seed=5)
    wall_s = time.monotonic() - wall0
    assert all(c.result(0).status == 0 for c in pending)  # every command acknowledged as done
    _check_exactly_once(dev, VIRTUAL_COUNT)
    s = link.stats
    assert s.failed_commands == 0 and s.commands == VIRTUAL_COUNT
    # the faults really happened, in both directions, and the link had to work for it
    for c in (line.down.counters, line.up.counters):
        assert min(c.dropped, c.corrupted, c.duplicated, c.delayed) > 0
        assert c.dropped == pytest.approx(0.01 * c.bytes_in, rel=0.2)
    assert s.retransmissions > VIRTUAL_COUNT // 10 and dev.duplicates > 0 and s.faults.get("crc_errors", 0) > 0
    print(f"\n{VIRTUAL_COUNT} commands through 1 % faults each way: {virtual_s:.1f} s virtual, {wall_s:.1f} s wall, "
          f"{s.retransmissions} retransmissions, {dev.duplicates} duplicates recognised")


def _run_commands(count: int, rates: FaultRates, seed: int) -> tuple[FakeDevice, Board]:
    sys.setswitchinterval(0.0005)  # the fake device, the reader and the test share the GIL
    dev = FakeDevice(decimation=0)
    # The connect reads every parameter block over the same faulty line: at 1 % each of drop,
    # corruption and duplication per byte a reply of n bytes arrives intact about 0.97**n of the
    # time (6 % for the 92-byte global block), so 60 tries would fail one connect in ~40; 200
    # tries make that ~1e-5 while a command still gets through in a few tries.
    cfg = LinkConfig(window=safe_window(p.LINK_REPLY_CACHE), max_tries=200, rto_initial_s=0.05, rto_min_s=0.004,
                     rto_max_s=0.2, max_backoff=2)
    board = Board.connect(dev.url, config=cfg, reset=False, keepalive_s=None,
                          wrap=lambda t: FaultyTransport(t, rates, seed=seed))
    sid = p.msg_id("set_setpoint")
    pending = [board.link.submit(sid, p.pack("set_setpoint", value=[float(i), 0, 0, 0], mask=1)) for i in range(count)]
    for cmd in pending:
        assert cmd.result(60).status == 0
    return dev, board


def _check_exactly_once(dev: FakeDevice, count: int) -> None:
    values = [f["value"][0] for name, f in dev.executed if name == "set_setpoint"]
    assert len(values) == count, f"{len(values) - count:+d} executions"
    assert sorted(values) == [float(i) for i in range(count)]


@pytest.mark.parametrize("count", [QUICK_COUNT])
def test_commands_exactly_once_through_faults(count):
    rates = FaultRates.uniform(0.01, delay_s=0.002)
    dev, board = _run_commands(count, rates, seed=11)
    try:
        _check_exactly_once(dev, count)
        s = board.link.stats
        tx = board.link.transport.tx_faults
        # the faults really happened and the link had to work for it
        assert min(tx.dropped, tx.corrupted, tx.duplicated, tx.delayed) > 0
        assert s.retransmissions > 0 and dev.duplicates > 0
        assert s.faults.get("crc_errors", 0) > 0
        assert s.failed_commands == 0
    finally:
        board.close()
        dev.close()


def test_silent_board_gives_up_with_a_clear_error():
    with FakeDevice(silent=True) as dev:
        cfg = LinkConfig(window=2, max_tries=3, rto_initial_s=0.05, rto_min_s=0.01, rto_max_s=0.1, give_up_after_s=0.1)
        with pytest.raises(LinkTimeout, match=r"no acknowledgement .* after 3 tries"):
            Board.connect(dev.url, config=cfg, reset=False, keepalive_s=None)


def test_boot_timeout_names_the_cause():
    with FakeDevice(announce=False) as dev:
        with pytest.raises(LinkTimeout, match="no boot announcement .* within 0.3 s"):
            Board.connect(dev.url, reset=True, boot_timeout_s=0.3, keepalive_s=None)
