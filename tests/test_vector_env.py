"""The batched vector env against N single envs: same seeds, same actions, same episodes.

Every sub-env of ``gymnasium.make_vec("LineCal-Sim-v0", vectorization_mode="vector_entry_point")``
must do what ``gymnasium.make("LineCal-Sim-v0")`` does when reset with the same seed and given
the same actions — successes, truncations, lost beams, next-step autoresets, nominal readings
per roll — on the default cell with every disturbance on.
"""

from __future__ import annotations

import dataclasses

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import linecal_env  # noqa: F401  (registers the ids)
from linecal_env.fusion import FusionConfig, ReadingFuser
from linecal_env.policies import JacobianPolicy
from linecal_env.policies.base import PolicyContext

KWARGS = {"readings": "analytic", "points": 6, "spacing_mm": -40.0, "rolls": (0.0, 90.0), "max_steps": 8}
N = 6
SEED = 20


def _policy_action(kind: str, policy, obs, rng) -> np.ndarray:
    if kind == "servo":
        return np.clip(policy.act(obs) + 0.002 * rng.normal(size=6), -1.0, 1.0)
    scale = 0.05 if kind == "wander" else 0.8  # "lose": large pushes lose the beam
    return rng.uniform(-scale, scale, 6)


def test_every_sub_env_is_the_single_env_with_its_seed():
    vec = gym.make_vec("LineCal-Sim-v0", num_envs=N, vectorization_mode="vector_entry_point", **KWARGS)
    singles = [gym.make("LineCal-Sim-v0", **KWARGS) for _ in range(N)]
    kinds = ["servo", "wander", "lose"] * 2
    points, rolls = np.arange(N) % 6, np.where(np.arange(N) % 2, 90.0, 0.0)
    rngs = [np.random.default_rng(100 + i) for i in range(N)]
    try:
        obs, info = vec.reset(seed=SEED, options={"point": points, "roll": rolls})
        last = []
        for i, env in enumerate(singles):
            o, inf = env.reset(seed=SEED + i, options={"point": int(points[i]), "roll": float(rolls[i])})
            np.testing.assert_allclose(obs[i], o, atol=1e-5, rtol=1e-6)
            last.append((o, inf))
        policies = [JacobianPolicy() for _ in range(N)]
        for i, env in enumerate(singles):
            policies[i].start_episode(PolicyContext.from_env(env), last[i][0])
        done = np.zeros(N, dtype=bool)
        seen = {"success": 0, "truncated": 0, "failure": 0, "reset": 0}
        for _ in range(60):
            actions = np.zeros((N, 6), dtype=np.float32)
            for i in range(N):
                if not done[i]:
                    actions[i] = _policy_action(kinds[i], policies[i], last[i][0], rngs[i])
            obs, rewards, terminated, truncated, infos = vec.step(actions)
            for i, env in enumerate(singles):
                if done[i]:  # next-step autoreset: this step resets the sub-env
                    o, inf = env.reset()
                    r, te, tr = 0.0, False, False
                    policies[i].start_episode(PolicyContext.from_env(env), o)
                    seen["reset"] += 1
                else:
                    o, r, te, tr, inf = env.step(actions[i])
                where = f"sub-env {i}"
                np.testing.assert_allclose(obs[i], o, atol=1e-5, rtol=1e-6, err_msg=where)
                assert rewards[i] == pytest.approx(r, abs=1e-6), where
                assert (terminated[i], truncated[i]) == (te, tr), where
                for key in ("is_success", "steps", "moves", "images", "point"):
                    assert infos[key][i] == inf[key], f"{where}: {key}"
                assert infos["roll_deg"][i] == inf["roll_deg"]
                assert infos["read_failure"][i] == inf["read_failure"], where
                np.testing.assert_allclose(infos["sim_time"][i], inf["sim_time"], atol=1e-9, err_msg=where)
                np.testing.assert_allclose(infos["joints"][i], inf["joints"], atol=1e-9, err_msg=where)
                assert infos["_reading"][i] == ("reading" in inf), where
                if "reading" in inf:
                    np.testing.assert_allclose(infos["reading"][i], inf["reading"], atol=1e-9, err_msg=where)
                seen["success"] += bool(inf["is_success"]) and not done[i]
                seen["truncated"] += bool(tr)
                seen["failure"] += inf["read_failure"] is not None
                last[i] = (o, inf)
            done = terminated | truncated
        assert min(seen.values()) >= 2, f"the script must cover every kind of episode end: {seen}"
    finally:
        vec.close()
        for env in singles:
            env.close()


