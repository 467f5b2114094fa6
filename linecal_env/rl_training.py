"""Train a Stable-Baselines3 agent for :class:`~linecal_env.policies.learned.LearnedPolicy`.

:class:`AgentTrainingEnv` is a Gymnasium wrapper on a :class:`~linecal_env.env.LineCalEnv`
(analytic readings) for the agent: every reset draws a fresh seeded start state
(:mod:`linecal_env.start_states`: a point, a roll, an offset jog) from the training seed,
observations and actions pass through the policy's
:class:`~linecal_env.policies.learned.AgentInterface`. The reward is the env's own
(:class:`~linecal_env.session.Reward`), configured with the ``"log1p"`` shape that has a
gradient at every scale:

    r = −mean_i log1p(|e_i|)  − step_cost  (+ success_bonus when accepted)

with ``e`` the reading error in units of the acceptance thresholds (the env's default "rms"
shape clips |e| at 10 thresholds, where the start offsets of a few mm give no gradient).
Episodes end on acceptance, on a failed read (``-failure_penalty``) or after ``max_steps``.

:func:`train` runs SAC (or PPO/TD3) and saves ``NAME.zip`` + ``NAME.json`` (the seed, the
config, the checkpoints written and resumed from). It can show a progress bar and write
TensorBoard logs, saves checkpoints every N steps and on Ctrl-C, and resumes from one
(:mod:`linecal_env.rl_checkpoints`: at an episode boundary, exactly as the uninterrupted run).
Stable-Baselines3 and torch are imported inside :func:`train` only (and
:mod:`linecal_env.rl_callbacks`, which it imports).
"""

from __future__ import annotations

import dataclasses
import json
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, cast

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from linecal_env.policies.base import PolicyContext
from linecal_env.policies.learned import INSTALL_HINT, AgentInterface, ModelInfo, info_path, sb3_algorithms
from linecal_env.session import Reward
from linecal_env.start_states import OffsetSpec, begin_episode, sample_start_states

ALGORITHMS = ("SAC", "PPO", "TD3")


@dataclass(frozen=True)
class TrainConfig:
    """What ``linecal train`` trains on and how long. ``steps``: agent steps (env jogs)."""

    cell: str = "default"
    threshold_px: float = 3.0
    points: int = 10
    spacing_mm: float = -40.0
    rolls_deg: tuple[float, ...] = (0.0, 90.0, 180.0, 270.0)
    offset: OffsetSpec = field(default_factory=OffsetSpec)
    algorithm: str = "SAC"
    steps: int = 12000
    seed: int = 1
    max_steps: int = 8
    step_cost: float = 0.2
    success_bonus: float = 3.0
    failure_penalty: float = 5.0
    net_arch: tuple[int, ...] = (64, 64)
    learning_rate: float = 1e-3
    gamma: float = 0.9
    cell_overrides: dict | None = None

    def __post_init__(self) -> None:
        if self.algorithm not in ALGORITHMS:
            raise ValueError(f"algorithm must be one of {', '.join(ALGORITHMS)}, got {self.algorithm!r}")
        if self.steps < 100:
            raise ValueError(f"train for at least 100 steps, got {self.steps}")
        if self.max_steps < 1:
            raise ValueError("max_steps must be at least 1")
        object.__setattr__(self, "rolls_deg", tuple(float(r) for r in self.rolls_deg))
        object.__setattr__(self, "net_arch", tuple(int(n) for n in self.net_arch))


def make_training_env(config: TrainConfig, interface: AgentInterface | None = None,
                      episodes: int = 100_000) -> AgentTrainingEnv:
    """The simulated LineCal env of ``config`` (analytic readings, the learning reward) in an
    :class:`AgentTrainingEnv`."""
    reward = Reward(step_cost=config.step_cost, success_bonus=config.success_bonus,
                    failure_penalty=config.failure_penalty, shape="log1p")
    env = gym.make(  # by id: the cell lives in drivers, a layer above this one
        "LineCal-Sim-v0", cell=config.cell, readings="analytic", points=config.points, spacing_mm=config.spacing_mm,
        rolls=config.rolls_deg, cell_overrides=config.cell_overrides, threshold_px=config.threshold_px,
        max_steps=config.max_steps + 1, reward=reward,
    )
    return AgentTrainingEnv(env, config, interface, episodes)


