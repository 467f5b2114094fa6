"""FANUC RMI driver against the loopback RMI emulator: real TCP sockets on 127.0.0.1."""

from __future__ import annotations

import socket
import time

import numpy as np
import pytest
from conftest import EMULATOR_Q0

from drivers.fanuc.client import RmiClient
from drivers.fanuc.driver import FanucRmiRobot
from drivers.fanuc.emulator import RmiEmulator
from drivers.fanuc.protocol import (
    MAX_OUTSTANDING_INSTRUCTIONS,
    RMIT_ERROR_BASE,
    JsonLineStream,
    RmiAlreadyConnectedError,
    RmiCommandError,
    RmiError,
    RmiHoldError,
    RmiNotRunningError,
    RmiPositionError,
    RmiProtocolError,
    RmiSequenceError,
    RmiServoOffError,
    RmiSystemFaultError,
    error_from_reply,
    rmit_error_id,
)
from drivers.tool_jog import jog_transform, pose_difference
from linecal_env.backend import ConnectionLostError, RobotFaultError, UnreachableError

pytestmark = [
    pytest.mark.filterwarnings("error::ResourceWarning", "error::pytest.PytestUnraisableExceptionWarning"),
    pytest.mark.usefixtures("no_leaked_rmi_threads"),
]

JOG = np.array([1.0, -2.0, 0.5, 0.01, -0.02, 0.015])


@pytest.fixture
def driver(fanuc, rmi_emulator):
    d = FanucRmiRobot(fanuc, "127.0.0.1", rmi_emulator.connect_port, keepalive_s=None, timeout_s=2.0)
    d.connect()
    yield d
    d.close()


def instructions(emulator: RmiEmulator) -> list[dict]:
    return [p for p in emulator.received if "Instruction" in p]


# -- connection and reads ----------------------------------------------------------------
def test_connect_moves_to_the_session_port_and_reports_the_version(fanuc, rmi_emulator):
    d = FanucRmiRobot(fanuc, "127.0.0.1", rmi_emulator.connect_port, keepalive_s=None)
    info = d.connect()
    try:
        assert d.client.connection.port == rmi_emulator.session_port != rmi_emulator.connect_port
        assert info.version.startswith("RMI 1.0")
        names = [next(iter(p.values())) for p in rmi_emulator.received]
        assert names[:2] == ["FRC_GetStatus", "FRC_Initialize"]
    finally:
        d.close()
    assert rmi_emulator.violations == []


def test_reads_match_the_controller(driver, fanuc_backend, fanuc):
    np.testing.assert_allclose(driver.read_joints(), EMULATOR_Q0, atol=np.radians(1e-5))  # 7 digits on the wire
    mm, rad = pose_difference(driver.read_tool_pose(), fanuc.fk(EMULATOR_Q0))
    assert mm < 1e-3 and rad < 1e-5  # float32 decimals: X ~ 2000 mm is sent to 1e-3 mm


def test_packets_are_crlf_json_with_a_known_first_key(driver, rmi_emulator):
    driver.read_joints()
    driver.jog_tool(JOG)
    assert rmi_emulator.received and rmi_emulator.violations == []
    for packet in rmi_emulator.received:
        assert next(iter(packet)) in ("Communication", "Command", "Instruction")


def test_a_second_client_is_refused(driver, fanuc, rmi_emulator):
    other = FanucRmiRobot(fanuc, "127.0.0.1", rmi_emulator.connect_port, keepalive_s=None)
    with pytest.raises(RmiAlreadyConnectedError) as err:
        other.connect()
    assert isinstance(err.value, ConnectionLostError) and err.value.rmit == 26
    other.close()
    driver.read_joints()  # the first session is unaffected


def test_connect_to_nothing_is_a_connection_error(fanuc):
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]  # closed again: nobody listens there
    d = FanucRmiRobot(fanuc, "127.0.0.1", port, keepalive_s=None, timeout_s=0.5)
    with pytest.raises(ConnectionLostError, match="cannot connect"):
        d.connect()
    d.close()


