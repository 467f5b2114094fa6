"""Benchmark: the batched vector env of two checkouts, stepped side by side (paired chunks).

    python bench/bench_vector_paired.py <checkout of main> [--chunks 8] [--chunk-steps 5] [--num-envs 256]

On a shared VM whose speed changes within seconds, two runs one after the other compare
poorly. This starts one process per checkout (this one's and ``<checkout>``, each with its
own PYTHONPATH), both reset with seed 0 and fed the same small random actions (±0.05), and
alternates them chunk by chunk (who goes first alternates too): chunk k of both is the same
work on nearly the same machine. Prints env-steps per second (CPU of each process; wall) and
the per-chunk ratio other / this checkout's CPU time.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parents[1]


def serve(num_envs: int) -> None:
    """Step the vector env as asked on stdin (a number of steps per line): CPU s, wall s per chunk."""
    import gymnasium as gym

    import linecal_env  # noqa: F401  (registers the ids)

    vec = gym.make_vec("LineCal-Sim-v0", num_envs=num_envs, vectorization_mode="vector_entry_point",
                       readings="analytic")
    rng = np.random.default_rng(0)
    vec.reset(seed=0)

    def run(n: int) -> None:
        for _ in range(n):
            vec.step(rng.uniform(-0.05, 0.05, (num_envs, 6)).astype(np.float32))

    run(3)  # warm-up (compiled kernels load, caches)
    print(f"ready {linecal_env.__file__}", flush=True)
    for line in sys.stdin:
        c, w = time.process_time(), time.perf_counter()
        run(int(line))
        print(time.process_time() - c, time.perf_counter() - w, flush=True)
    vec.close()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("other", nargs="?", help="checkout to compare with (its root directory)")
    parser.add_argument("--chunks", type=int, default=8)
    parser.add_argument("--chunk-steps", type=int, default=5)
    parser.add_argument("--num-envs", type=int, default=256)
    parser.add_argument("--serve", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.serve:
        serve(args.num_envs)
        return
    if not args.other:
        parser.error("give the checkout to compare with")
    procs = {}
    for name, root in (("this", HERE), ("other", Path(args.other).resolve())):
        env = dict(os.environ, PYTHONPATH=str(root))
        p = subprocess.Popen([sys.executable, str(Path(__file__).resolve()), "--serve", "--num-envs",
                              str(args.num_envs)],
                             stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True,
                             env=env)
        assert p.stdin is not None and p.stdout is not None
        ready = p.stdout.readline().split()
        print(f"{name}: {ready[1] if len(ready) > 1 else '?'}")
        procs[name] = p
    cpu: dict[str, list[float]] = {k: [] for k in procs}
    wall: dict[str, list[float]] = {k: [] for k in procs}
    for i in range(args.chunks):
        for name in (("this", "other") if i % 2 == 0 else ("other", "this")):
            p = procs[name]
            assert p.stdin is not None and p.stdout is not None
            p.stdin.write(f"{args.chunk_steps}\n")
            p.stdin.flush()
            c, w = map(float, p.stdout.readline().split())
            cpu[name].append(c)
            wall[name].append(w)
    for p in procs.values():
        assert p.stdin is not None
        p.stdin.close()
        p.wait()
    steps = args.num_envs * args.chunk_steps
    print(f"{args.chunks} chunks of {args.chunk_steps} steps, N = {args.num_envs}; load average "
          f"{' '.join(open('/proc/loadavg').read().split()[:3])}")
    for name in procs:
        c, w = np.array(cpu[name]), np.array(wall[name])
        print(f"{name:5s}: CPU median {steps / np.median(c):,.0f} env-steps/s ({steps / c.max():,.0f}–"
              f"{steps / c.min():,.0f}), all chunks {steps * len(c) / c.sum():,.0f}; wall median "
              f"{steps / np.median(w):,.0f}")
    ratio = np.array(cpu["other"]) / np.array(cpu["this"])
    print(f"other / this CPU per chunk: median {np.median(ratio):.2f} ({ratio.min():.2f}–{ratio.max():.2f}), "
          f"all chunks {np.sum(cpu['other']) / np.sum(cpu['this']):.2f}")


if __name__ == "__main__":
    main()
