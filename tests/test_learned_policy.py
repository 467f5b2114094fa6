"""Learned policy: agent interface, the shipped model acting in the env, training, CLI (sb3 optional)."""

from __future__ import annotations

import json
import os
import pickle
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import scheduler.cli as cli
from linecal_env.policies.jacobian import geometric_sensitivity
from linecal_env.policies.learned import DEFAULT_MODEL, INSTALL_HINT, AgentInterface, ModelInfo, info_path
from linecal_env.start_states import sample_start_states
from scheduler.policy_bench import BenchConfig, make_policy, run_episode

SHORT = BenchConfig(points=4, rolls_deg=(0.0, 90.0), max_steps=30)


@pytest.fixture
def train_cli():
    """`linecal ARGS` in-process."""
    return cli.main


@pytest.fixture
def without_sb3(monkeypatch):
    """Make `import stable_baselines3` fail, whether or not it is installed."""
    from linecal_env.policies import learned

    learned._load.cache_clear()
    monkeypatch.setitem(sys.modules, "stable_baselines3", None)
    yield
    learned._load.cache_clear()


def test_features_are_odd_bounded_and_see_every_scale():
    iface = AgentInterface()
    obs = np.array([3.0, -0.03, 0.2, 0.0, 1e-4, -0.05])
    f = iface.features(obs, 620.0)
    assert f.shape == (iface.n_features,) == (6,)
    np.testing.assert_allclose(iface.features(-obs, 620.0)[:5], -f[:5], atol=1e-7)
    assert np.all(np.abs(f) <= 1.0) and f[5] == pytest.approx(0.62)
    assert f[0] > 0.5 and 0.05 < -f[1] < 0.3  # 3 mm near the top, 0.03 mm still clearly non-zero
    assert f[2] == pytest.approx(-f[0]) and f[3] > 0  # tilts: camera 2 minus camera 1
    assert f[4] > 0 and iface.features(np.array([0, 0, 0.1, 0, 0, -0.1]), None)[4] == 0.0  # mean angle
    assert iface.features(np.array([1e6, 1e6, 1e6, 3e6, 3e6, 1e6]), None)[:5].tolist() == [1.0] * 5


def test_agent_jog_spans_unit_to_max_and_is_roll_invariant_for_the_readings():
    iface = AgentInterface()
    top = iface.jog(np.ones(5), 0.0)
    np.testing.assert_allclose(top[[0, 2]], 4.0)
    np.testing.assert_allclose(np.degrees(top[3:]), 0.4)
    assert top[1] == 0.0 and np.all(iface.jog(np.zeros(5), 0.0) == 0.0)
    small = iface.jog(np.full(5, 0.05), 0.0)
    assert 0.001 < small[0] < 0.02  # fine steps exist near zero
    rng = np.random.default_rng(0)
    for roll in (90.0, 180.0, 270.0, 33.0):
        a = rng.uniform(-1, 1, 5)
        d = (560.0, 710.0)
        np.testing.assert_allclose(geometric_sensitivity(*d, roll) @ iface.jog(a, roll),
                                   geometric_sensitivity(*d, 0.0) @ iface.jog(a, 0.0), atol=1e-9)


def test_model_info_round_trips_through_json(tmp_path):
    info = ModelInfo("SAC", AgentInterface(obs_max=100.0), {"steps": 5})
    path = info_path(tmp_path / "m.zip")
    path.write_text(json.dumps(info.to_dict()))
    back = ModelInfo.from_dict(json.loads(path.read_text()))
    assert back == info and path.name == "m.json"


def test_without_sb3_loading_says_how_to_install(without_sb3, tmp_path):
    model = tmp_path / "m.zip"
    model.write_bytes(b"not read")
    info_path(model).write_text(json.dumps(ModelInfo("SAC").to_dict()))
    with pytest.raises(ImportError, match=r'pip install -e "\.\[rl\]"'):
        make_policy("learned", str(model))
    with pytest.raises(FileNotFoundError, match="linecal train"):
        make_policy("learned", str(tmp_path / "missing.zip"))


