"""The arm's BNO080 on the simulated TWI bus, driven byte by byte by the harness's test firmware
('T' reads n bytes, 'U' writes them). References, written out here from the BNO080 datasheet
1000-3927 and the SH-2 layouts the SparkFun BNO080 library and the Hillcrest sh2 driver use: the
4-byte SHTP header (length LSB/MSB counting the header, bit 15 = continuation, channel, sequence
per channel and direction, once per cargo or continuation sent), the start-up cargos of 5.2.1,
the product ID response of fig. 1-29, set feature (fig. 1-33) / get feature response, input
reports of fig. 5-2 (timebase reference 0xFB, then id, sequence, status, delay, Q14 i j k real,
Q12 accuracy), and the quaternion of the arm's true bend (docs/simulator.md, "BNO080")."""

from __future__ import annotations

import math
import struct

import numpy as np
import pytest

from tsactl.native.rig import RIG
from tsactl.simboard.harness import ARM_PLANTS, SimulatedBoard, selftest_elf

pytestmark = pytest.mark.sim

IMU = RIG.imu_address
ADS = 0x48
TWSR_SLA_R_NACK = 0x48
BOOT_S = 0.104


def open_board(**kwargs):
    elf = selftest_elf()
    if not elf.is_file():
        pytest.fail(f"{elf} missing: run `make sim`")
    board = SimulatedBoard(elf=elf, **kwargs).start()
    port = board.open_serial(timeout=10)
    board.wait_sim_time(0.01)
    port.reset_input_buffer()
    board.reset()
    assert port.read(2)[:1] == b"Z"
    board.port_ = port
    return board


@pytest.fixture()
def arm_board():
    board = open_board(channel_plants=ARM_PLANTS, params={"imu_noise_deg": 0.0})
    yield board
    board.close()


def twi_read(board, n: int, addr: int = IMU) -> tuple[int, bytes]:
    board.port_.write(bytes([ord("T"), addr, n]))
    reply = board.port_.read(2 + n)
    assert reply[:1] == b"t", reply
    return reply[1], reply[2:]


def twi_write(board, data: bytes, addr: int = IMU) -> int:
    board.port_.write(bytes([ord("U"), addr, len(data)]) + bytes(data))
    reply = board.port_.read(2)
    assert reply[:1] == b"u", reply
    return reply[1]


def header(raw: bytes) -> tuple[int, bool, int, int]:
    """(length, continuation, channel, sequence) of an SHTP header."""
    word = raw[0] | raw[1] << 8
    return word & 0x7FFF, bool(word & 0x8000), raw[2], raw[3]


def read_cargo(board) -> tuple[int, int, bytes] | None:
    """The SparkFun way: the header alone, then header + cargo in one read. None: nothing pending."""
    status, raw = twi_read(board, 4)
    assert status == 0
    length, cont, channel, _ = header(raw)
    if length == 0:
        return None
    assert not cont
    status, raw = twi_read(board, length)
    assert status == 0
    length2, cont2, channel2, seq = header(raw)
    assert (length2, cont2, channel2) == (length, False, channel)
    return channel, seq, raw[4:]


def send_cargo(board, channel: int, seq: int, cargo: bytes) -> None:
    assert twi_write(board, struct.pack("<HBB", len(cargo) + 4, channel, seq) + cargo) == 0


def drain(board, limit: int = 40) -> list[tuple[int, int, bytes]]:
    """Reads cargos until none is pending (at most ``limit``: reports may come faster than reads)."""
    out = []
    while len(out) < limit and (c := read_cargo(board)) is not None:
        out.append(c)
    return out


def wait_booted(board) -> list[tuple[int, int, bytes]]:
    board.wait_sim_time(BOOT_S + 0.02)
    return drain(board)


def parse_advertisement(cargo: bytes) -> dict[int, str]:
    """TLV records after the 0x00 response byte: channel number -> "app/channel"."""
    assert cargo[0] == 0x00
    apps: dict[int, str] = {}
    chans: dict[int, str] = {}
    guid, app, chan_no, i = None, "", None, 1
    while i < len(cargo):
        tag, n = cargo[i], cargo[i + 1]
        val = cargo[i + 2 : i + 2 + n]
        i += 2 + n
        if tag == 1:
            guid = struct.unpack("<I", val)[0]
        elif tag == 8:
            app = val.rstrip(b"\0").decode()
            apps[guid] = app
        elif tag in (6, 7):
            chan_no = val[0]
        elif tag == 9:
            name = val.rstrip(b"\0").decode()
            chans[chan_no] = f"{app}/{name}"
    assert i == len(cargo)
    return chans


