"""Background level, pixel noise and full scale of a frame: the yardsticks of every threshold.

Image units: DN for integer frames, the frame's own units for float frames.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from linecal_env.vision.image_io import saturation_level
from linecal_env.vision.order_stats import integer_median, median
from linecal_env.vision.robust_constants import MAD_TO_SIGMA

_NOISE_ROWS = 24  # rows sampled for the noise estimate


@dataclass(frozen=True)
class FrameStats:
    """Background level and per-pixel noise (image units, DN for integer frames)."""

    background: float
    noise_sigma: float
    saturation: float | None  # value of a saturated pixel; None if unknown


def frame_stats(image: np.ndarray, bit_depth: int | None = None) -> FrameStats:
    """Median background and robust per-pixel noise sigma from a sample of rows.

    Noise comes from second differences along rows, ``x[i-1] - 2 x[i] + x[i+1]`` (variance
    6 sigma^2), which cancel smooth ambient gradients; first by their MAD and then as a
    trimmed rms, so that 8-bit frames with sub-DN noise, whose MAD is 0, still get a
    sensible value. The floor is the quantisation noise of one step.
    """
    step = max(1, image.shape[0] // _NOISE_ROWS)
    rows = image[::step].astype(np.float32)
    second = (rows[:, :-2] - 2.0 * rows[:, 1:-1] + rows[:, 2:]).ravel()
    if image.dtype.kind in "ui":
        quantum = 1.0
    else:
        # Float frames are often scaled integers: their step is the smallest difference.
        steps = np.abs(np.diff(rows[0]))
        steps = steps[steps > 0]
        quantum = float(steps.min()) if steps.size else 0.0
    root6 = math.sqrt(6.0)
    magnitude = np.abs(second)
    # From a uint8 frame, |second| is a whole number up to 1020: its median from a histogram.
    mad = integer_median(magnitude.astype(np.intp)) if image.dtype == np.uint8 else median(magnitude)
    sigma_mad = MAD_TO_SIGMA * mad / root6
    cut = max(5.0 * sigma_mad * root6, 4.0 * quantum)
    core = second[magnitude <= cut] if cut > 0 else second[:0]
    sigma = float(np.sqrt(np.mean(core.astype(np.float64) ** 2) / 6.0)) if core.size else sigma_mad
    floor = max(quantum / math.sqrt(12.0), 1e-6 * max(float(np.abs(rows).max()), 1e-12))
    background = median(rows[:, ::4].ravel())
    return FrameStats(background, max(sigma, floor), saturation_level(image, bit_depth))
