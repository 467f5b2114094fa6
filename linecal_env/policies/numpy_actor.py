"""A trained agent's deterministic actor as plain numpy: inference without torch or SB3.

A Stable-Baselines3 actor is a chain of linear layers and activations. :func:`export_actor`
reads that chain from a trained PPO, SAC or TD3 model into a :class:`NumpyActor` (saved as
``.npz``), whose :meth:`NumpyActor.predict` gives the model's ``predict(obs,
deterministic=True)`` to float32 rounding (tests/test_learned_policy.py compares them). The
core install can then run a learned policy; training stays in the ``rl`` extra.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np


def _relu(x: np.ndarray) -> np.ndarray:
    return np.maximum(x, 0.0)


ACTIVATIONS: dict[str, Callable[[np.ndarray], np.ndarray]] = {"tanh": np.tanh, "relu": _relu}


@dataclass
class NumpyActor:
    """``ops``: the chain, each ``"linear"`` (with the next of ``weights``/``biases``) or an
    activation name of :data:`ACTIVATIONS`; the output is clipped to [-1, 1] (the action box)."""

    ops: list[str]
    weights: list[np.ndarray]
    biases: list[np.ndarray]

    def predict(self, observation: np.ndarray, deterministic: bool = True) -> tuple[np.ndarray, None]:
        """The action(s) for ``observation`` (..., n_features), as SB3's ``predict`` returns them."""
        x = np.asarray(observation, dtype=np.float32)
        layer = 0
        for op in self.ops:
            if op == "linear":
                x = x @ self.weights[layer].T + self.biases[layer]
                layer += 1
            else:
                x = ACTIVATIONS[op](x)
        return np.clip(x, -1.0, 1.0).astype(np.float32), None

    def save(self, path: str | Path) -> None:
        arrays: dict[str, Any] = {f"w{i}": w for i, w in enumerate(self.weights)}
        arrays.update({f"b{i}": b for i, b in enumerate(self.biases)}, ops=np.array(self.ops))
        np.savez_compressed(path, **arrays)

    @classmethod
    def load(cls, path: str | Path) -> NumpyActor:
        with np.load(path, allow_pickle=False) as data:
            ops = [str(op) for op in data["ops"]]
            n = ops.count("linear")
            return cls(ops, [data[f"w{i}"].astype(np.float32) for i in range(n)],
                       [data[f"b{i}"].astype(np.float32) for i in range(n)])


def export_actor(model: Any) -> NumpyActor:
    """The deterministic actor of an SB3 PPO, SAC or TD3 ``model`` (MLP policies)."""
    import torch.nn as nn

    policy = model.policy
    name = type(model).__name__
    if name == "PPO":
        modules = [*policy.mlp_extractor.policy_net, policy.action_net]
    elif name == "SAC":
        modules = [*policy.actor.latent_pi, policy.actor.mu, nn.Tanh()]
    elif name == "TD3":
        modules = [*policy.actor.mu]
    else:
        raise ValueError(f"cannot export a {name} actor to numpy (PPO, SAC or TD3)")
    ops: list[str] = []
    weights: list[np.ndarray] = []
    biases: list[np.ndarray] = []
    for module in modules:
        if isinstance(module, nn.Linear):
            ops.append("linear")
            weights.append(module.weight.detach().cpu().numpy().astype(np.float32))
            biases.append(module.bias.detach().cpu().numpy().astype(np.float32))
        elif isinstance(module, nn.Tanh):
            ops.append("tanh")
        elif isinstance(module, nn.ReLU):
            ops.append("relu")
        else:
            raise ValueError(f"cannot export a {type(module).__name__} layer to numpy (Linear, Tanh, ReLU)")
    return NumpyActor(ops, weights, biases)
