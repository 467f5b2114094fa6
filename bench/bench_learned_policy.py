"""Benchmark: the learned policy against the image-Jacobian servo (issue 16 item 5's targets).

    linecal bench --suite standard --policies jacobian,learned --workers 2 --json suite.json
    python bench/bench_learned_policy.py suite.json [--tensorboard TB/PPO_1 --plot docs/img/learned_policy_curve.png]

Reads the standard suite's JSON (both shipped robots × analytic/rendered × 3/5 px ×
disturbances on/off, start states of seed 0: never seen in training, which draws its start
states from the training seed and its arms' errors at random) and prints, per case, both
policies' success and moves (median / p90; a jog is two moves) and whether the learned policy
meets the targets: success ≥ 99 %, median moves ≤ the Jacobian's, p90 ≤ the Jacobian's + 2.
Exit 1 if a 3 px case misses one (the issue's bar; the 5 px cases are printed beside them).

``--tensorboard``: a training run's SB3 logs (``linecal train --tensorboard DIR`` →
``DIR/PPO_1``); ``--plot`` then draws its learning curve — the training episodes' acceptance
rate and moves per accepted episode against agent steps (stochastic actions, the start offsets
of training) — with the held-out medians of the suite as lines.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

TARGET_SUCCESS = 0.99
P90_SLACK_MOVES = 2.0


def check(case: dict) -> tuple[bool, str]:
    """Whether the learned policy meets the targets in one suite case, and the table row."""
    jac, learned = case["summary"]["jacobian"], case["summary"]["learned"]
    ok = (learned["success_rate"] >= TARGET_SUCCESS and learned["moves_median"] <= jac["moves_median"]
          and learned["moves_p90"] <= jac["moves_p90"] + P90_SLACK_MOVES)
    row = (f"| {case['robot']} | {case['readings']} | {case['threshold_px']:g} px | "
           f"{'on' if case['disturbances'] else 'off'} | {100 * jac['success_rate']:.1f} % | "
           f"{jac['moves_median']:.0f} / {jac['moves_p90']:.1f} | {100 * learned['success_rate']:.1f} % | "
           f"{learned['moves_median']:.0f} / {learned['moves_p90']:.1f} | {'yes' if ok else '**no**'} |")
    return ok, row


def learning_curve(tb_dir: Path) -> dict[str, list[tuple[int, float]]]:
    """(step, value) of the training's episode length and acceptance rate from SB3's TB logs."""
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    events = EventAccumulator(str(tb_dir))
    events.Reload()
    return {tag: [(e.step, e.value) for e in events.Scalars(tag)]
            for tag in ("rollout/ep_len_mean", "rollout/success_rate") if tag in events.Tags()["scalars"]}


def plot_curve(curve: dict[str, list[tuple[int, float]]], held_out: dict[str, float], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    steps, length = zip(*curve["rollout/ep_len_mean"])
    ax1.plot([s / 1e6 for s in steps], [2 * v for v in length], color="C0", label="training episodes (stochastic)")
    merged: dict[float, list[str]] = {}  # lines of equal height drawn once, their labels joined
    for name, value in sorted(held_out.items()):
        merged.setdefault(value, []).append(name)
    for i, (value, names) in enumerate(sorted(merged.items())):
        ax1.axhline(value, color=f"C{i + 1}", ls="--", lw=1.2, label="; ".join(names))
    ax1.set_ylabel("moves per episode")
    ax1.set_title("training: mean (stochastic actions); dashed: held-out median, analytic 3 px", fontsize=9)
    ax1.set_ylim(0, 17)
    ax1.legend(fontsize=8)
    ax1.grid(alpha=0.3)
    steps, rate = zip(*curve["rollout/success_rate"])
    ax2.plot([s / 1e6 for s in steps], [100 * v for v in rate], color="C0")
    ax2.set_ylabel("accepted within 8 jogs (%)")
    ax2.set_xlabel("agent steps (millions)")
    ax2.set_ylim(0, 101)
    ax2.grid(alpha=0.3)
    fig.suptitle("Learned policy: PPO on the batched simulator, 256 arms")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    print(f"wrote {path}")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("suite_json", type=Path)
    parser.add_argument("--tensorboard", type=Path, help="a training run's TensorBoard folder (…/PPO_1)")
    parser.add_argument("--plot", type=Path, help="learning-curve PNG (needs --tensorboard)")
    args = parser.parse_args()
    suite = json.loads(args.suite_json.read_text())
    cases = [c for c in suite["cases"] if {"jacobian", "learned"} <= set(c["summary"])]
    if not cases:
        print(f"{args.suite_json}: no case ran both jacobian and learned", file=sys.stderr)
        return 2
    print(f"suite {suite['suite']['name']}, seed {suite['suite']['seed']}, {suite['run']['machine']}, "
          f"wall {suite['run']['wall_s']:.0f} s")
    print("| robot | readings | threshold | disturbances | jacobian success | jacobian moves med / p90 "
          "| learned success | learned moves med / p90 | meets targets |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    missed = 0
    for case in cases:
        ok, row = check(case)
        print(row)
        missed += (not ok) and case["threshold_px"] == 3
    print(f"3 px cases missing a target: {missed}")
    if args.plot is not None:
        if args.tensorboard is None:
            parser.error("--plot needs --tensorboard")
        analytic = [c for c in cases if c["readings"] == "analytic" and c["threshold_px"] == 3 and c["disturbances"]]
        held_out = {f"{name}, {c['robot']}": c["summary"][name]["moves_median"]
                    for c in analytic for name in ("learned", "jacobian")}
        plot_curve(learning_curve(args.tensorboard), held_out, args.plot)
    return 1 if missed else 0


if __name__ == "__main__":
    sys.exit(main())