def set_feature(report_id: int, interval_us: int) -> bytes:
    return struct.pack("<BBBHIII", 0xFD, report_id, 0, 0, interval_us, 0, 0)


def q14(raw: bytes) -> np.ndarray:
    return np.array(struct.unpack("<4h", raw)) / 16384.0


def test_boot_naks_then_queues_advertisement_reset_message_and_initialize(arm_board) -> None:
    status, _ = twi_read(arm_board, 4)
    assert status == TWSR_SLA_R_NACK  # still booting: the address is not acknowledged
    cargos = wait_booted(arm_board)
    assert [(c, s) for c, s, _ in cargos] == [(0, 0), (1, 0), (2, 0)]
    chans = parse_advertisement(cargos[0][2])
    assert chans == {0: "SHTP/command", 1: "executable/device", 2: "sensorhub/control",
                     3: "sensorhub/inputNormal", 4: "sensorhub/inputWake", 5: "sensorhub/inputGyroRv"}
    assert cargos[1][2] == b"\x01"  # executable: reset complete
    init = cargos[2][2]
    # command response: report id, seq, command = initialize | unsolicited, cmd seq, resp seq, R0 status 0, R1 subsystem 1
    assert len(init) == 16 and init[0] == 0xF1 and init[2] == 0x84 and init[5] == 0 and init[6] == 1
    status, raw = twi_read(arm_board, 4)
    assert status == 0 and raw == b"\0\0\0\0"  # nothing pending: an empty header


def test_header_only_read_takes_nothing_and_short_reads_continue(arm_board) -> None:
    wait_booted(arm_board)
    send_cargo(arm_board, 0, 0, b"\x00\x01")  # advertise request
    send_cargo(arm_board, 0, 1, b"\x00\x01")
    whole = read_cargo(arm_board)
    assert whole is not None and whole[0] == 0
    total = len(whole[2]) + 4
    # the second advertisement, by pieces: a header-only read twice, then 10 + 40 + the rest
    for _ in range(2):
        _, raw = twi_read(arm_board, 4)
        assert header(raw) == (total, False, 0, whole[1] + 1)
    pieces, seqs, lengths = [], [], []
    for n in (10, 40, total):
        _, raw = twi_read(arm_board, 4 + n)
        length, cont, channel, seq = header(raw)
        lengths.append((length, cont))
        seqs.append(seq)
        pieces.append(raw[4 : 4 + min(n, length - 4)])
    assert lengths == [(total, False), (total - 10, True), (total - 50, True)]
    first = whole[1] + 1
    assert seqs == [first, first + 1, first + 2]  # one sequence number per transfer that carries cargo
    assert b"".join(pieces) == whole[2]
    _, raw = twi_read(arm_board, 4)
    assert raw == b"\0\0\0\0"


def test_product_id_response_layout(arm_board) -> None:
    wait_booted(arm_board)
    send_cargo(arm_board, 2, 0, b"\xf9\x00")
    channel, seq, cargo = read_cargo(arm_board)
    assert channel == 2 and seq == 1  # after the unsolicited initialize response (seq 0)
    assert len(cargo) % 16 == 0 and len(cargo) >= 16
    rid, cause, major, minor, part, build, patch = struct.unpack_from("<BBBBIIH", cargo, 0)
    assert (rid, cause, major, minor, part) == (0xF8, 1, 3, 2, 10003608)  # power-on reset, SW 3.2
    assert build > 0 and patch >= 0