# -- motion ------------------------------------------------------------------------------
def test_tool_jog_is_a_fine_linear_relative_reaching_t_times_d(driver, rmi_emulator, fanuc):
    rng = np.random.default_rng(3)
    for _ in range(4):
        delta = np.concatenate([rng.uniform(-3, 3, 3), rng.uniform(-0.03, 0.03, 3)])
        before = driver.read_tool_pose()
        driver.jog_tool(delta)
        mm, rad = pose_difference(driver.read_tool_pose(), before @ jog_transform(delta))
        assert mm < 2e-3 and rad < 1e-5  # both poses are read as float32 decimals (7 digits)
    sent = instructions(rmi_emulator)[-1]
    assert sent["Instruction"] == "FRC_LinearRelative"
    assert (sent["TermType"], sent["TermValue"], sent["SpeedType"]) == ("FINE", 0, "mmSec")
    assert sent["Configuration"]["UToolNumber"] == 1 and sent["Configuration"]["UFrameNumber"] == 0
    assert set(sent["Position"]) >= {"X", "Y", "Z", "W", "P", "R"}


def test_move_joints_is_a_joint_motion_in_degrees(driver, fanuc_backend):
    target = EMULATOR_Q0 + np.radians([1, -2, 3, -4, 5, -6])
    driver.move_joints(target)
    np.testing.assert_allclose(fanuc_backend.joints(), target, atol=np.radians(1e-4))


def test_sequence_ids_start_at_one_and_restart_after_initialize(driver, rmi_emulator):
    for _ in range(3):
        driver.jog_tool(JOG / 10)
    driver.clear_fault()  # FRC_Abort, FRC_Reset, FRC_Initialize
    driver.jog_tool(JOG / 10)
    assert [p["SequenceID"] for p in instructions(rmi_emulator)] == [1, 2, 3, 1]


def test_never_more_than_eight_outstanding(fanuc, fanuc_backend):
    with RmiEmulator(fanuc_backend, move_duration_s=0.004) as emu:
        client = RmiClient("127.0.0.1", emu.connect_port, keepalive_s=None)
        client.connect()
        client.initialize()
        packet = {"Instruction": "FRC_JointMotionJRep", "SpeedType": "Percent", "Speed": 10, "TermType": "FINE",
                  "TermValue": 0}
        targets = [np.degrees(EMULATOR_Q0) + 0.1 * k for k in range(20)]
        replies = client.run_instructions(
            [{**packet, "JointAngle": {f"J{i + 1}": float(t[i]) for i in range(6)}} for t in targets]
        )
        client.close()
        assert len(replies) == 20 and [r["SequenceID"] for r in replies] == list(range(1, 21))
        # the window is used (pipelined) but never exceeded, on either side of the socket
        assert emu.max_outstanding == client.max_outstanding_seen == MAX_OUTSTANDING_INSTRUCTIONS
        assert emu.violations == []
        np.testing.assert_allclose(np.degrees(fanuc_backend.joints()), targets[-1], atol=1e-9)


def test_the_emulator_refuses_a_ninth_outstanding_instruction(fanuc_backend):
    """The check the client must never trip: the 9th unanswered instruction gets RMIT-028."""
    with RmiEmulator(fanuc_backend, move_duration_s=0.2) as emu:
        client = RmiClient("127.0.0.1", emu.connect_port, keepalive_s=None)
        client.connect()
        client.initialize()
        stream: JsonLineStream = client._stream
        angles = {f"J{i + 1}": float(a) for i, a in enumerate(np.degrees(EMULATOR_Q0))}
        for seq in range(1, 10):
            stream.send({"Instruction": "FRC_JointMotionJRep", "SequenceID": seq, "JointAngle": angles,
                         "SpeedType": "Percent", "Speed": 10, "TermType": "FINE", "TermValue": 0})
        refusal = stream.receive(time.monotonic() + 1.0)
        client.close()
    assert refusal["SequenceID"] == 9 and refusal["ErrorID"] == rmit_error_id(28)
    assert any("outstanding" in v for v in emu.violations)


