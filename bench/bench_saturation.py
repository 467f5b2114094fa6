"""Benchmark: cross detection against the share of clipped (saturated) arm cross-sections.

    python bench/bench_saturation.py [--seeds 12] [--shares 0,10,20,30,40,50,60] [--overexposed 2,4,10]
                                     [--speckle 0.3,0.8] [--estimators] [--label new]

Frames are the detection benchmark's nominal 2560x1920 frames (:mod:`bench_detect`: the
renderer's default spec, centre within +-100 px and angle within +-3 deg of upright) made
brighter until a given share of the arms' cross-sections clips at full scale. The share is
measured on the image, independently of the detector: cross-sections every pixel along each
arm from 10 % to 90 % of its length (the centre, where the two lines add, left out), each
clipped when a pixel within 3 profile sigmas of the line's true centre reads full scale.
For each share the laser brightness (``peak_fraction``) is found by bisection on two frames;
``--overexposed`` adds lasers that many times brighter than full scale (every core clipped).
Every share sees the same seeds (centre, angle, dot pattern), so rows differ by light only.
Two lasers: the nominal one (speckle contrast 0.3) and a bright, strongly speckled one (0.8).

Per share: frames measured / refused (and why), centre error (radial rms, px), angle error
(rms, deg), and the stated sigmas' honesty (std of error / stated sigma per axis; 1 = honest).
The script uses only the detector's public API, so the same command run on an older tree
(``PYTHONPATH=OLD_TREE python bench/bench_saturation.py --label old``) gives the old
behaviour's column.

``--estimators`` adds a per-cross-section comparison on upright crosses: the detector's
windowed centroid over a window symmetric about the line, the midpoint of the two
half-level crossings (linear interpolation on each flank), and a Gaussian fitted to the
unclipped flank pixels only (a parabola in log intensity), each against the true centre.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import time
from dataclasses import dataclass, field

import cv2
import numpy as np
from machine_info import machine

from linecal_env.optics.cross_image import CrossImageSpec, render_cross
from linecal_env.vision import DetectionError, detect_cross

NOMINAL = CrossImageSpec()
_SIGMA_EFF_CENTRE = math.sqrt(NOMINAL.line_sigma_px**2 + NOMINAL.blur_sigma_px**2 + 1 / 12)


def frame_spec(rng: np.random.Generator, peak: float, speckle: float) -> CrossImageSpec:
    return dataclasses.replace(
        NOMINAL,
        angle_deg=rng.uniform(-3.0, 3.0),
        centre_u=NOMINAL.u0 + rng.uniform(-100.0, 100.0),
        centre_v=NOMINAL.v0 + rng.uniform(-100.0, 100.0),
        peak_fraction=peak,
        speckle_contrast=speckle,
    )


def clipped_share(image: np.ndarray, spec: CrossImageSpec) -> float:
    """Share of the arms' cross-sections (10-90 % of each arm) with a pixel at full scale
    within 3 profile sigmas of the true line (measured on the image, not by the detector)."""
    full = spec.full_scale
    s = np.arange(0.1, 0.9, 1.0 / spec.arm_half_length_px) * spec.arm_half_length_px
    reach = 3.0 * math.sqrt(spec.line_sigma_end_px**2 + spec.blur_sigma_px**2)
    d = np.arange(-math.ceil(reach), math.ceil(reach) + 1)
    flags = []
    for k in range(4):
        phi = math.radians(spec.angle_deg + 90.0 * k)
        along = np.array([math.cos(phi), -math.sin(phi)])
        across = np.array([math.sin(phi), math.cos(phi)])
        u = spec.u0 + s[:, None] * along[0] + d[None, :] * across[0]
        v = spec.v0 + s[:, None] * along[1] + d[None, :] * across[1]
        cols = np.clip(np.rint(u).astype(int), 0, spec.width - 1)
        rows = np.clip(np.rint(v).astype(int), 0, spec.height - 1)
        flags.append((image[rows, cols] >= full).any(axis=1))
    return float(np.mean(np.concatenate(flags)))


def peak_for_share(share: float, speckle: float, probes: int = 2, steps: int = 9) -> float:
    """``peak_fraction`` (of full well) at which ``share`` of the cross-sections clip."""
    if share <= 0.0:
        return NOMINAL.peak_fraction

    def measured(peak: float) -> float:
        values = []
        for seed in range(probes):
            rng = np.random.default_rng([seed, 7331])
            spec = frame_spec(rng, peak, speckle)
            values.append(clipped_share(render_cross(spec, rng)[0], spec))
        return float(np.mean(values))

    lo, hi = 0.3, 3.0
    for _ in range(steps):  # share grows with peak: bisect in log(peak)
        mid = math.sqrt(lo * hi)
        lo, hi = (mid, hi) if measured(mid) < share else (lo, mid)
    return math.sqrt(lo * hi)


@dataclass
class Tally:
    """Errors of the frames of one condition, and the refusals by reason."""

    share: list[float] = field(default_factory=list)
    du: list[float] = field(default_factory=list)
    dv: list[float] = field(default_factory=list)
    dangle: list[float] = field(default_factory=list)
    z: list[tuple[float, float, float]] = field(default_factory=list)
    sigma_radial: list[float] = field(default_factory=list)
    refused: dict[str, int] = field(default_factory=dict)
    messages: list[str] = field(default_factory=list)

    def row(self) -> str:
        n = len(self.du)
        refused = ", ".join(f"{k} {v}" for k, v in sorted(self.refused.items())) or "0"
        if not n:
            return f"{np.mean(self.share):.0%} | 0 | {refused} | - | - | - | -"
        centre = math.sqrt(np.mean(np.square(self.du) + np.square(self.dv)))
        angle = math.sqrt(np.mean(np.square(self.dangle)))
        z = np.array(self.z)
        z_std = "/".join(f"{x:.2f}" for x in z.std(axis=0)) if n > 2 else "-"
        return (f"{np.mean(self.share):.0%} | {n} | {refused} | {centre:.4f} | {angle:.4f} | "
                f"{np.median(self.sigma_radial):.4f} | {z_std}")


def run_condition(peak: float, speckle: float, seeds: int) -> Tally:
    tally = Tally()
    for seed in range(seeds):
        rng = np.random.default_rng([seed, 4242])
        spec = frame_spec(rng, peak, speckle)
        image, truth = render_cross(spec, rng)
        tally.share.append(clipped_share(image, spec))
        try:
            d = detect_cross(image)
        except DetectionError as error:
            tally.refused[error.reason] = tally.refused.get(error.reason, 0) + 1
            if len(tally.messages) < 1:
                tally.messages.append(str(error))
            continue
        du, dv = d.u - truth.u, d.v - truth.v
        dangle = (d.angle_deg - truth.angle_deg + 45.0) % 90.0 - 45.0
        tally.du.append(du)
        tally.dv.append(dv)
        tally.dangle.append(dangle)
        tally.z.append((du / d.sigma_u, dv / d.sigma_v, dangle / d.sigma_angle_deg))
        tally.sigma_radial.append(math.hypot(d.sigma_u, d.sigma_v))
    return tally


# -- per cross-section: three estimators of a clipped profile's centre ----------------------

def _strips_of_upright_arm(image: np.ndarray, spec: CrossImageSpec, half: int) -> tuple[np.ndarray, np.ndarray]:
    """Columns across the right arm of an upright cross (20-80 % of the arm): (values, first row)."""
    u = np.arange(int(spec.u0 + 0.2 * spec.arm_half_length_px), int(spec.u0 + 0.8 * spec.arm_half_length_px))
    first = int(round(spec.v0)) - half
    values = image[first:first + 2 * half + 1, u].T.astype(np.float64)
    return values, np.full(u.size, first)


def _windowed_centroid(values: np.ndarray, first: np.ndarray, centre: float, half_width: float,
                       background: np.ndarray) -> np.ndarray:
    """The detector's centroid: background removed, window symmetric about ``centre``."""
    d = first[:, None] + np.arange(values.shape[1])[None, :] - centre
    window = np.clip(half_width + 0.5 - np.abs(d), 0.0, 1.0)
    w = window * (values - background[:, None])
    return centre + (w * d).sum(axis=1) / w.sum(axis=1)