def test_gymnasium_vector_conventions():
    vec = gym.make_vec("LineCal-Sim-v0", num_envs=3, vectorization_mode="vector_entry_point", points=4)
    try:
        assert vec.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
        assert vec.observation_space.shape == (3, 6) and vec.action_space.shape == (3, 6)
        assert vec.single_observation_space.shape == (6,)
        obs, infos = vec.reset(seed=1)
        assert obs.shape == (3, 6) and obs.dtype == np.float32
        for key in ("is_success", "joints", "reading", "sim_time", "read_failure"):
            assert len(infos[key]) == 3 and infos[f"_{key}"].shape == (3,)
        obs, rewards, terminated, truncated, infos = vec.step(np.zeros((3, 6), dtype=np.float32))
        assert rewards.shape == terminated.shape == truncated.shape == (3,)
        # A partial reset leaves the other sub-envs where they are.
        before = infos["sim_time"].copy()
        obs, infos = vec.reset(options={"reset_mask": np.array([True, False, False])})
        assert infos["sim_time"][1] == before[1] and infos["sim_time"][2] == before[2]
        with pytest.raises(ValueError, match="NaN"):
            vec.step(np.full((3, 6), np.nan, dtype=np.float32))
    finally:
        vec.close()


def test_a_start_offset_in_reset_moves_the_start_pose_by_that_tool_jog():
    """``options["offset"]``: the episode starts at the predicted pose moved by a tool-frame jog
    (what the seeded start states of training add), the other sub-envs' starts unchanged."""
    from linecal_env.policies.jacobian import geometric_sensitivity

    overrides = {"motion": {"backlash_deg": [0.0] * 6, "repeatability_deg": [0.0] * 6, "ringing_mm": 0.0,
                            "ringing_mrad": 0.0}, "vibration": {"bursts_per_hour": 0.0}}
    vec = gym.make_vec("LineCal-Sim-v0", num_envs=3, vectorization_mode="vector_entry_point", points=4,
                       cell_overrides=overrides)
    try:
        options = {"point": 2, "roll": 0.0}
        plain, _ = vec.reset(seed=[5, 5, 5], options=options)
        offset = np.array([[0.0] * 6, [0.8, 0.0, -0.5, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0, np.radians(0.1), 0.0]])
        moved, info = vec.reset(seed=[5, 5, 5], options={**options, "offset": offset})
        assert not any(info["read_failure"])
        np.testing.assert_allclose(moved[0], plain[0], atol=0.01)  # sensor noise only
        distances = vec.unwrapped.backend.screen_distances_mm()
        travel = -vec.unwrapped.sessions[0].plan.base_point(2) * vec.unwrapped.sessions[0].plan.spacing
        J = geometric_sensitivity(distances[0] + travel, distances[1] + travel)
        for arm in (1, 2):
            np.testing.assert_allclose(moved[arm] - plain[arm], J @ offset[arm], atol=0.03)
    finally:
        vec.close()


@pytest.mark.parametrize("kwargs, message", [
    ({"readings": "rendered"}, "analytic"),
    ({"cell_overrides": {"faults": {"camera_timeout_probability": 0.1}}}, "faults"),
])
def test_what_only_the_single_env_simulates_is_refused_with_a_reason(kwargs, message):
    with pytest.raises(ValueError, match=message):
        gym.make_vec("LineCal-Sim-v0", num_envs=2, vectorization_mode="vector_entry_point", **kwargs)


def test_buffered_normals_are_the_stream_drawn_call_by_call():
    """BatchedCell's per-arm normal draws in blocks (ArmNormals) give each arm exactly the values
    its stream gives call by call: refills across a block's end, a request larger than a block,
    arms asking at different times, draws looked at (peek) and only partly used (skip), and a
    cleared arm starting its new stream afresh."""
    from drivers.sim.batch_cell import ArmNormals

    block, sizes = 10, [3, 4, 6, 12, 1, 25, 2, 9, 7, 8]
    buffered, direct = [np.random.default_rng(s) for s in range(3)], [np.random.default_rng(s) for s in range(3)]
    normals = ArmNormals(3, block)
    for step, size in enumerate(sizes):
        arms = np.array([0, 2] if step % 3 == 1 else [0, 1, 2])
        if step % 3 == 2 and size <= block:  # look at `size` draws, use fewer (a different number per arm)
            used = np.arange(len(arms)) + 1
            seen = normals.peek(arms, buffered, size)
            normals.skip(arms, used)
            got = np.concatenate([seen[j, :u] for j, u in enumerate(used)])
            want = np.concatenate([direct[a].normal(size=u) for a, u in zip(arms, used)])
            assert got.tobytes() == want.tobytes(), step
            continue
        got = normals.take(arms, buffered, size)
        want = np.stack([direct[a].normal(size=size) for a in arms])
        assert got.tobytes() == want.tobytes(), step
        if step == 4:
            buffered[1], direct[1] = np.random.default_rng(7), np.random.default_rng(7)
            normals.clear(np.array([1]))


@pytest.mark.parametrize("fusion", [FusionConfig(), FusionConfig(max_frames=12, target_std_ratio=0.3)],
                         ids=["default", "past-one-batch"])
