"""A back stop passed without stopping (BlendedBackStop): the target is still reached from below,
one move's overhead is saved, and the safety envelope judges both legs first; on the simulated
cell, through FANUC RMI's CNT to the emulator, in a night and in `linecal plan`'s robot time."""

from __future__ import annotations

import json

import numpy as np
import pytest

from drivers.cameras import ReplayCamera
from drivers.fanuc.driver import FanucRmiRobot
from drivers.fanuc.emulator import RmiEmulator
from drivers.real_backend import RealBackend
from drivers.safety import SafeBackend, SafetyEnvelope
from drivers.sim.pybullet_cell import PyBulletCell
from linecal_env.backend import SafetyError
from linecal_env.env.vector import LineCalVectorEnv

BACK = np.radians(0.25)
QUIET = {"readings": {"mode": "analytic"}, "motion": {"repeatability_deg": [0.0] * 6}}


@pytest.fixture
def cell():
    c = PyBulletCell("default", QUIET)
    yield c
    c.close()


def _approaches(backend, cell, blend: bool, steps_deg=(0.5, -0.7, 0.3, -0.2)) -> tuple[float, int, np.ndarray]:
    """Approach the nominal pose shifted by each of ``steps_deg`` on every joint; (robot time s,
    moves, the arm's true joints at the end)."""
    cell.blend_back_stop(blend)
    q0, t0, moves = cell.nominal_joints, cell.time, cell.moves
    for step in steps_deg:
        backend.approach_joints(q0 + np.radians(step), BACK)
    return cell.time - t0, cell.moves - moves, cell.true_joints()


def test_a_blended_back_stop_saves_one_overhead_and_keeps_the_side(cell):
    safe = SafeBackend(cell, SafetyEnvelope(allow_motion=True))
    stopped = _approaches(safe, cell, blend=False)
    cell.reset(seed=0)
    blended = _approaches(safe, cell, blend=True)
    overhead = cell.timing.overhead_s
    assert stopped[0] - blended[0] == pytest.approx(4 * overhead, abs=1e-9)
    assert (stopped[1], blended[1]) == (8, 4)
    # both reached the last target from below: the arm lags the motor by half the play on every joint
    np.testing.assert_allclose(blended[2], stopped[2], atol=1e-12)
    np.testing.assert_allclose(cell.backlash.offset, -0.5 * cell.backlash.play, atol=1e-15)


def test_the_envelope_judges_the_back_leg_before_a_blended_move(cell):
    safe = SafeBackend(cell, SafetyEnvelope(allow_motion=True))
    cell.blend_back_stop(True)
    lo = cell.robot.joint_limits[:, 0]
    q = cell.nominal_joints.copy()
    q[1] = lo[1] + 0.5 * BACK  # the target inside the limits, its back stop below them
    moves = cell.moves
    with pytest.raises(SafetyError, match="back position"):
        safe.approach_joints(q, BACK)
    assert cell.moves == moves


def _replay_cameras(folder) -> tuple[ReplayCamera, ReplayCamera]:
    import cv2

    for slot in (1, 2):
        (folder / f"cam{slot}").mkdir()
        cv2.imwrite(str(folder / f"cam{slot}" / "a.png"), np.full((16, 16), 10 * slot, np.uint8))
    return ReplayCamera(1, folder / "cam1"), ReplayCamera(2, folder / "cam2")


