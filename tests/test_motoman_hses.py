"""Yaskawa HSES driver against the loopback HSES emulator: real UDP sockets on 127.0.0.1."""

from __future__ import annotations

import socket
import struct
import time

import numpy as np
import pytest
from conftest import EMULATOR_Q0, HSES_PULSES_PER_DEGREE

from drivers.motoman.client import HsesClient
from drivers.motoman.driver import MotomanHsesRobot
from drivers.motoman.emulator import HsesEmulator
from drivers.motoman.protocol import (
    CMD_MOVE_CARTESIAN,
    CMD_MOVE_PULSE,
    CMD_POSITION,
    CMD_STATUS,
    COORD_TOOL,
    MAX_PAYLOAD,
    MOVE_LINEAR_INCREMENTAL,
    SPEED_V,
    SPEED_VR,
    HsesAlarmError,
    HsesBusyError,
    HsesCommandError,
    HsesHoldError,
    HsesProtocolError,
    HsesRangeError,
    HsesRemoteNotSetError,
    HsesServoOffError,
    HsesTimeoutError,
    hses_error,
    pack_reply,
    pack_request,
    unpack_reply,
)
from drivers.tool_jog import jog_transform, pose_difference
from linecal_env import load_robot
from linecal_env.backend import ConnectionLostError, RobotFaultError, UnreachableError

pytestmark = [
    pytest.mark.filterwarnings("error::ResourceWarning", "error::pytest.PytestUnraisableExceptionWarning"),
    pytest.mark.usefixtures("no_leaked_hses_threads"),
]

JOG = np.array([1.0, -2.0, 0.5, 0.01, -0.02, 0.015])
# pose tolerance: the packets carry 0.001 mm and 0.0001 deg
MM_TOL, RAD_TOL = 5e-3, np.radians(3e-4)


@pytest.fixture
def driver(motoman, hses_emulator):
    d = MotomanHsesRobot(motoman, "127.0.0.1", hses_emulator.port, timeout_s=0.1, retries=3, poll_s=0.005)
    d.connect()
    yield d
    d.close()


def sent(emulator: HsesEmulator, command: int):
    return [r for r in emulator.received if r.command == command]


# -- packet layout -----------------------------------------------------------------------
def test_request_header_layout_byte_by_byte():
    packet = pack_request(0x2A, 0x75, 101, 0, 0x01, b"\x01\x02")
    expected = (
        b"YERC" + b"\x20\x00" + b"\x02\x00" + b"\x03" + b"\x01" + b"\x00" + b"\x2a"
        + b"\x00\x00\x00\x00" + b"99999999" + b"\x75\x00" + b"\x65\x00" + b"\x00" + b"\x01" + b"\x00\x00"
        + b"\x01\x02"
    )
    assert packet == expected and len(packet) == 34


def test_reply_header_layout_and_parsing():
    reply = pack_reply(7, 0x10, status=0x1F, added_status=0x2100)
    assert reply[:4] == b"YERC" and reply[10] == 1 and reply[11] == 7
    assert struct.unpack_from("<I", reply, 12)[0] == 0x80000000 and reply[16:24] == b"99999999"
    assert reply[24] == 0x90 and reply[25] == 0x1F and reply[26] == 1
    assert struct.unpack_from("<H", reply, 28)[0] == 0x2100
    parsed = unpack_reply(reply)
    assert (parsed.request_id, parsed.status, parsed.added_status, parsed.service) == (7, 0x1F, 0x2100, 0x90)


@pytest.mark.parametrize(
    "mangle, message",
    [
        (lambda p: b"YERK" + p[4:], "identifier"),
        (lambda p: p[:20], "shorter than the 32-byte header"),
        (lambda p: p[:4] + b"\x21\x00" + p[6:], "header size"),
        (lambda p: p + b"\x00", "data size"),
        (lambda p: p[:10] + b"\x00" + p[11:], "ACK"),
        (lambda p: p[:12] + b"\x00\x00\x00\x00" + p[16:], "block number"),
    ],
)
def test_malformed_replies_are_rejected(mangle, message):
    with pytest.raises(HsesProtocolError, match=message):
        unpack_reply(mangle(pack_reply(1, 0x01, payload=b"\x00" * 8)))


