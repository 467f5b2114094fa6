"""Kill/resume audit of the demo campaign: does an interrupted night end like an uninterrupted one?

    python bench/bench_resume.py [--config configs/runs/demo-sim.yaml] [--out /tmp/linecal-bench-resume]
                                 [--kills 2] [--at 0.3] [--readings rendered|analytic]

Runs the campaign once without interruption (the reference), then again in a fresh folder,
killed with SIGKILL ``--kills`` times and resumed with the same command until it finishes:
run k is killed once the night has stored ``k × --at`` of the reference's poses, a random
part of one point's time later (seeded), so that every kill lands in the middle of a point
whatever the load of the machine. Prints, for both nights, the
poses and sets (done / aborted), every set's identification condition number, and how the
resumed night's accepted poses compare with the reference's: keys in common, keys whose
stored joints are bit-identical, and keys stored on another wrist branch (|Δq4| > 90°).
"""

from __future__ import annotations

import argparse
import json
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import yaml

from linecal_env.shipped import shipped_config
from scheduler.run_config import load_run_config, resolve
from scheduler.store import CampaignStore


def _run_file(config: str, out: Path, readings: str | None) -> Path:
    cfg, base = load_run_config(config)
    data = yaml.safe_load(Path(config).read_text())
    data["output"] = str(out)
    data["backend"]["cell"] = str(resolve(base, cfg.backend.cell))
    if readings:
        data["readings"] = readings
    out.parent.mkdir(parents=True, exist_ok=True)
    path = out.parent / (out.name + ".yaml")
    path.write_text(yaml.safe_dump(data))
    return path


def _night(run_file: Path) -> list[str]:
    return [sys.executable, "-m", "scheduler.cli", "run", str(run_file), "--no-progress", "--no-report"]


def _summary(db: Path) -> dict:
    with CampaignStore(db, readonly=True) as store:
        poses = {(p["set_id"], p["line"], p["roll"], p["point"]): np.array([p[f"q{i}"] for i in range(1, 7)])
                 for p in store.poses()}
        sets = store.sets()
        results = store.results()
        events = [e for e in store.events() if e["kind"] == "nominal_disturbed"]
    return {
        "poses": poses,
        "done": sum(s["status"] == "done" for s in sets),
        "aborted": sum(s["status"] == "aborted" for s in sets),
        "reasons": [s["reason"] for s in sets if s["status"] == "aborted"],
        "condition": {k: r.get("condition_number") for k, r in results.items()},
        "disturbed": len(events),
    }


def _stored(db: Path) -> int:
    if not db.exists():
        return 0
    with CampaignStore(db, readonly=True, check="none") as store:
        return len(store.poses())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default=str(shipped_config("runs", "demo-sim")))
    parser.add_argument("--out", default="/tmp/linecal-bench-resume")
    parser.add_argument("--kills", type=int, default=2)
    parser.add_argument("--at", type=float, default=0.3, help="kill each run after this fraction of the night more")
    parser.add_argument("--seed", type=int, default=14)
    parser.add_argument("--readings", choices=("rendered", "analytic"), default=None)
    args = parser.parse_args()
    root = Path(args.out)
    shutil.rmtree(root, ignore_errors=True)
    ref_file = _run_file(args.config, root / "reference", args.readings)
    t0 = time.perf_counter()
    subprocess.run(_night(ref_file), check=True, stdout=subprocess.DEVNULL)
    wall = time.perf_counter() - t0
    kill_file = _run_file(args.config, root / "killed", args.readings)
    total = len(_summary(root / "reference" / "campaign.sqlite")["poses"])
    per_point = wall / max(total, 1)
    rng = np.random.default_rng(args.seed)
    db = root / "killed" / "campaign.sqlite"
    for k in range(1, args.kills + 1):
        proc = subprocess.Popen(_night(kill_file), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        while proc.poll() is None and _stored(db) < k * args.at * total:
            time.sleep(0.2)
        time.sleep(float(rng.uniform(0.2, 0.8)) * per_point)
        proc.send_signal(signal.SIGKILL)
        print(f"kill {k}: exit {proc.wait()} with {_stored(db)} poses stored")
    t1 = time.perf_counter()
    subprocess.run(_night(kill_file), check=True, stdout=subprocess.DEVNULL)
    resumed_wall = time.perf_counter() - t1
    ref, killed = _summary(root / "reference" / "campaign.sqlite"), _summary(root / "killed" / "campaign.sqlite")
    shared = sorted(set(ref["poses"]) & set(killed["poses"]))
    identical = sum(np.array_equal(ref["poses"][k], killed["poses"][k]) for k in shared)
    flipped = sum(abs(ref["poses"][k][3] - killed["poses"][k][3]) > np.radians(90) for k in shared)
    print(f"reference: wall {wall:.0f} s; {len(ref['poses'])} poses, {ref['done']} sets done, "
          f"{ref['aborted']} aborted; "
          f"condition numbers {json.dumps(ref['condition'])}")
    print(f"killed {args.kills}x, each after {args.at:.0%} more of the night: last run {resumed_wall:.0f} s; "
          f"{len(killed['poses'])} poses, "
          f"{killed['done']} sets done, {killed['aborted']} aborted {killed['reasons']}; "
          f"nominal_disturbed events {killed['disturbed']}; condition numbers {json.dumps(killed['condition'])}")
    print(f"keys in common {len(shared)}, bit-identical joints {identical}, on another wrist branch {flipped}")


if __name__ == "__main__":
    main()
