"""The thesis's "complex simulation" (Section 4.2, Table 4.6) with the adjustment loop in the env.

FANUC S-420iF stand-in, Table 4.2 errors, the Table 4.1 line walked back from the box
(configs/cells/thesis_fanuc.yaml), rendered camera frames with cross detection in the loop,
the thesis's policy at the 3 px threshold (experimental order of 5.1.1: the simulation order
of 4.2.4 never adjusts the roll, which the cell's cross angle shows); then identification of
the joint offsets with the thesis's psi method (first stage, as Table 4.6) and with LineCal's
constraint method (which also uses the residual readings). Then the same line with four
rolls, to show what the roll design adds.

    python bench/bench_thesis_adjustment.py [--points 70] [--width 1280] [--rolls 0,90,180,270]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from drivers.sim.pybullet_cell import PyBulletCell
from linecal_env.collection import collect_line
from linecal_env.env import EnvSettings, LineCalEnv
from linecal_env.identification import NoiseModel, identify, identify_thesis
from linecal_env.line_plan import LinePlan
from linecal_env.policies import JacobianPolicy, ThesisPolicy

TABLE_4_6 = {"dtheta2": (0.35, 0.3486), "dtheta3": (0.8, 0.7988), "dtheta4": (-0.7, -0.7001),
             "dtheta5": (0.2, 0.2011), "dtheta6": (0.1, 0.1012)}
JOINTS = tuple(TABLE_4_6)


def run(points: int, width: int, rolls: tuple[float, ...], policy_name: str, readings: str) -> dict:
    height = width * 3 // 4
    cell = PyBulletCell("thesis_fanuc", overrides={"cameras": {"width": width, "height": height},
                                                   "readings": {"mode": readings}})
    spacing = -58.41 * 69 / (points - 1)
    env = LineCalEnv(cell, LinePlan(cell.nominal_joints, points=points, spacing=spacing, rolls_deg=rolls),
                     EnvSettings(readings=readings, threshold_px=3.0, max_steps=60))
    policy = ThesisPolicy(order="experimental") if policy_name == "thesis" else JacobianPolicy()
    t0 = time.perf_counter()
    data, outcomes = collect_line(env, policy)
    wall = time.perf_counter() - t0
    accepted = [o for o in outcomes if o.success]
    sigma = cell.reading_repeatability()
    noise = NoiseModel(screen_mm=max(sigma[:2]), cross_angle_rad=sigma[2])
    ours = identify(cell.robot, data, noise=noise)
    thesis = identify_thesis(cell.robot, data.without_readings()).stages[0] if len(rolls) == 1 else None
    env.close()
    return {
        "rolls": rolls, "policy": policy_name, "accepted": len(accepted), "points": len(outcomes),
        "moves_median": float(np.median([o.moves for o in accepted if o.point > 0])),
        "sim_time_per_point_s": cell.time / max(1, len(outcomes)),
        "wall_s": wall, "ours": ours, "thesis": thesis,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--points", type=int, default=70)
    parser.add_argument("--width", type=int, default=1280)
    parser.add_argument("--readings", default="rendered", choices=("rendered", "analytic"))
    parser.add_argument("--policy", default="thesis", choices=("thesis", "jacobian"))
    parser.add_argument("--rolls", default="0")
    args = parser.parse_args()
    rolls = tuple(float(r) for r in args.rolls.split(","))
    r = run(args.points, args.width, rolls, args.policy, args.readings)
    print(f"rolls {rolls}, policy {r['policy']}, {args.readings} {args.width}px: "
          f"{r['accepted']}/{r['points']} points accepted, "
          f"median {r['moves_median']:.0f} moves per point, {r['sim_time_per_point_s']:.0f} s simulated per point, "
          f"wall {r['wall_s']:.0f} s")
    print("| | input (deg) | thesis Table 4.6 | error | ours, psi stage 1 | error | ours, constraint ± std | error |")
    print("|---|---|---|---|---|---|---|---|")
    ours = r["ours"]
    for name, (true, thesis_value) in TABLE_4_6.items():
        th_err = 100 * (thesis_value - true) / true
        if r["thesis"] is not None and name in r["thesis"].names:
            psi = r["thesis"].value(name)
            psi_txt = f"{np.degrees(psi):.4f} | {100 * (np.degrees(psi) - true) / true:+.2f} %"
        else:
            psi_txt = "- | -"
        if name in ours.names:
            v, s = np.degrees(ours.value(name)), np.degrees(ours.std_of(name))
            our_txt = f"{v:.4f} ± {s:.4f} | {100 * (v - true) / true:+.2f} %"
        else:
            our_txt = f"held ({ours.status(name)}) | -"
        print(f"| {name} | {true} | {thesis_value} | {th_err:+.2f} % | {psi_txt} | {our_txt} |")
    print(f"constraint method: held {list(ours.fixed)}")


if __name__ == "__main__":
    main()
