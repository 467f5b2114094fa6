"""`LearnedPolicy`: a Stable-Baselines3 agent (trained by ``linecal train``) as an adjustment policy.

The agent does not see the env's raw observation and does not command the env's raw
action; both pass through the fixed transforms of :class:`AgentInterface`, shared by
training (:mod:`linecal_env.rl_training`) and this policy:

- observation → features: the readings in the thesis's basis — camera-1 centre (x1, z1),
  beam tilt (x2 − x1, z2 − z1) and mean cross angle, the signals its one-axis-at-a-time
  procedure servoes (4.2.2–4.2.3, 5.1.1) — each divided by a sub-threshold unit and
  compressed with a signed log (``sign(x)·log1p(|x|)/log1p(max)``), so that 3 mm and
  0.03 mm are both visible to a small network; plus the screen distance at the point (the
  lever arm of the tilts grows along the line).
- agent action → jog: the five adjustable axes (tx, tz, rx, ry, rz; ty runs along the
  line), each expanded with the inverse signed log from a unit of 0.01 mm / 0.001 deg up to
  a few mm / tenths of a degree, so the same relative precision holds at every scale. The
  jog is expressed in the frame of roll 0 and turned by the tool's roll into the tool frame,
  so one agent serves every roll.

A model is saved as ``NAME.zip`` (SB3) with ``NAME.json`` beside it (algorithm, interface,
how it was trained). Stable-Baselines3 is imported only when a model is loaded; without it
the error says ``pip install -e ".[rl]"``.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from linecal_env.policies.base import AdjustmentPolicy, PolicyContext
from linecal_env.rotations import rot_y

MODELS_DIR = Path(__file__).resolve().parent / "models"
DEFAULT_MODEL = MODELS_DIR / "sac_linecal.zip"
ADJUSTED_AXES = (0, 2, 3, 4, 5)  # tx, tz, rx, ry, rz of the env's 6-axis jog
INSTALL_HINT = 'the learned policy needs Stable-Baselines3 and CPU torch: pip install -e ".[rl]"'


@dataclass(frozen=True)
class AgentInterface:
    """Fixed observation and action transforms between the env and the agent.

    ``obs_unit``: units of the five signals (x1, z1, x2 − x1, z2 − z1 mm; mean γ deg) that
    count as 1 before the log; ``obs_max``: signals of ``obs_max`` units and beyond map to ±1. ``jog_unit`` /
    ``jog_max``: the five adjustable axes' smallest meaningful and largest jog (mm, mm, deg,
    deg, deg). ``distance_mm``: screen-1 distance that maps to feature 1.
    """

    obs_unit: tuple[float, ...] = (0.02, 0.02, 0.02, 0.02, 0.01)
    obs_max: float = 500.0
    jog_unit: tuple[float, ...] = (0.01, 0.01, 0.001, 0.001, 0.001)
    jog_max: tuple[float, ...] = (4.0, 4.0, 0.4, 0.4, 0.4)
    distance_mm: float = 1000.0

    @property
    def n_features(self) -> int:
        return len(self.obs_unit) + 1

    @property
    def n_actions(self) -> int:
        return len(self.jog_unit)

    def features(self, obs: np.ndarray, screen_distance_mm: float | None) -> np.ndarray:
        """Env observation (6,) → agent features (6,) in [-1, 1]."""
        x1, z1, g1, x2, z2, g2 = np.asarray(obs, dtype=float)
        x = np.array([x1, z1, x2 - x1, z2 - z1, 0.5 * (g1 + g2)]) / np.asarray(self.obs_unit)
        f = np.sign(x) * np.log1p(np.abs(x)) / np.log1p(self.obs_max)
        d = (screen_distance_mm if screen_distance_mm is not None else 0.5 * self.distance_mm) / self.distance_mm
        return np.clip(np.append(f, d), -1.0, 1.0).astype(np.float32)

    def jog(self, agent_action: np.ndarray, roll_deg: float) -> np.ndarray:
        """Agent action (5,) in [-1, 1] → tool-frame jog (dx, dy, dz mm; rx, ry, rz rad)."""
        a = np.clip(np.asarray(agent_action, dtype=float).reshape(self.n_actions), -1.0, 1.0)
        unit, top = np.asarray(self.jog_unit), np.asarray(self.jog_max)
        size = np.sign(a) * np.expm1(np.abs(a) * np.log1p(top / unit)) * unit
        jog0 = np.zeros(6)
        jog0[list(ADJUSTED_AXES)] = size
        jog0[3:] = np.radians(jog0[3:])
        # The readings answer a roll-0 jog j0 the same at every roll when j = Ry(r)ᵀ j0.
        R = rot_y(np.radians(roll_deg))
        return np.concatenate([R.T @ jog0[:3], R.T @ jog0[3:]])


@dataclass
class ModelInfo:
    """The ``NAME.json`` beside a saved model: what to load it with and how it was trained."""

    algorithm: str
    interface: AgentInterface = field(default_factory=AgentInterface)
    training: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        return {"algorithm": self.algorithm, "interface": asdict(self.interface), "training": self.training}

    @classmethod
    def from_dict(cls, data: dict) -> ModelInfo:
        iface: dict[str, Any] = {
            k: tuple(v) if isinstance(v, list) else v for k, v in data.get("interface", {}).items()
        }
        return cls(str(data["algorithm"]), AgentInterface(**iface), dict(data.get("training", {})))


class Predictor(Protocol):
    """What the policy needs of a loaded stable-baselines3 model."""

    def predict(self, observation: np.ndarray, deterministic: bool = False) -> tuple[np.ndarray, Any]: ...


def info_path(model_path: str | Path) -> Path:
    return Path(model_path).with_suffix(".json")


def sb3_algorithms() -> dict:
    try:
        import stable_baselines3 as sb3
    except ImportError:
        raise ImportError(INSTALL_HINT) from None
    return {"SAC": sb3.SAC, "PPO": sb3.PPO, "TD3": sb3.TD3}


@lru_cache(maxsize=4)
def _load(path: str) -> tuple[Predictor, ModelInfo]:
    info_file = info_path(path)
    if not info_file.is_file():
        raise FileNotFoundError(f"{info_file} is missing: a LineCal model is NAME.zip with NAME.json beside it")
    info = ModelInfo.from_dict(json.loads(info_file.read_text()))
    algorithms = sb3_algorithms()
    if info.algorithm not in algorithms:
        raise ValueError(f"{info_file}: unknown algorithm {info.algorithm!r}; known: {', '.join(algorithms)}")
    import torch

    torch.set_num_threads(1)  # one episode at a time per process: threads only contend
    model = algorithms[info.algorithm].load(path, device="cpu")
    return model, info


def load_learned_model(model_path: str | Path) -> tuple[Predictor, ModelInfo]:
    """Load (once per process) a saved model and its info; clear errors when it can't be."""
    path = Path(model_path)
    if not path.is_file():
        raise FileNotFoundError(f"no learned model at {path} (train one with `linecal train`)")
    return _load(str(path.resolve()))


class LearnedPolicy(AdjustmentPolicy):
    """The saved agent at ``model_path`` choosing jogs; deterministic (the mean action)."""

    name = "learned"

    def __init__(self, model_path: str | Path = DEFAULT_MODEL):
        self.model_path = Path(model_path)
        self.model, self.info = load_learned_model(self.model_path)

    def start_episode(self, context: PolicyContext, obs: np.ndarray) -> None:
        super().start_episode(context, obs)
        distances = context.screen_distance_mm
        self._distance = None if distances is None else float(distances[0])

    def act(self, obs: np.ndarray) -> np.ndarray:
        features = self.info.interface.features(obs, self._distance)
        agent_action, _ = self.model.predict(features, deterministic=True)
        return self.action_for_jog(self.info.interface.jog(agent_action, self.context.roll_deg))