# -- sequence errors ---------------------------------------------------------------------
def test_sequence_gap_is_recovered_and_the_jog_runs_once(driver, rmi_emulator, fanuc_backend):
    before = driver.read_tool_pose()
    moves = fanuc_backend.moves
    rmi_emulator.faults.sequence_gap = 5
    driver.jog_tool(JOG)
    assert fanuc_backend.moves == moves + 1
    mm, rad = pose_difference(driver.read_tool_pose(), before @ jog_transform(JOG))
    assert mm < 2e-3 and rad < 1e-5  # the controller's pose is read to 7 digits
    names = [next(iter(p.values())) for p in rmi_emulator.received]
    refused = names.index("FRC_LinearRelative")
    assert names[refused + 1 : refused + 4] == ["FRC_GetStatus", "FRC_Reset", "FRC_LinearRelative"]
    seqs = [p["SequenceID"] for p in instructions(rmi_emulator)]
    assert seqs == [1, 6]  # resent with the controller's NextSequenceID
    driver.jog_tool(-JOG)
    assert [p["SequenceID"] for p in instructions(rmi_emulator)][-1] == 7


def test_sequence_gap_in_a_pipelined_batch_executes_each_instruction_once(fanuc_backend):
    with RmiEmulator(fanuc_backend, move_duration_s=0.003) as emu:
        client = RmiClient("127.0.0.1", emu.connect_port, keepalive_s=None)
        client.connect()
        client.initialize()
        base = {"Instruction": "FRC_JointMotionJRep", "SpeedType": "Percent", "Speed": 10, "TermType": "FINE",
                "TermValue": 0}
        targets = [np.degrees(EMULATOR_Q0) + 0.05 * k for k in range(1, 13)]
        packets = [{**base, "JointAngle": {f"J{i + 1}": float(t[i]) for i in range(6)}} for t in targets]
        client.run_instructions(packets[:3])
        emu.faults.sequence_gap = 2
        moves = fanuc_backend.moves
        replies = client.run_instructions(packets[3:])
        client.close()
    assert len(replies) == 9 and all(r["ErrorID"] == 0 for r in replies)
    assert fanuc_backend.moves == moves + 9
    np.testing.assert_allclose(np.degrees(fanuc_backend.joints()), targets[-1], atol=1e-9)


def test_sequence_error_without_recovery_raises(driver, rmi_emulator):
    rmi_emulator.faults.sequence_gap = 1
    with pytest.raises(RmiSequenceError) as err:
        driver.client.run_instructions([{"Instruction": "FRC_JointMotionJRep", "JointAngle":
                                         {f"J{i}": 0.0 for i in range(1, 7)}, "SpeedType": "Percent",
                                         "Speed": 10, "TermType": "FINE", "TermValue": 0}], recover=False)
    assert err.value.rmit == 29 and isinstance(err.value, RobotFaultError)
    assert driver.status().ready is False  # HOLD
    with pytest.raises(RmiHoldError):
        driver.jog_tool(JOG)
    driver.clear_fault()
    driver.jog_tool(JOG)


# -- error mapping -----------------------------------------------------------------------
@pytest.mark.parametrize(
    "rmit, cls, base",
    [
        (7, RmiServoOffError, RobotFaultError),
        (9, RmiNotRunningError, RmiError),
        (24, RmiHoldError, RobotFaultError),
        (29, RmiSequenceError, RobotFaultError),
        (36, RmiPositionError, UnreachableError),
        (26, RmiAlreadyConnectedError, ConnectionLostError),
        (13, RmiCommandError, RmiError),
        (999, RmiCommandError, RmiError),
    ],
)
def test_error_ids_map_to_named_exceptions(rmit, cls, base):
    error = error_from_reply({"Command": "FRC_ReadJointAngles", "ErrorID": RMIT_ERROR_BASE + rmit})
    assert type(error) is cls and isinstance(error, base) and error.rmit == rmit
    assert f"RMIT-{rmit:03d}" in str(error) and str(RMIT_ERROR_BASE + rmit) in str(error)


