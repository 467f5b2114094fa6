"""Benchmark: env steps per second of the simulator, single env and batched vector env.

    python bench/bench_sim_speed.py [--steps 2000] [--vector-steps 40] [--num-envs 256]
    PYTHONPATH=/path/to/older/checkout python bench/bench_sim_speed.py   # the same on older code

``gymnasium.make("LineCal-Sim-v0", readings="analytic")`` on the default cell (every
disturbance on: backlash, repeatability, ringing after stops, vibration bursts), stepped with
small random actions (±0.05 per axis: a policy near the constraint) and reset whenever an
episode ends; then ``gymnasium.make_vec`` with ``vectorization_mode="vector_entry_point"``
(where the code has it) and ``"sync"`` (2 envs, Gymnasium's own vectorisation). Steps per
second on CPU time (the process's, so other processes on a shared machine count less) and
on the wall clock; one core (the process is single-threaded).
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np
from machine_info import machine

import linecal_env  # noqa: F401  (registers the ids)


def timed(fn) -> tuple[float, float]:
    """(CPU s, wall s) of fn()."""
    c, w = time.process_time(), time.perf_counter()
    fn()
    return time.process_time() - c, time.perf_counter() - w


def single(steps: int) -> tuple[float, float, int]:
    env = gym.make("LineCal-Sim-v0", readings="analytic")
    rng = np.random.default_rng(0)
    resets = 0

    def run(n: int) -> None:
        nonlocal resets
        for _ in range(n):
            _, _, terminated, truncated, _ = env.step(rng.uniform(-0.05, 0.05, 6).astype(np.float32))
            if terminated or truncated:
                env.reset()
                resets += 1

    try:
        env.reset(seed=0)
        run(50)  # warm-up (compiled kinematics load, caches)
        resets = 0
        cpu, wall = timed(lambda: run(steps))
    finally:
        env.close()
    return steps / cpu, steps / wall, resets


def vector(mode: str, num_envs: int, steps: int) -> tuple[float, float]:
    vec = gym.make_vec("LineCal-Sim-v0", num_envs=num_envs, vectorization_mode=mode, readings="analytic")
    rng = np.random.default_rng(0)

    def run(n: int) -> None:
        for _ in range(n):
            vec.step(rng.uniform(-0.05, 0.05, (num_envs, 6)).astype(np.float32))

    try:
        vec.reset(seed=0)
        run(3)
        cpu, wall = timed(lambda: run(steps))
    finally:
        vec.close()
    return num_envs * steps / cpu, num_envs * steps / wall


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=2000, help="single-env steps")
    parser.add_argument("--vector-steps", type=int, default=40, help="steps of the batched vector env")
    parser.add_argument("--num-envs", type=int, default=256)
    args = parser.parse_args()
    print(f"machine: {machine()}; code: {linecal_env.__file__}")
    print("| env | env-steps/s (CPU) | env-steps/s (wall) | note |")
    print("|---|---|---|---|")
    cpu, wall, resets = single(args.steps)
    print(f"| single, analytic | {cpu:,.0f} | {wall:,.0f} | {args.steps} steps, {resets} resets |")
    if gym.spec("LineCal-Sim-v0").vector_entry_point is not None:
        cpu, wall = vector("vector_entry_point", args.num_envs, args.vector_steps)
        print(f"| vector_entry_point, N = {args.num_envs} | {cpu:,.0f} | {wall:,.0f} | "
              f"{args.vector_steps} batched steps |")
    else:
        print(f"| vector_entry_point, N = {args.num_envs} | – | – | not in this code |")
    cpu, wall = vector("sync", 2, max(5, args.steps // 20))
    print(f"| sync (Gymnasium), N = 2 | {cpu:,.0f} | {wall:,.0f} | |")


if __name__ == "__main__":
    main()