def test_payload_limit():
    pack_request(1, 0x7F, 1, 0, 0x02, b"\x00" * MAX_PAYLOAD)
    with pytest.raises(ValueError, match="479"):
        pack_request(1, 0x7F, 1, 0, 0x02, b"\x00" * (MAX_PAYLOAD + 1))


def test_missing_pulses_per_degree_is_a_clear_error():
    with pytest.raises(ValueError, match=r"pulses_per_degree.*configs/robots"):
        MotomanHsesRobot(load_robot("motoman_mh180"), "127.0.0.1")


# -- reads -------------------------------------------------------------------------------
def test_reads_status_pulses_and_cartesian(driver, motoman):
    status = driver.status()
    assert status.ready and status.raw["servo_on"] and status.raw["command_remote"]
    pulses = driver.read_pulses()
    np.testing.assert_array_equal(pulses[:6], np.rint(np.degrees(EMULATOR_Q0) * HSES_PULSES_PER_DEGREE))
    np.testing.assert_allclose(driver.read_joints(), EMULATOR_Q0, atol=np.radians(0.5 / HSES_PULSES_PER_DEGREE.min()))
    mm, rad = pose_difference(driver.read_tool_pose(), motoman.fk(EMULATOR_Q0))
    assert mm < MM_TOL and rad < RAD_TOL


def test_request_ids_increase_and_wrap(driver, hses_emulator):
    for _ in range(260):
        driver.client.request(CMD_STATUS, 1, 0, 0x01)
    ids = [r.request_id for r in sent(hses_emulator, CMD_STATUS)]
    steps = np.diff(ids) % 256
    assert np.all(steps == 1) and max(ids) == 255 and 0 in ids


# -- motion ------------------------------------------------------------------------------
def test_tool_jog_is_a_linear_increment_in_tool_coordinates(driver, hses_emulator):
    before = driver.read_tool_pose()
    driver.jog_tool(JOG)
    mm, rad = pose_difference(driver.read_tool_pose(), before @ jog_transform(JOG))
    assert mm < MM_TOL and rad < RAD_TOL
    move = sent(hses_emulator, CMD_MOVE_CARTESIAN)[-1]
    assert (move.instance, move.attribute, move.service) == (MOVE_LINEAR_INCREMENTAL, 1, 0x02)
    words = struct.unpack("<5I6i6I9i", move.payload)
    assert words[0] == 1 and words[2] == SPEED_V and words[3] == 500 and words[4] == COORD_TOOL
    assert words[5:8] == (1000, -2000, 500)  # 0.001 mm
    assert words[8:11] == tuple(int(round(np.degrees(a) * 1e4)) for a in JOG[3:])  # 0.0001 deg


def test_pure_rotation_uses_angular_speed_and_the_override_scales_it(driver, hses_emulator):
    driver.set_speed_override(50)
    driver.jog_tool(np.array([0, 0, 0, 0.0, 0.0, 0.01]))
    words = struct.unpack("<5I6i6I9i", sent(hses_emulator, CMD_MOVE_CARTESIAN)[-1].payload)
    assert words[2] == SPEED_VR and words[3] == 50  # 10 deg/s at 50 % in 0.1 deg/s


def test_move_joints_is_a_pulse_move(driver, motoman_backend, hses_emulator):
    target = EMULATOR_Q0 + np.radians([1, -2, 3, -4, 5, -6])
    driver.move_joints(target)
    np.testing.assert_allclose(motoman_backend.joints(), target, atol=np.radians(0.5 / HSES_PULSES_PER_DEGREE.min()))
    words = struct.unpack("<4I8iI9i", sent(hses_emulator, CMD_MOVE_PULSE)[-1].payload)
    assert words[2] == 0 and words[3] == 1000  # 10 % in 0.01 %
    assert words[4:10] == tuple(np.rint(np.degrees(target) * HSES_PULSES_PER_DEGREE).astype(int))