def test_cli_train_without_sb3_is_one_line_and_exit_1(without_sb3, train_cli, tmp_path, capsys):
    assert train_cli(["train", "--out", str(tmp_path / "m.zip"), "--steps", "200"]) == 1
    err = capsys.readouterr().err
    assert INSTALL_HINT in err and "Traceback" not in err


@pytest.mark.parametrize("argv, message", [
    (["--out", "model.pt"], "must end in .zip"),
    (["--out", "m.zip", "--steps", "5"], "at least 100 steps"),
    (["--out", "m.zip", "--cell", "missing.yaml"], "does not exist"),
])
def test_cli_train_bad_input(train_cli, capsys, tmp_path, monkeypatch, argv, message):
    monkeypatch.chdir(tmp_path)
    assert train_cli(["train", *argv]) == 1
    assert message in capsys.readouterr().err


def test_shipped_model_is_small_and_described():
    assert DEFAULT_MODEL.is_file(), "the shipped model is missing"
    assert DEFAULT_MODEL.stat().st_size < 2_000_000
    info = json.loads(info_path(DEFAULT_MODEL).read_text())
    assert info["algorithm"] in ("SAC", "PPO", "TD3")
    assert info["training"]["steps"] > 0 and info["training"]["seed"] is not None


def test_shipped_model_acts_and_converges_on_a_short_line():
    pytest.importorskip("stable_baselines3")
    env = SHORT.make_env()
    try:
        policy = make_policy("learned")
        starts = sample_start_states(11, 4, SHORT.points, SHORT.rolls_deg, SHORT.offset)
        results = [run_episode(env, policy, s, "learned") for s in starts]
        action = policy.act(np.asarray(results[0].final_obs))
    finally:
        env.close()
    assert action.shape == (6,) and action.dtype == np.float32 and np.all(np.abs(action) <= 1.0)
    assert action[1] == 0.0  # never along the line
    ok = [r for r in results if r.success]
    assert len(ok) >= 3, [(r.reason, r.residual_px) for r in results]
    assert all(r.residual_px <= SHORT.threshold_px for r in ok)
    assert all(r.residual_px < 0.2 * r.start_error_px for r in results)  # it always gets much closer


def test_train_saves_a_model_that_loads_and_acts(tmp_path):
    pytest.importorskip("stable_baselines3")
    from linecal_env.rl_training import TrainConfig, train

    out = tmp_path / "tiny.zip"
    report = train(TrainConfig(steps=360, seed=3, rolls_deg=(0.0,), points=3, max_steps=4), out)
    assert out.is_file() and info_path(out).is_file()
    assert report.steps == 360 and report.episodes >= 360 // 4
    info = json.loads(info_path(out).read_text())
    assert info["training"]["config"]["steps"] == 360 and info["algorithm"] == "SAC"
    policy = make_policy("learned", str(out))
    policy.start_episode(_context(), np.zeros(6))
    assert policy.act(np.array([0.5, 0.0, 0.01, 0.6, 0.0, 0.01])).shape == (6,)


def _context():
    from linecal_env.policies.base import PolicyContext

    return PolicyContext(jog_scale=np.array([5.0, 5.0, 5.0, *np.radians([0.5] * 3)]),
                         threshold_mm=np.array([0.0586, 0.0586]), angle_threshold_deg=0.05,
                         screen_distance_mm=(580.0, 730.0))


# -- linecal train: checkpoints, resume, TensorBoard, progress ----------------------------------
TINY = dict(seed=3, rolls_deg=(0.0,), points=3, max_steps=4)


def _parameters(path):
    from stable_baselines3 import SAC

    return SAC.load(path, device="cpu").policy.state_dict()