def test_rotation_vector_reports_follow_the_true_bend(arm_board) -> None:
    wait_booted(arm_board)
    arm_board.move_to(0, 12.0, rev_s=5.0)
    arm_board.move_to(2, 7.0, rev_s=5.0)
    arm_board.wait_sim_time(3.0)  # the bend settles
    send_cargo(arm_board, 2, 0, set_feature(0x05, 10_000))
    channel, _, resp = read_cargo(arm_board)
    assert channel == 2 and len(resp) == 17 and resp[0] == 0xFC and resp[1] == 0x05
    assert struct.unpack_from("<I", resp, 5)[0] == 10_000
    arm_board.wait_sim_time(0.015)
    reports, shtp_seq = [], []
    for _ in range(5):
        arm_board.wait_sim_time(0.01)
        channel, seq, cargo = read_cargo(arm_board)
        assert channel == 3 and len(cargo) == 5 + 14
        shtp_seq.append(seq)
        reports.append(cargo)
    assert shtp_seq == list(range(shtp_seq[0], shtp_seq[0] + 5))
    ids = [c[5] for c in reports]
    assert ids == [0x05] * 5 and all(c[0] == 0xFB for c in reports)
    rseq = [c[6] for c in reports]
    assert rseq == list(range(rseq[0], rseq[0] + 5))  # none missed: read within one period
    assert all(c[7] & 0x03 == 3 and c[8] == 0 and c[7] >> 2 == 0 for c in reports)  # accuracy high, delay 0
    truth = arm_board.truth()
    beta = math.radians(float(truth["bend_deg"][-1, 0]))
    alpha = math.radians(float(truth["direction_deg"][-1, 0]))
    assert beta > 0.3
    expected = np.array([-math.sin(beta / 2) * math.sin(alpha), math.sin(beta / 2) * math.cos(alpha), 0.0,
                         math.cos(beta / 2)])
    for c in reports:
        assert np.max(np.abs(q14(c[9:17]) - expected)) <= 2.0 / 16384
        assert struct.unpack_from("<h", c, 17)[0] == 0  # accuracy estimate (Q12 rad): no error configured
    # timebase reference: the report's age, in 100 us ticks, when it became the next to read (the
    # moment H_INTN would assert). At a 50 ms interval the reads outpace the reports however slow
    # the host is (the simulator runs free while the host waits on the line), so the drain empties
    # the queue. Reports then queue unread for 160 ms: the first was next at once (0); the second,
    # made at most 100 ms after the queue emptied, waited for the first to be read: at least 60 ms.
    send_cargo(arm_board, 2, 1, set_feature(0x05, 50_000))
    arm_board.wait_sim_time(0.06)
    assert len(drain(arm_board)) < 40  # the queue emptied
    arm_board.wait_sim_time(0.16)
    deltas = [struct.unpack_from("<i", c, 1)[0] for ch, _, c in drain(arm_board) if ch == 3]
    assert len(deltas) >= 3 and deltas[0] == 0 and deltas[1] >= 600 and min(deltas) >= 0


def test_interval_clamps_to_400_hz_and_game_rotation_vector_has_no_accuracy(arm_board) -> None:
    wait_booted(arm_board)
    send_cargo(arm_board, 2, 0, set_feature(0x08, 1000))
    _, _, resp = read_cargo(arm_board)
    assert resp[0] == 0xFC and resp[1] == 0x08 and struct.unpack_from("<I", resp, 5)[0] == 2500
    arm_board.wait_sim_time(0.004)
    channel, _, cargo = read_cargo(arm_board)
    assert channel == 3 and len(cargo) == 5 + 12 and cargo[5] == 0x08
    assert np.allclose(q14(cargo[9:17]), [0, 0, 0, 1], atol=1 / 16384)  # straight arm: identity
    send_cargo(arm_board, 2, 1, b"\xfe\x08")  # get feature request
    got = [c for c in drain(arm_board, limit=20) if c[0] == 2]
    assert got and got[-1][2][0] == 0xFC and struct.unpack_from("<I", got[-1][2], 5)[0] == 2500


def test_a_report_whose_header_was_read_survives_a_queue_overflow(arm_board) -> None:
    """The SparkFun read (header, then header + cargo) must get the cargo the header announced,
    even when reports keep coming while the host is between the two reads."""
    wait_booted(arm_board)
    send_cargo(arm_board, 2, 0, set_feature(0x05, 2500))
    read_cargo(arm_board)  # the set-feature response
    arm_board.wait_sim_time(0.004)
    status, raw = twi_read(arm_board, 4)
    assert status == 0
    length, _, channel, _ = header(raw)
    assert channel == 3
    arm_board.wait_sim_time(0.1)  # 40 reports at 400 Hz: more than the 16-cargo queue holds
    status, raw = twi_read(arm_board, length)
    assert status == 0
    assert header(raw)[:3] == (length, False, 3)
    first_report_seq = raw[4 + 6]  # cargo: 0xFB, timebase (4), report id, sequence
    later = [c for c in drain(arm_board) if c[0] == 3]
    assert later, "the queue kept reports after the overflow"
    gap = (later[0][2][6] - first_report_seq) % 256
    assert gap > 1  # reports behind the one being read were dropped, not the one being read