def test_the_driver_waits_until_the_robot_stopped(motoman, motoman_backend):
    with HsesEmulator(motoman_backend, move_duration_s=0.15) as emu:
        d = MotomanHsesRobot(motoman, "127.0.0.1", emu.port, timeout_s=0.1, poll_s=0.005)
        d.connect()
        t0 = time.monotonic()
        d.jog_tool(JOG)
        assert time.monotonic() - t0 >= 0.15 and not emu.running
        d.close()


# -- lost packets ------------------------------------------------------------------------
def test_lost_requests_are_retried(driver, hses_emulator):
    hses_emulator.faults.drop_requests = 2
    np.testing.assert_allclose(driver.read_joints(), EMULATOR_Q0, atol=1e-3)
    assert driver.client.retransmissions == 2


def test_too_many_lost_requests_time_out(driver, hses_emulator):
    hses_emulator.faults.drop_requests = 10
    with pytest.raises(HsesTimeoutError, match="after 4 attempt") as err:
        driver.read_joints()
    assert isinstance(err.value, ConnectionLostError)


def test_a_lost_move_reply_does_not_move_twice(driver, hses_emulator):
    before = driver.read_tool_pose()
    hses_emulator.faults.drop_replies = 1
    driver.jog_tool(JOG)
    assert hses_emulator.moves_started == 1
    mm, rad = pose_difference(driver.read_tool_pose(), before @ jog_transform(JOG))
    assert mm < MM_TOL and rad < RAD_TOL


def test_a_lost_move_request_is_resent_once_it_is_clear_nothing_moved(driver, hses_emulator):
    before = driver.read_tool_pose()
    hses_emulator.faults.drop_commands[CMD_MOVE_CARTESIAN] = 1
    driver.jog_tool(JOG)
    # the lost request never reached the controller; the resent one did, and ran once
    assert hses_emulator.moves_started == 1 and len(sent(hses_emulator, CMD_MOVE_CARTESIAN)) == 1
    mm, rad = pose_difference(driver.read_tool_pose(), before @ jog_transform(JOG))
    assert mm < MM_TOL and rad < RAD_TOL


def test_stale_and_corrupt_replies_are_ignored(driver, hses_emulator):
    hses_emulator.faults.stale_reply_first = True
    np.testing.assert_allclose(driver.read_joints(), EMULATOR_Q0, atol=1e-3)
    for kind in ("identifier", "short", "size", "ack", "request_id"):
        hses_emulator.faults.corrupt_next_reply = kind
        np.testing.assert_allclose(driver.read_joints(), EMULATOR_Q0, atol=1e-3)
    assert driver.client.retransmissions == 5  # each corrupt reply cost one resend


def test_silence_mid_move_is_a_lost_connection(driver, hses_emulator, motoman_backend):
    hses_emulator.faults.silent_after_next_move = True
    with pytest.raises(ConnectionLostError):
        driver.jog_tool(JOG)
    assert hses_emulator.moves_started == 1


def test_nobody_listening_times_out(motoman):
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    d = MotomanHsesRobot(motoman, "127.0.0.1", port, timeout_s=0.05, retries=1)
    with pytest.raises(HsesTimeoutError):
        d.connect()
    d.close()


# -- refusals and faults -----------------------------------------------------------------
@pytest.mark.parametrize(
    "code, cls, base",
    [
        (0x2100, HsesRemoteNotSetError, RobotFaultError),
        (0x2070, HsesServoOffError, RobotFaultError),
        (0x3450, HsesServoOffError, RobotFaultError),
        (0x2050, HsesHoldError, RobotFaultError),
        (0x2060, HsesAlarmError, RobotFaultError),
        (0x2010, HsesBusyError, HsesBusyError),
        (0xB004, HsesRangeError, UnreachableError),
        (0xE4A6, HsesCommandError, HsesCommandError),
    ],
)
def test_added_status_codes_map_to_named_exceptions(code, cls, base):
    error = hses_error(0x8A, 0x1F, code)
    assert type(error) is cls and isinstance(error, base) and f"{code:04X}" in str(error)