def _half_level_midpoint(values: np.ndarray, first: np.ndarray, background: np.ndarray) -> np.ndarray:
    """Midpoint of the two crossings of half the peak (clipped: half the full scale)."""
    out = np.full(values.shape[0], np.nan)
    for i, row in enumerate(values):
        level = background[i] + 0.5 * (row.max() - background[i])
        above = np.flatnonzero(row >= level)
        lo, hi = above[0], above[-1]
        if lo == 0 or hi == row.size - 1:
            continue
        left = lo - 1 + (level - row[lo - 1]) / (row[lo] - row[lo - 1])
        right = hi + (row[hi] - level) / (row[hi] - row[hi + 1])
        out[i] = first[i] + 0.5 * (left + right)
    return out


def _flank_gaussian(values: np.ndarray, first: np.ndarray, background: np.ndarray, full_scale: float,
                    noise: float) -> np.ndarray:
    """Gaussian fitted to the unclipped pixels above 10 noise sigmas: weighted least squares of
    a parabola to log(excess) (weights excess^2, the log's inverse variance for additive noise)."""
    excess = values - background[:, None]
    x = np.arange(values.shape[1], dtype=float)
    use = (values < full_scale) & (excess > 10.0 * noise)
    w = np.where(use, np.maximum(excess, 1e-9) ** 2, 0.0)
    y = np.where(use, np.log(np.maximum(excess, 1e-9)), 0.0)
    design = np.stack([np.ones_like(x), x, x * x], axis=1)
    out = np.full(values.shape[0], np.nan)
    for i in range(values.shape[0]):
        if np.count_nonzero(use[i]) < 4:
            continue
        a = design.T @ (w[i][:, None] * design)
        b = design.T @ (w[i] * y[i])
        c0, c1, c2 = np.linalg.solve(a, b)
        if c2 < 0:
            out[i] = first[i] - c1 / (2.0 * c2)
    return out