def test_reset_readvertises_and_loses_features(arm_board) -> None:
    wait_booted(arm_board)
    send_cargo(arm_board, 2, 0, set_feature(0x05, 5000))
    arm_board.wait_sim_time(0.02)
    assert any(c[0] == 3 for c in drain(arm_board))
    send_cargo(arm_board, 1, 0, b"\x01")  # executable channel: reset
    status, _ = twi_read(arm_board, 4)
    assert status == TWSR_SLA_R_NACK
    cargos = wait_booted(arm_board)
    assert [(c, s) for c, s, _ in cargos] == [(0, 0), (1, 0), (2, 0)]  # sequence numbers restart
    arm_board.wait_sim_time(0.05)
    assert read_cargo(arm_board) is None  # the rotation vector is off after the reset
    send_cargo(arm_board, 2, 0, b"\xf9\x00")
    _, _, pid = read_cargo(arm_board)
    assert pid[0] == 0xF8 and pid[1] == 2  # reset cause: internal reset
    assert arm_board.imu()["state"] == "ready"
    arm_board.imu(reset=True)  # a power cycle of the part
    wait_booted(arm_board)
    send_cargo(arm_board, 2, 0, b"\xf9\x00")
    assert read_cargo(arm_board)[2][1] == 1  # power-on reset


def test_initialize_command_turns_sensors_off_and_answers(arm_board) -> None:
    wait_booted(arm_board)
    send_cargo(arm_board, 2, 0, set_feature(0x05, 5000))
    read_cargo(arm_board)
    send_cargo(arm_board, 2, 1, bytes([0xF2, 7, 0x04, 1]) + bytes(8))  # command request: initialize, seq 7
    responses = [c for c in drain(arm_board) if c[0] == 2 and c[2][0] == 0xF1]
    assert responses and responses[-1][2][2] == 0x04 and responses[-1][2][3] == 7 and responses[-1][2][5] == 0
    arm_board.wait_sim_time(0.03)
    assert all(c[0] != 3 for c in drain(arm_board))


def test_nak_injection_and_the_ads1115_beside_it(arm_board) -> None:
    wait_booted(arm_board)
    arm_board.imu(nak=2)
    assert [twi_read(arm_board, 4)[0] for _ in range(3)] == [TWSR_SLA_R_NACK, TWSR_SLA_R_NACK, 0]
    assert arm_board.imu()["naks"] == 2
    # the ADS1115 at 0x48 answers on the same bus: pointer 1 (config), power-on value 0x8583
    assert twi_write(arm_board, b"\x01", addr=ADS) == 0
    status, raw = twi_read(arm_board, 2, addr=ADS)
    assert status == 0 and raw == b"\x85\x83"


def test_address_and_presence() -> None:
    board = open_board(channel_plants=ARM_PLANTS, params={"imu_address": 0x4A})
    try:
        board.wait_sim_time(BOOT_S + 0.02)
        assert twi_read(board, 4, addr=0x4B)[0] == TWSR_SLA_R_NACK
        assert twi_read(board, 4, addr=0x4A)[0] == 0
        board.set_params(None, imu_present=0)
        assert twi_read(board, 4, addr=0x4A)[0] == TWSR_SLA_R_NACK
        assert board.imu()["state"] == "absent"
    finally:
        board.close()
    plain = open_board()  # no arm: no IMU on the bus
    try:
        plain.wait_sim_time(BOOT_S + 0.02)
        assert twi_read(plain, 4)[0] == TWSR_SLA_R_NACK
    finally:
        plain.close()


def test_orientation_error_has_the_datasheet_rms() -> None:
    """3.5 deg RMS rotation error (datasheet fig. 6-12, rotation vector dynamic error), drawn as a
    wandering error; a short correlation time here makes 200 reports nearly independent."""
    board = open_board(channel_plants=ARM_PLANTS, params={"imu_noise_tau_s": 0.002})
    try:
        wait_booted(board)
        send_cargo(board, 2, 0, set_feature(0x05, 10_000))
        read_cargo(board)
        angles, accuracy = [], set()
        for _ in range(200):
            board.wait_sim_time(0.01)
            cargo = read_cargo(board)[2]
            q = q14(cargo[9:17])
            angles.append(2 * math.degrees(math.acos(min(1.0, abs(q[3]) / np.linalg.norm(q)))))
            accuracy.add(struct.unpack_from("<h", cargo, 17)[0])
        rms = math.sqrt(np.mean(np.square(angles)))
        assert 2.8 < rms < 4.2
        assert accuracy == {round(math.radians(3.5) * 4096)}
    finally:
        board.close()


def test_an_avr_reset_leaves_the_imu_running(arm_board) -> None:
    """The IMU is a separate part: the board's reset neither resets it nor stops its reports."""
    wait_booted(arm_board)
    send_cargo(arm_board, 2, 0, set_feature(0x05, 10_000))
    read_cargo(arm_board)
    arm_board.reset()
    assert arm_board.port_.read(2)[:1] == b"Z"
    arm_board.wait_sim_time(0.05)
    cargos = drain(arm_board, limit=10)
    assert cargos and all(c[0] == 3 and c[2][5] == 0x05 for c in cargos)
    assert arm_board.imu()["resets"] == 1