class AgentTrainingEnv(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """The agent's view of a LineCal env: features in, 5-axis agent actions out (see module).

    ``env``: a LineCal env (:func:`make_training_env` builds the one ``config`` describes);
    its own reward is passed on unchanged.
    """

    metadata = {"render_modes": []}

    def __init__(self, env: gym.Env, config: TrainConfig, interface: AgentInterface | None = None,
                 episodes: int = 100_000):
        gym.utils.RecordConstructorArgs.__init__(self, config=config, interface=interface, episodes=episodes)
        super().__init__(env)
        self.config = config
        self.interface = interface or AgentInterface()
        self.observation_space = spaces.Box(-1.0, 1.0, (self.interface.n_features,), dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, (self.interface.n_actions,), dtype=np.float32)
        self._episodes = episodes
        self._draw_starts(config.seed)
        self._current = 0
        self._steps = 0
        self.outcomes: list[bool] = []  # accepted or not, per finished episode

    def _draw_starts(self, seed: int) -> None:
        c = self.config
        self._starts = sample_start_states(seed, self._episodes, c.points, c.rolls_deg, c.offset)
        self._next = 0

    @property
    def current_start(self) -> int:
        """Index of the start state of the episode under way (the sequence repeats after
        ``episodes``); a checkpoint records it."""
        return self._current

    def restore(self, current_start: int, outcomes: list[bool]) -> None:
        """Continue a checkpointed run: the next reset replays the start state of the episode
        the checkpoint was taken in, from its beginning (each reset reseeds the cell with the
        start's seed, so at an episode boundary this is exactly the episode the run was about
        to play), and the outcomes so far are kept."""
        self._next = int(current_start)
        self.outcomes = [bool(o) for o in outcomes]

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """The next start state's episode; a ``seed`` restarts the sequence of start states
        from that seed (``train`` seeds with ``config.seed``, the sequence it started with)."""
        if seed is not None:
            self._draw_starts(seed)
        while True:
            self._current = self._next
            start = self._starts[self._next % len(self._starts)]
            self._next += 1
            begun = begin_episode(self.env, start)
            if not begun.done:  # already accepted or unreadable starts teach nothing
                break
        self._context = PolicyContext.from_env(self.env)
        self._distance = float(self._context.screen_distance_mm[0]) if self._context.screen_distance_mm else None
        self._steps = 0
        return self.interface.features(begun.obs, self._distance), {"start": start.to_dict()}

    def step(self, action):
        jog = self.interface.jog(action, self._context.roll_deg)
        env_action = np.clip(jog / self._context.jog_scale, -1.0, 1.0).astype(np.float32)
        obs, reward, terminated, truncated, info = self.env.step(env_action)
        self._steps += 1
        features = self.interface.features(obs, self._distance)
        if info["read_failure"]:
            self.outcomes.append(False)
            return features, reward, True, False, info
        truncated = (truncated or self._steps >= self.config.max_steps) and not info["is_success"]
        if info["is_success"] or truncated:
            self.outcomes.append(bool(info["is_success"]))
        return features, reward, bool(info["is_success"]), bool(truncated), info


@dataclass
class TrainReport:
    """What a training run did: where it saved the model, steps (in all, with the checkpoint's
    when resumed), episodes, wall time of this run (s), the checkpoints it wrote."""

    model_path: str
    algorithm: str
    steps: int
    episodes: int
    successes_last_100: int
    wall_s: float
    config: dict
    resumed_from_step: int | None = None
    checkpoints: list[str] = field(default_factory=list)
    tensorboard_dir: str | None = None


class TrainingInterrupted(Exception):
    """Ctrl-C or SIGTERM during training; ``checkpoint`` is where the run was saved to resume."""

    def __init__(self, steps_done: int, checkpoint: Path):
        super().__init__(f"interrupted after {steps_done} steps; saved {checkpoint}")
        self.steps_done = steps_done
        self.checkpoint = checkpoint


def config_from_dict(data: dict) -> TrainConfig:
    """The :class:`TrainConfig` of :func:`config_dict` (a checkpoint's or a model's JSON)."""
    values = dict(data)
    values["offset"] = OffsetSpec(**values["offset"])
    return TrainConfig(**values)


def check_tensorboard() -> None:
    """ImportError with the install command unless SB3 can write TensorBoard logs."""
    try:
        from torch.utils.tensorboard import SummaryWriter  # noqa: F401 - what SB3 writes with
    except ImportError:
        raise ImportError('--tensorboard needs TensorBoard: pip install tensorboard (or pip install -e ".[rl]", '
                          "which includes it)") from None


def _numpy_state_to_json(state: tuple) -> list:
    name, keys, pos, has_gauss, cached = state
    return [name, [int(k) for k in keys], int(pos), int(has_gauss), float(cached)]


def _numpy_state_from_json(state: list) -> tuple:
    name, keys, pos, has_gauss, cached = state
    return name, np.array(keys, dtype=np.uint32), pos, has_gauss, cached


def train(
    config: TrainConfig,
    model_path: str | Path,
    progress: bool = False,
    tensorboard_dir: str | Path | None = None,
    checkpoint_every: int | None = None,
    resume: str | Path | None = None,
    announce: Callable[[str], None] | None = None,
) -> TrainReport:
    """Train an agent per ``config`` and save it to ``model_path`` (+ ``.json``).

    ``progress``: a tqdm bar on stderr. ``tensorboard_dir``: SB3's TensorBoard logs (losses,
    episode reward and length, ``rollout/success_rate``); needs the tensorboard package.
    ``checkpoint_every``: a checkpoint (:mod:`linecal_env.rl_checkpoints`) in
    ``MODEL_checkpoints/`` after about every that many agent steps. ``resume``: a checkpoint
    (``step_N.zip`` or its folder: the newest) to continue from; ``config`` must be its config
    but for ``steps``, the total to reach. Ctrl-C saves a checkpoint and raises
    :class:`TrainingInterrupted`. ``announce``: called with two lines, the run's algorithm,
    steps, seed (and checkpoint) and its config as JSON, once everything is loaded and
    training is about to start.
    """
    try:
        import stable_baselines3 as sb3
        import torch
        from stable_baselines3.common.monitor import Monitor
    except ImportError:
        raise ImportError(INSTALL_HINT) from None
    from linecal_env.rl_callbacks import PeriodicCheckpoint, ProgressBar
    from linecal_env.rl_checkpoints import (
        TrainingState,
        checkpoint_dir,
        decode_bytes,
        encode_bytes,
        find_checkpoint,
        save_checkpoint,
    )

    if tensorboard_dir is not None:
        check_tensorboard()
    model_path = Path(model_path)
    if model_path.suffix != ".zip":
        raise ValueError(f"the model path must end in .zip, got {model_path}")
    if checkpoint_every is not None and checkpoint_every < 1:
        raise ValueError(f"checkpoint_every must be at least 1 step, got {checkpoint_every}")
    torch.set_num_threads(1)  # a small MLP: more threads only contend with the simulator
    algorithms: dict[str, Any] = sb3_algorithms()
    training_env = make_training_env(config)
    env = Monitor(training_env)
    tb_log = None if tensorboard_dir is None else str(tensorboard_dir)
    history: list[dict] = []
    if resume is not None:
        checkpoint = find_checkpoint(resume)
        state = checkpoint.state()
        saved = config_from_dict(state.config)
        if dataclasses.replace(saved, steps=config.steps) != config:
            raise ValueError(f"checkpoint {checkpoint.model} was trained with another config; resume it with its own "
                             f"(seed {saved.seed}, {saved.algorithm}, cell {saved.cell})")
        if config.steps <= state.steps_done:
            raise ValueError(f"checkpoint {checkpoint.model} has {state.steps_done} steps already; give more steps "
                             f"than that to go on")
        # Loaded without an env, then given one: loading with it would queue the seed for the
        # next reset and restart the sequence of start states.
        model: Any = algorithms[state.algorithm].load(checkpoint.model, env=None, device="cpu")
        model.set_env(env, force_reset=True)
        model.tensorboard_log = tb_log
        if checkpoint.replay.is_file():
            model.load_replay_buffer(checkpoint.replay)
        training_env.restore(state.current_start, state.outcomes)
        # _setup_model reseeded every generator with the config's seed: put back where they were.
        torch.set_rng_state(torch.frombuffer(bytearray(decode_bytes(state.torch_rng)), dtype=torch.uint8))
        np.random.set_state(_numpy_state_from_json(state.numpy_rng))
        model.action_space.np_random.bit_generator.state = state.action_space_rng
        history = [*state.resumed_from, {"checkpoint": str(checkpoint.model), "steps_done": state.steps_done}]
        resumed_from_step: int | None = state.steps_done
    else:
        torch.manual_seed(config.seed)
        env.reset(seed=config.seed)
        env.action_space.seed(config.seed)
        policy_kwargs = {"net_arch": list(config.net_arch)}
        common: dict[str, Any] = {"learning_rate": config.learning_rate, "gamma": config.gamma, "seed": config.seed,
                  "policy_kwargs": policy_kwargs, "device": "cpu", "verbose": 0, "tensorboard_log": tb_log}
        if config.algorithm == "SAC":
            model = sb3.SAC("MlpPolicy", env, buffer_size=50_000, batch_size=128, learning_starts=300, **common)
        elif config.algorithm == "TD3":
            model = sb3.TD3("MlpPolicy", env, buffer_size=50_000, batch_size=128, learning_starts=300, **common)
        else:
            model = sb3.PPO("MlpPolicy", env, n_steps=512, batch_size=128, **common)
        resumed_from_step = None
    if announce is not None:
        where = f" from step {resumed_from_step} of {history[-1]['checkpoint']}" if history else ""
        announce(f"training {config.algorithm} for {config.steps} steps{where}, seed {config.seed}, cell {config.cell}, "
                 f"threshold {config.threshold_px:g} px")
        announce(f"config: {json.dumps(config_dict(config), sort_keys=True)}")
    folder = checkpoint_dir(model_path)
    written: list[str] = []

    def save() -> Path:
        state = TrainingState(
            algorithm=config.algorithm, steps_done=int(model.num_timesteps), config=config_dict(config),
            current_start=training_env.current_start, outcomes=list(training_env.outcomes),
            torch_rng=encode_bytes(torch.get_rng_state().numpy().tobytes()),
            numpy_rng=_numpy_state_to_json(cast(tuple, np.random.get_state(legacy=True))),
            action_space_rng=model.action_space.np_random.bit_generator.state, resumed_from=history,
        )
        path = save_checkpoint(folder, model, state).model
        written.append(str(path))
        return path

    callbacks: list[Any] = []
    if progress:
        callbacks.append(ProgressBar(config.steps, training_env))
    if checkpoint_every is not None:
        callbacks.append(PeriodicCheckpoint(checkpoint_every, save, off_policy=config.algorithm != "PPO"))
    wall0 = time.perf_counter()
    try:
        model.learn(total_timesteps=config.steps - model.num_timesteps, callback=callbacks or None,
                    reset_num_timesteps=resume is None, tb_log_name=config.algorithm)
    except KeyboardInterrupt:
        for callback in callbacks:  # close the bar before the message
            callback.on_training_end()
        raise TrainingInterrupted(int(model.num_timesteps), save()) from None
    finally:
        wall = time.perf_counter() - wall0
    outcomes = training_env.outcomes
    env.close()
    model_path.parent.mkdir(parents=True, exist_ok=True)
    model.save(model_path)
    report = TrainReport(str(model_path), config.algorithm, int(model.num_timesteps), len(outcomes),
                         int(sum(outcomes[-100:])), wall, config_dict(config), resumed_from_step, written,
                         tb_log)
    info = ModelInfo(config.algorithm, AgentInterface(), {
        "steps": report.steps, "seed": config.seed, "episodes": len(outcomes), "wall_s": round(wall, 1),
        "successes_last_100": report.successes_last_100, "config": report.config,
        "resumed_from": history, "tensorboard_dir": tb_log, "checkpoints": written,
        "versions": {"stable_baselines3": sb3.__version__, "torch": torch.__version__},
    })
    info_path(model_path).write_text(json.dumps(info.to_dict(), indent=1))
    return report


def config_dict(config: TrainConfig) -> dict:
    """``config`` as JSON-ready values (what the model's and a checkpoint's JSON record)."""
    d = asdict(config)
    d["rolls_deg"] = list(config.rolls_deg)
    d["net_arch"] = list(config.net_arch)
    return d