def test_batched_reads_are_the_fused_captures(fusion):
    """BatchedCell.read (frames fused before they are taken) against ReadingFuser.fuse_batch
    over BatchedCell.capture (frames taken one call at a time) on twin cells: the same fused
    readings and frame counts to the last bit, and the cells' clocks, frame counts and noise
    streams left where the captures leave them, move after move."""
    from drivers.sim.batch_cell import BatchedCell

    n = 8
    cells = [BatchedCell(n, "default", {"readings": {"mode": "analytic"}}) for _ in range(2)]
    rng = np.random.default_rng(3)
    try:
        fuser = ReadingFuser(dataclasses.replace(fusion, repeatability=cells[0].reading_repeatability()))
        for cell in cells:
            cell.reset(np.arange(n), list(range(n)))
        arms = np.arange(n)
        for cell in cells:
            q = cell.nominal_joints
            assert all(e is None for e in cell.approach(arms, np.broadcast_to(q, (n, 6)).copy(), 0.0))
        past_batch = 0
        for move in range(12):
            jogs = rng.uniform(-0.3, 0.3, (n, 6)) * [1, 1, 1, 1e-3, 1e-3, 1e-3]
            assert cells[0].jog_tool(arms, jogs) == cells[1].jog_tool(arms, jogs)
            for camera in (1, 2):
                taken = np.zeros(n, dtype=int)

                def take(rows, k, camera=camera, taken=taken):
                    taken[rows] += k
                    return cells[0].capture(rows, camera, k)

                frames_before = cells[1].frames.copy()
                want = fuser.fuse_batch(n, take)
                got, took = cells[1].read(arms, camera, fuser)
                where = f"move {move}, camera {camera}"
                for name in ("mean", "var", "frames_used", "frames_rejected", "frames_failed", "failure"):
                    np.testing.assert_array_equal(getattr(got, name), getattr(want, name), err_msg=f"{where}: {name}")
                np.testing.assert_array_equal(took, taken, err_msg=where)
                np.testing.assert_array_equal(cells[1].frames - frames_before, taken, err_msg=where)
                np.testing.assert_array_equal(cells[1].now, cells[0].now, err_msg=where)
                past_batch += int(np.sum(taken > 8))
        for name in ("camera1", "camera2", "robot"):  # the streams' next draws
            draws = [cell._normals[name].take(arms, cell._stream_of[name], 30) for cell in cells]
            np.testing.assert_array_equal(draws[0], draws[1], err_msg=name)
        if fusion.target_std_ratio < 0.5:
            assert past_batch > 0, "the demanding fusion must read past one exposure batch"
    finally:
        for cell in cells:
            cell.close()


def test_an_approach_the_joint_limits_stop_moves_and_draws_as_the_single_cell():
    """BatchedCell.approach of arms whose back-off move (arm 1) or final move (arm 2) leaves the
    joint limits: each arm makes the moves before the refused one, with the clock, backlash,
    pose noise and ringing draws of the single cell doing the same, and fails with its
    message; a later approach of all three then lands where the single cells land."""
    from drivers.sim.batch_cell import BatchedCell
    from drivers.sim.pybullet_cell import PyBulletCell
    from linecal_env.backend import UnreachableError

    overrides = {"readings": {"mode": "analytic"}}
    batch = BatchedCell(3, "default", overrides)
    singles = [PyBulletCell("default", overrides) for _ in range(3)]
    try:
        seeds = [11, 12, 13]
        batch.reset(np.arange(3), seeds)
        for cell, seed in zip(singles, seeds):
            cell.reset(seed)
        back = np.radians(0.25)
        lo, hi = batch.robot.joint_limits[:, 0], batch.robot.joint_limits[:, 1]
        first = batch.joints(np.arange(3)) + 0.01
        first[1, 1] = lo[1] + 0.5 * back  # the back-off move is below the limit
        first[2, 2] = hi[2] + 0.5 * back  # the back-off move is inside, the target above
        second = batch.joints(np.arange(3)) - 0.02
        for q, stops in ((first, [False, True, True]), (second, [False, False, False])):
            errors = batch.approach(np.arange(3), q, back)
            for arm, cell in enumerate(singles):
                try:
                    cell.approach_joints(q[arm], back)
                    message = None
                except UnreachableError as exc:
                    message = str(exc)
                assert (errors[arm] is not None) == stops[arm] and errors[arm] == message
                np.testing.assert_array_equal(batch.joints(np.array([arm]))[0], cell.joints())
                np.testing.assert_allclose(batch.q_true[arm], cell.true_joints(), rtol=0, atol=1e-15)
                assert batch.now[arm] == pytest.approx(cell.clock.now, rel=1e-15) and batch.moves[arm] == cell.moves
        assert batch.moves.tolist() == [4, 2, 3]  # arm 1: none, then two; arm 2: the back-off, then two
    finally:
        batch.close()
        for cell in singles:
            cell.close()