def test_resume_from_a_checkpoint_goes_on_exactly_as_the_uninterrupted_run(tmp_path):
    pytest.importorskip("stable_baselines3")
    import torch

    from linecal_env.rl_checkpoints import Checkpoint
    from linecal_env.rl_training import TrainConfig, train

    config = TrainConfig(steps=420, **TINY)
    full = train(config, tmp_path / "full.zip", checkpoint_every=160)
    checkpoints = [Checkpoint(Path(p)) for p in full.checkpoints]
    states = [c.state() for c in checkpoints]
    assert [s.steps_done // 160 for s in states] == [1, 2] and all(s.steps_done % 160 < 4 for s in states)
    late, state = checkpoints[1], states[1]  # after learning started (SAC: 300 random steps first)
    assert state.steps_done > 300 and state.config["seed"] == 3 and late.replay.is_file()
    with late.replay.open("rb") as f:
        assert pickle.load(f).pos == state.steps_done  # every transition so far is in the buffer
    resumed = train(config, tmp_path / "resumed.zip", resume=late.model.parent)  # the folder: its newest
    assert resumed.resumed_from_step == state.steps_done and resumed.steps == full.steps == 420
    assert resumed.episodes == full.episodes and resumed.successes_last_100 == full.successes_last_100
    a, b = _parameters(tmp_path / "full.zip"), _parameters(tmp_path / "resumed.zip")
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)  # continued, not restarted
    info = json.loads(info_path(tmp_path / "resumed.zip").read_text())["training"]
    assert info["resumed_from"] == [{"checkpoint": str(late.model), "steps_done": state.steps_done}]
    assert info["seed"] == 3 and info["config"]["steps"] == 420 and info["steps"] == 420
    with pytest.raises(ValueError, match="another config"):
        train(TrainConfig(steps=500, **{**TINY, "seed": 4}), tmp_path / "other.zip", resume=late.model)


def test_train_writes_tensorboard_logs(tmp_path):
    pytest.importorskip("stable_baselines3")
    pytest.importorskip("tensorboard")
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    from linecal_env.rl_training import TrainConfig, train

    report = train(TrainConfig(steps=120, **TINY), tmp_path / "m.zip", tensorboard_dir=tmp_path / "tb")
    runs = sorted((tmp_path / "tb").iterdir())
    assert [r.name for r in runs] == ["SAC_1"] and report.tensorboard_dir == str(tmp_path / "tb")
    events = EventAccumulator(str(runs[0]))
    events.Reload()
    tags = set(events.Tags()["scalars"])
    assert {"rollout/ep_rew_mean", "rollout/success_rate", "time/fps"} <= tags, tags
    assert max(e.step for e in events.Scalars("rollout/ep_rew_mean")) <= 120


def test_cli_train_says_how_to_install_tensorboard(tmp_path):
    pytest.importorskip("stable_baselines3")
    from test_journeys_bench_train import LINECAL

    shadow = tmp_path / "shadow" / "tensorboard"  # a tensorboard that is not installed
    shadow.mkdir(parents=True)
    (shadow / "__init__.py").write_text("raise ImportError('No module named tensorboard')\n")
    env = {**os.environ, "PYTHONPATH": str(shadow.parent)}
    done = subprocess.run([LINECAL, "train", "--out", "m.zip", "--steps", "200", "--tensorboard", "tb"], cwd=tmp_path,
                          env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 1 and "Traceback" not in done.stderr
    assert "--tensorboard needs TensorBoard: pip install tensorboard" in done.stderr
    assert not (tmp_path / "m.zip").exists() and not (tmp_path / "tb").exists()


@pytest.mark.parametrize("argv, message", [
    (["--resume", "nowhere"], "checkpoint nowhere does not exist"),
    (["--resume", "."], "no checkpoint (step_N.zip)"),
    (["--resume", ".", "--seed", "3"], "drop --seed"),
    (["--checkpoint-every", "0"], "--checkpoint-every"),
])
def test_cli_train_bad_resume_options(train_cli, capsys, tmp_path, monkeypatch, argv, message):
    monkeypatch.chdir(tmp_path)
    assert train_cli(["train", "--out", "m.zip", *argv]) != 0
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err