def test_status_without_added_status_is_explained():
    assert "not defined" in str(hses_error(0x99, 0x08, 0))


def test_remote_off_refuses_motion_with_2100(driver, hses_emulator, motoman_backend):
    hses_emulator.faults.remote_off = True
    with pytest.raises(HsesRemoteNotSetError, match="command remote not set"):
        driver.jog_tool(JOG)
    assert hses_emulator.moves_started == 0
    assert any("remote" in p for p in driver.status().problems)


def test_servo_off_refuses_motion_and_cannot_be_switched_on(driver, hses_emulator):
    hses_emulator.faults.servo_off = True
    with pytest.raises(HsesServoOffError, match="2070"):
        driver.jog_tool(JOG)
    with pytest.raises(HsesServoOffError, match="3450"):
        driver.clear_fault()
    hses_emulator.faults.servo_off = False
    driver.clear_fault()
    driver.jog_tool(JOG)


def test_hold_refuses_motion_until_cleared(driver, hses_emulator):
    driver.set_hold(True)
    with pytest.raises(HsesHoldError, match="2050"):
        driver.jog_tool(JOG)
    driver.clear_fault()
    driver.jog_tool(JOG)


def test_an_alarm_during_the_move_is_a_robot_fault(driver, hses_emulator, motoman_backend):
    with pytest.raises(RobotFaultError, match="alarm"):
        driver.jog_tool(np.array([0.0, 9000.0, 0.0, 0.0, 0.0, 0.0]))  # out of reach
    np.testing.assert_allclose(motoman_backend.joints(), EMULATOR_Q0)
    with pytest.raises(HsesAlarmError):
        driver.jog_tool(JOG)
    driver.clear_fault()
    driver.jog_tool(JOG)


def test_injected_added_status_is_raised(driver, hses_emulator):
    hses_emulator.faults.added_status[CMD_POSITION] = [0xB004]
    with pytest.raises(HsesRangeError):
        driver.read_joints()


# -- the emulator's own checks -----------------------------------------------------------
@pytest.mark.parametrize(
    "mangle, code",
    [
        (lambda p: b"ABCD" + p[4:], 0xE4A6),
        (lambda p: p[:4] + b"\x10\x00" + p[6:], 0xE4A5),
        (lambda p: p + b"\x00\x00", 0xE4A7),
        (lambda p: p[:10] + b"\x01" + p[11:], 0xE4A2),
        (lambda p: p[:9] + b"\x02" + p[10:], 0xE4A3),
    ],
)
def test_the_emulator_answers_malformed_requests_with_format_errors(hses_emulator, mangle, code):
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.settimeout(1.0)
        s.sendto(mangle(pack_request(9, CMD_STATUS, 1, 0, 0x01)), ("127.0.0.1", hses_emulator.port))
        reply = unpack_reply(s.recv(2048))
    assert (reply.request_id, reply.status, reply.added_status) == (9, 0x1F, code)
    assert hses_emulator.violations


def test_the_emulator_answers_unknown_commands_and_instances(hses_emulator):
    client = HsesClient("127.0.0.1", hses_emulator.port, timeout_s=0.2, retries=0)
    client.open()
    try:
        with pytest.raises(HsesCommandError, match="0x08"):
            client.request(0x99, 1, 0, 0x01)
        with pytest.raises(HsesCommandError, match="0x28"):
            client.request(CMD_POSITION, 7, 0, 0x01)
        with pytest.raises(HsesCommandError, match="B003"):
            client.request(CMD_MOVE_CARTESIAN, 3, 1, 0x02, b"\x00" * 100)
    finally:
        client.close()


def test_the_emulator_records_wrong_reserved_fields(hses_emulator):
    packet = pack_request(4, CMD_STATUS, 1, 0, 0x01)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.settimeout(1.0)
        s.sendto(packet[:16] + b"12345678" + packet[24:], ("127.0.0.1", hses_emulator.port))
        reply = unpack_reply(s.recv(2048))
    assert reply.status == 0 and any("99999999" in v for v in hses_emulator.violations)