def test_fanuc_rmi_blends_with_cnt_and_the_emulated_cell_passes_through(cell, tmp_path):
    cell.blend_back_stop(False)  # the emulator's cell blends when told CNT, whatever a reader chose
    with RmiEmulator(cell, move_duration_s=0.05) as emulator:
        driver = FanucRmiRobot(cell.robot, "127.0.0.1", emulator.connect_port, keepalive_s=None)
        backend = RealBackend(driver, _replay_cameras(tmp_path))
        backend.connect()
        try:
            safe = SafeBackend(backend, SafetyEnvelope(allow_motion=True))
            q = cell.nominal_joints + np.radians(0.4)
            times = []
            for blend in (False, True):
                backend.blend_back_stop(blend)
                assert backend.blends_back_stop() is blend
                moves, t0 = cell.moves, cell.time
                safe.approach_joints(q - np.radians(0.6 * blend), BACK)
                times.append((cell.moves - moves, cell.time - t0))
            # a relative joint motion blends too, relative to the passed CNT target
            via = cell.nominal_joints - np.radians(0.3)
            relative = {**driver._joint_motion(np.radians([0.1] * 6), "FINE"), "Instruction": "FRC_JointRelativeJRep"}
            moves = cell.moves
            driver.client.run_instructions([driver._joint_motion(via, "CNT"), relative])
            assert cell.moves - moves == 1
            np.testing.assert_allclose(cell.joints(), via + np.radians(0.1), atol=1e-6)
        finally:
            backend.close()
    sent = [p for p in emulator.received if p.get("Instruction") == "FRC_JointMotionJRep"][:4]
    assert [p["TermType"] for p in sent] == ["FINE", "FINE", "CNT", "FINE"]
    assert sent[2]["TermValue"] > 0
    assert times[0][0] == 2 and times[1][0] == 1  # the emulated cell stopped once for the blended approach
    np.testing.assert_allclose(cell.backlash.offset, -0.5 * cell.backlash.play, atol=1e-15)


def test_a_driver_that_cannot_blend_stops_at_the_back_stop(motoman):
    from drivers.motoman.driver import MotomanHsesRobot

    driver = MotomanHsesRobot(motoman, "127.0.0.1", 1)  # never connected: blending is the protocol's
    backend = RealBackend(driver, (ReplayCamera(1, "."), ReplayCamera(2, ".")))
    backend.blend_back_stop(True)
    assert not backend.blends_back_stop()


def test_the_vector_env_refuses_blended_approaches():
    from drivers.sim.batch_cell import BatchedCell
    from linecal_env.env import EnvSettings
    from linecal_env.line_plan import LinePlan

    batch = BatchedCell(2, "default", {"readings": {"mode": "analytic"}})
    try:
        plan = LinePlan(batch.cell.nominal_joints, points=3)
        with pytest.raises(ValueError, match="blend_back_stop"):
            LineCalVectorEnv(batch, plan, EnvSettings(readings="analytic", blend_back_stop=True))
    finally:
        batch.close()


def test_plan_counts_the_blended_back_stop_in_the_robot_time(tmp_path):
    from scheduler.cli import main

    shipped = __import__("pathlib").Path(__file__).resolve().parents[1] / "configs"
    seconds = []
    for blend in (False, True):
        run = tmp_path / f"run{blend}.yaml"
        run.write_text(
            f"name: t\nbackend: {{kind: sim, cell: {shipped / 'cells/default.yaml'}}}\n"
            f"lines: [{{points: 4, spacing_mm: -100, rolls: [0, 90]}}]\nblend_back_stop: {str(blend).lower()}\n"
            f"readings: analytic\noutput: {tmp_path / 'out'}\n"
        )
        out = tmp_path / f"plan{blend}.json"
        assert main(["plan", "--run-config", str(run), "--json", str(out)]) == 0
        block = json.loads(out.read_text())["robot_time"]
        assert block["blend_back_stop"] is blend
        seconds.append(block["set_s"])
    poses = 4 * 2
    assert seconds[0] - seconds[1] == pytest.approx(poses * 0.3, rel=1e-9)  # the default cell's move overhead


def test_the_env_blends_when_its_settings_say_so_and_counts_one_motion():
    from linecal_env.env import EnvSettings, LineCalEnv
    from linecal_env.line_plan import LinePlan

    cell = PyBulletCell("default", QUIET)
    try:
        plan = LinePlan(cell.nominal_joints, points=4)
        outcome = {}
        for blend in (False, True):
            env = LineCalEnv(cell, plan, EnvSettings(readings="analytic", blend_back_stop=blend), owns_backend=False)
            assert cell.blends_back_stop() is blend
            env.reset(seed=3, options={"point": 1})
            t0, moves = cell.time, cell.moves
            before = env._moves
            env.step(np.zeros(6, dtype=np.float32))  # a jog through the back stop
            outcome[blend] = (cell.time - t0, cell.moves - moves, env._moves - before)
        assert outcome[False][1:] == (2, 2) and outcome[True][1:] == (1, 1)  # the cell's stops, the env's count
        assert outcome[False][0] - outcome[True][0] == pytest.approx(cell.timing.overhead_s, abs=1e-9)
    finally:
        cell.close()