def test_an_error_reply_from_the_controller_raises_its_class(driver, rmi_emulator):
    rmi_emulator.faults.error_replies["FRC_ReadJointAngles"] = [rmit_error_id(7)]
    with pytest.raises(RmiServoOffError, match="RMIT-007 Controller servo is off"):
        driver.read_joints()
    driver.read_joints()  # one-shot


def test_servo_off_refuses_motion_and_shows_in_status(driver, rmi_emulator, fanuc_backend):
    rmi_emulator.faults.servo_off = True
    with pytest.raises(RmiServoOffError):
        driver.jog_tool(JOG)
    np.testing.assert_allclose(fanuc_backend.joints(), EMULATOR_Q0)
    status = driver.status()
    assert not status.ready and any("servo" in p for p in status.problems)


def test_unreachable_target_raises_unreachable(driver, fanuc_backend):
    with pytest.raises(RmiPositionError) as err:
        driver.jog_tool(np.array([0.0, 9000.0, 0.0, 0.0, 0.0, 0.0]))
    assert isinstance(err.value, UnreachableError)
    np.testing.assert_allclose(fanuc_backend.joints(), EMULATOR_Q0)


def test_system_fault_during_a_move_raises_robot_fault(driver, rmi_emulator):
    rmi_emulator.faults.alarm_next_move = True
    with pytest.raises(RmiSystemFaultError, match="FRC_SystemFault"):
        driver.jog_tool(JOG)
    driver.clear_fault()
    driver.jog_tool(JOG)


def test_speed_override(driver, rmi_emulator):
    driver.set_speed_override(40)
    assert driver.status().speed_override == 40
    with pytest.raises(ValueError):
        driver.set_speed_override(0)
    with pytest.raises(RmiCommandError, match="RMIT-005"):
        driver.client.command("FRC_SetOverRide", Value=150)


# -- broken links and bytes ------------------------------------------------------------
def test_disconnect_mid_move(driver, rmi_emulator, fanuc_backend):
    rmi_emulator.faults.disconnect_mid_move = 0.5
    before = fanuc_backend.tool_pose()
    with pytest.raises(ConnectionLostError):
        driver.jog_tool(np.array([4.0, 0.0, 0.0, 0.0, 0.0, 0.0]))
    assert not driver.client.connected
    moved, _ = pose_difference(fanuc_backend.tool_pose(), before)
    assert 1.5 < moved < 2.5  # half of the move happened before the cable went
    with pytest.raises(ConnectionLostError, match="not connected"):
        driver.read_joints()
    deadline = time.monotonic() + 2.0
    while rmi_emulator.connected and time.monotonic() < deadline:
        time.sleep(0.005)
    driver.clear_fault()  # reconnects, aborts, resets, initialises
    driver.jog_tool(JOG)


def test_replies_split_into_tiny_segments_are_reassembled(driver, rmi_emulator, fanuc_backend):
    rmi_emulator.faults.split_replies = True
    np.testing.assert_allclose(driver.read_joints(), EMULATOR_Q0, atol=1e-12)
    driver.jog_tool(JOG)


def test_a_malformed_reply_is_a_protocol_error_and_the_link_is_dropped(driver, rmi_emulator):
    rmi_emulator.faults.malformed_next_reply = True
    with pytest.raises(RmiProtocolError, match="malformed"):
        driver.read_joints()
    assert not driver.client.connected
    deadline = time.monotonic() + 2.0
    while rmi_emulator.connected and time.monotonic() < deadline:
        time.sleep(0.005)
    driver.clear_fault()
    np.testing.assert_allclose(driver.read_joints(), EMULATOR_Q0, atol=1e-12)