def estimator_table(shares: list[float], speckle: float, frames: int = 3) -> str:
    rows = [f"| clipped cross-sections (speckle {speckle:g}) | windowed centroid (detector) rms px | "
            "half-level edge midpoint rms px | Gaussian on unclipped flanks rms px |", "|---|---|---|---|"]
    half = math.ceil(3.5 * math.sqrt(NOMINAL.line_sigma_end_px**2 + NOMINAL.blur_sigma_px**2)) + 4
    for share in shares:
        peak = peak_for_share(share, speckle)
        errors: dict[str, list[np.ndarray]] = {"centroid": [], "midpoint": [], "flank": []}
        measured = []
        for seed in range(frames):
            spec = dataclasses.replace(NOMINAL, angle_deg=0.0, centre_v=NOMINAL.v0 + 0.1 + 0.37 * seed,
                                       peak_fraction=peak, speckle_contrast=speckle)
            image, truth = render_cross(spec, seed)
            measured.append(clipped_share(image, spec))
            values, first = _strips_of_upright_arm(image, spec, half)
            background = 0.5 * (values[:, :3].mean(axis=1) + values[:, -3:].mean(axis=1))
            noise = spec.read_noise_e * spec.full_scale / spec.full_well_e
            errors["centroid"].append(_windowed_centroid(values, first, truth.v, 3.0 * 1.1 * _SIGMA_EFF_CENTRE,
                                                         background) - truth.v)
            errors["midpoint"].append(_half_level_midpoint(values, first, background) - truth.v)
            errors["flank"].append(_flank_gaussian(values, first, background, spec.full_scale, max(noise, 1.0))
                                   - truth.v)
        cells = []
        for key in ("centroid", "midpoint", "flank"):
            e = np.concatenate(errors[key])
            ok = np.isfinite(e)
            cells.append(f"{math.sqrt(np.mean(e[ok] ** 2)):.3f}"
                         + ("" if ok.all() else f" ({np.mean(~ok):.0%} failed)"))
        rows.append(f"| {np.mean(measured):.0%} | " + " | ".join(cells) + " |")
    return "\n".join(rows)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=12, help="frames per share")
    parser.add_argument("--shares", default="0,10,20,30,40,50,60", help="clipped cross-sections, percent")
    parser.add_argument("--overexposed", default="2,4,10", help="extra rows: peak at these multiples of full well")
    parser.add_argument("--speckle", default="0.3,0.8", help="speckle contrasts of the lasers")
    parser.add_argument("--estimators", action="store_true", help="add the per-cross-section estimator comparison")
    parser.add_argument("--label", default="this tree", help="names the code measured in the output")
    args = parser.parse_args()
    cv2.setNumThreads(1)
    shares = [float(x) / 100.0 for x in args.shares.split(",")]
    started = time.perf_counter()
    print(f"machine: {machine('OpenCV ' + cv2.__version__)}, cv2 threads 1; code: {args.label}")
    for speckle in (float(x) for x in args.speckle.split(",")):
        print(f"\nspeckle contrast {speckle:g}, {args.seeds} frames per share ({args.label}):\n")
        print("| target | peak (of full well) | clipped (measured) | measured | refused | centre rms px | "
              "angle rms deg | stated radial sigma px (median) | error/sigma std u/v/angle |")
        print("|---|---|---|---|---|---|---|---|---|")
        examples = []
        rows = [(f"{share:.0%}", peak_for_share(share, speckle)) for share in shares]
        rows += [(f"{float(x):g}x full scale", float(x)) for x in args.overexposed.split(",") if x]
        for label, peak in rows:
            tally = run_condition(peak, speckle, args.seeds)
            print(f"| {label} | {peak:.3f} | {tally.row()} |")
            examples += tally.messages
        for message in examples[:1]:
            print(f"\nfirst refusal: {message}")
        if args.estimators:
            print()
            print(estimator_table(shares, speckle))
    print(f"\nwall time {time.perf_counter() - started:.0f} s")


if __name__ == "__main__":
    main()
