"""Diagnostic: do two versions of the detector give the same outputs on the same frames?

    python bench/diag_detect_same.py frames FRAMES.npz                # render the frames once
    python bench/diag_detect_same.py dump FRAMES.npz OUT.pkl          # run this checkout's detector
    PYTHONPATH=/path/to/other/checkout python bench/diag_detect_same.py dump FRAMES.npz OLD.pkl
    python bench/diag_detect_same.py compare OLD.pkl OUT.pkl          # largest differences

Frames: the 1280x960 default-cell frames of ``bench_detect.py --cell-only`` (60 for 30 jogs),
stress frames (``bench_detect.random_spec``) at 2560x1920 and scaled to 1280x960, and nominal
frames with clipped cores (peak 1.5-4x full scale). Each is measured by both methods (robust,
thesis); ``dump`` stores every number of each result (or the refusal's reason), ``compare``
prints the largest difference per kind (px, deg, sigmas) and any differing refusal or count.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import pickle
from pathlib import Path

import numpy as np
from bench_detect import NOMINAL, cell_frames, random_spec

from linecal_env.optics.cross_image import render_cross
from linecal_env.vision import DetectionError, DetectSettings, detect_cross

METHODS = ("robust", "thesis")


def _half_size(spec):
    """A stress spec scaled to a 1280x960 frame (positions and lengths halved)."""
    return dataclasses.replace(
        spec, width=1280, height=960, centre_u=639.5 + (spec.centre_u - NOMINAL.u0) / 2,
        centre_v=479.5 + (spec.centre_v - NOMINAL.v0) / 2, arm_half_length_px=spec.arm_half_length_px / 2)


def make_frames(path: Path, poses: int, stress: int, clipped: int) -> None:
    images = [image for image, _ in cell_frames(poses)]
    for seed in range(stress):
        rng = np.random.default_rng([seed, 999])
        spec = random_spec(rng)
        images.append(render_cross(spec, rng)[0])
        images.append(render_cross(_half_size(spec), np.random.default_rng([seed, 998]))[0])
    for seed in range(clipped):
        rng = np.random.default_rng([seed, 997])
        spec = dataclasses.replace(NOMINAL, angle_deg=rng.uniform(-20, 20), peak_fraction=rng.uniform(1.5, 4.0),
                                   bit_depth=int(rng.choice([8, 12])))
        images.append(render_cross(spec, rng)[0])
    np.savez_compressed(path, *images)
    print(f"{len(images)} frames -> {path}")


def _numbers(result) -> dict:
    """Every field of a detection, flattened to name -> number."""
    flat = {}
    for key, value in result.to_dict().items():
        if isinstance(value, dict):
            for sub, item in value.items():
                flat[f"{key}.{sub}"] = item
        else:
            flat[key] = value
    return flat


def dump(frames: Path, out: Path) -> None:
    data = np.load(frames)
    params = {method: DetectSettings(method=method) for method in METHODS}
    results = []
    for name in sorted(data.files, key=lambda s: int(s.split("_")[1])):
        image = data[name]
        for method in METHODS:
            try:
                results.append(_numbers(detect_cross(image, params[method])))
            except DetectionError as error:
                results.append({"refused": error.reason})
    out.write_bytes(pickle.dumps(results))
    refused = sum("refused" in r for r in results)
    print(f"{len(results)} results ({len(data.files)} frames x {len(METHODS)} methods, {refused} refused) -> {out}")


def _kind(key: str) -> str:
    if "sigma" in key:
        return "sigmas"
    if "angle" in key or "skew" in key:
        return "deg"
    if key.endswith(("u", "v", "offset_px", "residual_rms_px", "arm_width_px", "ref_px")):
        return "px"
    return "other"


def compare(old_path: Path, new_path: Path) -> bool:
    old, new = pickle.loads(old_path.read_bytes()), pickle.loads(new_path.read_bytes())
    assert len(old) == len(new), (len(old), len(new))
    worst: dict[str, tuple[float, str]] = {}
    mismatches = []
    for i, (a, b) in enumerate(zip(old, new)):
        if a.keys() != b.keys():
            mismatches.append(f"result {i}: {a.get('refused', 'measured')} vs {b.get('refused', 'measured')}")
            continue
        for key, x in a.items():
            y = b[key]
            if isinstance(x, float) and isinstance(y, float):
                diff = 0.0 if x == y or (math.isnan(x) and math.isnan(y)) else abs(x - y)
                kind = _kind(key.split(".")[-1])
                if diff >= worst.get(kind, (-1.0, ""))[0]:
                    worst[kind] = (diff, f"result {i} {key}")
            elif x != y:
                mismatches.append(f"result {i} {key}: {x!r} vs {y!r}")
    print(f"{len(old)} results, {sum('refused' in r for r in old)} refused in the first")
    for kind, (diff, where) in sorted(worst.items()):
        print(f"  max |difference| {kind}: {diff:.3g} ({where})")
    print(f"  differing refusals or counts: {len(mismatches)}")
    for line in mismatches[:20]:
        print("   ", line)
    return not mismatches


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("frames")
    p.add_argument("out", type=Path)
    p.add_argument("--cell-poses", type=int, default=30)
    p.add_argument("--stress", type=int, default=60, help="stress specs, each at both sizes")
    p.add_argument("--clipped", type=int, default=20)
    p = sub.add_parser("dump")
    p.add_argument("frames", type=Path)
    p.add_argument("out", type=Path)
    p = sub.add_parser("compare")
    p.add_argument("old", type=Path)
    p.add_argument("new", type=Path)
    args = parser.parse_args()
    if args.command == "frames":
        make_frames(args.out, args.cell_poses, args.stress, args.clipped)
    elif args.command == "dump":
        dump(args.frames, args.out)
    else:
        raise SystemExit(0 if compare(args.old, args.new) else 1)


if __name__ == "__main__":
    main()