def test_the_emulator_answers_malformed_and_unknown_packets(driver):
    stream: JsonLineStream = driver.client._stream
    stream.sock.sendall(b'{"Command": "FRC_Get\r\n')
    reply = stream.receive(time.monotonic() + 1.0)
    assert reply == {"Command": "Unknown", "ErrorID": rmit_error_id(13)}
    stream.send({"Command": "FRC_MakeCoffee"})
    assert stream.receive(time.monotonic() + 1.0)["Command"] == "Unknown"


def test_json_line_stream_handles_partial_and_joined_packets():
    a, b = socket.socketpair()
    with a, b:
        stream = JsonLineStream(b, "pair")
        a.sendall(b'{"Command": "FRC_GetStatus", "Err')
        a.sendall(b'orID": 0}\r\n{"Instruction": "FRC_LinearRelative", "SequenceID": 3, "ErrorID": 0}\r\n')
        first = stream.receive(time.monotonic() + 1.0)
        second = stream.receive(time.monotonic() + 1.0)
        assert first == {"Command": "FRC_GetStatus", "ErrorID": 0} and second["SequenceID"] == 3
        a.sendall(b"[1, 2]\r\n")
        with pytest.raises(RmiProtocolError, match="Communication/Command/Instruction"):
            stream.receive(time.monotonic() + 1.0)
        with pytest.raises(ConnectionLostError, match="no reply in time"):
            stream.receive(time.monotonic() + 0.05)


# -- idle timeout and keep-alive ---------------------------------------------------------
def test_keepalive_keeps_an_idle_session_open(fanuc, fanuc_backend):
    with RmiEmulator(fanuc_backend, idle_timeout_s=0.3) as emu:
        d = FanucRmiRobot(fanuc, "127.0.0.1", emu.connect_port, keepalive_s=0.1)
        d.connect()
        time.sleep(0.8)
        np.testing.assert_allclose(d.read_joints(), EMULATOR_Q0, atol=1e-12)
        assert emu.terminated_idle == 0 and d.client.keepalives_sent >= 3
        d.close()


def test_without_keepalive_the_idle_session_is_terminated(fanuc, fanuc_backend):
    with RmiEmulator(fanuc_backend, idle_timeout_s=0.2) as emu:
        d = FanucRmiRobot(fanuc, "127.0.0.1", emu.connect_port, keepalive_s=None)
        d.connect()
        time.sleep(0.4)
        with pytest.raises(ConnectionLostError, match="FRC_Terminate"):
            d.read_joints()
        assert emu.terminated_idle == 1
        d.close()


def test_keepalive_must_be_shorter_than_the_controller_timeout(fanuc):
    with pytest.raises(ValueError, match="keepalive_s"):
        RmiClient("127.0.0.1", keepalive_s=3600.0)


# -- shutdown ----------------------------------------------------------------------------
def test_close_aborts_and_disconnects(fanuc, rmi_emulator):
    d = FanucRmiRobot(fanuc, "127.0.0.1", rmi_emulator.connect_port, keepalive_s=60.0)
    d.connect()
    d.close()
    d.close()  # twice is safe
    assert [next(iter(p.values())) for p in rmi_emulator.received[-2:]] == ["FRC_Abort", "FRC_Disconnect"]
    deadline = time.monotonic() + 2.0
    while rmi_emulator.connected and time.monotonic() < deadline:
        time.sleep(0.005)
    assert not rmi_emulator.connected


def test_an_unknown_command_raises_a_command_error(driver):
    with pytest.raises(RmiCommandError, match="RMIT-013"):
        driver.client.command("FRC_MakeCoffee")
    driver.read_joints()  # the session goes on
