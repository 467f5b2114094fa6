"""Benchmark: how precisely the agent's network can make the servo's step, per action pivot.

    python bench/bench_action_pivot.py [--iterations 10000] [--samples 200000]   # needs torch (the rl extra)

The learned policy's network (8 → 64 → 64 → 5, tanh, as ``linecal train`` builds it) is fitted
by plain regression to the image-Jacobian servo's undamped first step under the geometric beam
model (:func:`~linecal_env.policies.jacobian.geometric_sensitivity`), once for each
``AgentInterface.action_pivot``. Inputs: uniformly random error directions at screen
distances d1 of 495–990 mm (the training cells' range), d2 = d1 + 150. The score is the step
error: the size of the error signals the geometric model predicts after the network's jog,
over their size before, on held-out inputs (0 for the servo's own step). It says how well
a network can express the step at all in each action basis; it does not train with RL.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from machine_info import machine

from linecal_env.policies.jacobian import geometric_sensitivity
from linecal_env.policies.learned import AgentInterface

DISTANCES_MM = np.linspace(495.0, 990.0, 34)
SEPARATION_MM = 150.0


def samples(interface: AgentInterface, n: int, rng: np.random.Generator) -> tuple[np.ndarray, ...]:
    """Features, the servo's agent actions, observations (size 1) and the sensitivities J."""
    jogs = np.zeros((n, 6))
    jogs[:, [0, 2, 3, 4, 5]] = rng.normal(size=(n, 5)) * [1.0, 1.0, 1e-3, 1e-3, 1e-3]
    d1 = rng.choice(DISTANCES_MM, n)
    J = np.stack([geometric_sensitivity(d, d + SEPARATION_MM) for d in DISTANCES_MM])[np.searchsorted(DISTANCES_MM, d1)]
    obs = -np.einsum("nij,nj->ni", J, jogs)  # readings the jog zeroes
    obs /= interface.signal_size(obs)[:, None]
    distances = np.stack([d1, d1 + SEPARATION_MM], axis=1)
    # The jog is linear in the action: its columns for unit actions, then least squares.
    basis = np.stack([interface.jog(np.broadcast_to(e, (n, 5)), obs, 0.0, distances) for e in np.eye(5)], axis=-1)
    JB = np.einsum("nij,njk->nik", J, basis)
    actions = np.linalg.solve(np.einsum("nji,njk->nik", JB, JB), np.einsum("nji,nj->ni", JB, -obs)[..., None])[..., 0]
    return interface.features(obs, distances), actions, obs, distances, J


def step_error(interface: AgentInterface, actions: np.ndarray, obs: np.ndarray, distances: np.ndarray,
               J: np.ndarray) -> np.ndarray:
    after = obs + np.einsum("nij,nj->ni", J, interface.jog(actions, obs, 0.0, distances))
    return interface.signal_size(after) / interface.signal_size(obs)


def fit(features: np.ndarray, targets: np.ndarray, iterations: int, seed: int):
    """The network fitted to ``targets`` (Adam, cosine-decayed rate, minibatches of 1,024)."""
    import torch
    from torch import nn

    torch.manual_seed(seed)
    net = nn.Sequential(nn.Linear(8, 64), nn.Tanh(), nn.Linear(64, 64), nn.Tanh(), nn.Linear(64, 5))
    x, y = torch.as_tensor(features), torch.as_tensor(np.clip(targets, -1, 1), dtype=torch.float32)
    optimizer = torch.optim.Adam(net.parameters(), lr=1e-3)
    schedule = torch.optim.lr_scheduler.CosineAnnealingLR(optimizer, iterations)
    for _ in range(iterations):
        batch = torch.randint(len(x), (1024,))
        loss = ((net(x[batch]) - y[batch]) ** 2).mean()
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        schedule.step()
    return net


def fitted_networks(iterations: int, n: int) -> None:
    import torch

    torch.set_num_threads(1)
    print("| action pivot | servo's actions clipped | step error median | p90 | fit s |")
    print("| --- | --- | --- | --- | --- |")
    for interface in (AgentInterface(action_pivot="tool", jog_per_unit=(0.1, 0.1, 0.02, 0.02, 0.02)),
                      AgentInterface()):
        rng = np.random.default_rng(0)
        train = samples(interface, n, rng)
        test = samples(interface, 20_000, rng)
        t0 = time.perf_counter()
        net = fit(train[0], train[1], iterations, seed=0)
        wall = time.perf_counter() - t0
        with torch.no_grad():
            predicted = np.clip(net(torch.as_tensor(test[0])).numpy(), -1, 1)
        error = step_error(interface, predicted, *test[2:])
        print(f"| {interface.action_pivot} (jog units {interface.jog_per_unit}) | "
              f"{100 * np.mean(np.abs(train[1]) > 1):.2f} % | {100 * np.median(error):.2f} % | "
              f"{100 * np.percentile(error, 90):.2f} % | {wall:.0f} |")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--iterations", type=int, default=10_000)
    parser.add_argument("--samples", type=int, default=200_000)
    args = parser.parse_args()
    print(f"machine: {machine()}")
    fitted_networks(args.iterations, args.samples)


if __name__ == "__main__":
    main()
