"""Do two checkouts simulate the same floats? Record env outputs, then compare them exactly.

    PYTHONPATH=<checkout of main> python bench/diag_sim_identity.py record main.pkl
    python bench/diag_sim_identity.py record branch.pkl
    python bench/diag_sim_identity.py compare main.pkl branch.pkl     # exit 1 if anything differs

Records every observation, reward, flag and info (floats by their bits) of
``gym.make("LineCal-Sim-v0", readings="analytic")`` from ``reset(seed=0)``, 3 episodes of up to
200 steps (reset when one ends) per case: small random actions (±0.05), large ones (±1: the beam
leaves the screens) and vibration bursts every second (frames rejected); and 200 steps of
``gym.make_vec(..., num_envs=8, vectorization_mode="vector_entry_point")``. For speed work that
must not change a reading (docs/BENCHMARKS.md, simulator speed).
"""

from __future__ import annotations

import argparse
import pickle
import sys

import gymnasium as gym
import numpy as np

import linecal_env  # noqa: F401  (registers the ids)

CASES = {"small actions": ({}, 0.05), "large actions": ({}, 1.0),
         "bursts every second": ({"cell_overrides": {"vibration": {"bursts_per_hour": 3600.0}}}, 0.1)}


def exact(x):
    """``x`` with every float as its bits (NaN and -0.0 included) and enums as their names."""
    if isinstance(x, dict):
        return {k: exact(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [exact(v) for v in x]
    if isinstance(x, np.ndarray):
        return ("array", x.dtype.str, x.shape, [exact(v) for v in x.tolist()] if x.dtype == object else x.tobytes())
    if isinstance(x, (float, np.floating)):
        return float(x).hex()
    return str(x) if hasattr(x, "value") else x


def record() -> dict:
    out = {}
    for name, (kwargs, scale) in CASES.items():
        env = gym.make("LineCal-Sim-v0", readings="analytic", **kwargs)
        rng, rows = np.random.default_rng(0), []
        try:
            for episode in range(3):
                rows.append(exact(env.reset(seed=0) if episode == 0 else env.reset()))
                for _ in range(200):
                    step = env.step(rng.uniform(-scale, scale, 6).astype(np.float32))
                    rows.append(exact(step))
                    if step[2] or step[3]:
                        rows.append(exact(env.reset()))
        finally:
            env.close()
        out[name] = rows
    vec = gym.make_vec("LineCal-Sim-v0", num_envs=8, vectorization_mode="vector_entry_point", readings="analytic")
    rng, rows = np.random.default_rng(0), []
    try:
        rows.append(exact(vec.reset(seed=0)))
        rows += [exact(vec.step(rng.uniform(-0.3, 0.3, (8, 6)).astype(np.float32))) for _ in range(200)]
    finally:
        vec.close()
    out["vector env, 8 arms"] = rows
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    sub.add_parser("record").add_argument("out")
    compare = sub.add_parser("compare")
    compare.add_argument("a")
    compare.add_argument("b")
    args = parser.parse_args()
    if args.command == "record":
        with open(args.out, "wb") as fh:
            pickle.dump(record(), fh)
        print(f"recorded {args.out} ({linecal_env.__file__})")
        return 0
    with open(args.a, "rb") as fa, open(args.b, "rb") as fb:
        a, b = pickle.load(fa), pickle.load(fb)
    differs = 0
    for name in a:
        first = next((k for k, (x, y) in enumerate(zip(a[name], b.get(name, []))) if x != y), None)
        if first is None and len(a[name]) == len(b.get(name, [])):
            print(f"{name}: identical ({len(a[name])} records)")
        else:
            differs += 1
            print(f"{name}: DIFFERS (first at record {first})")
    return 1 if differs else 0


if __name__ == "__main__":
    sys.exit(main())
