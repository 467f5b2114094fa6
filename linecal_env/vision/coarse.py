"""First look at a frame: the lit shape and a Hough estimate of the cross.

Thesis 3.3.1-3.3.2 on a block-averaged copy of the frame (about ``coarse_width_px`` wide,
so it costs a few ms at 2560x1920): threshold to black and white against a local
background, keep the cross and drop detached shapes (camera-1 side shapes, dust), find the
two lines (:mod:`linecal_env.vision.hough`) and intersect them. What can go wrong before
sub-pixel work is decided here: nothing lit, two crosses, only one line, an overexposed frame.

Frames: u = column, v = row, full-resolution px, origin at the centre of the top-left pixel.
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass
from typing import overload

import cv2
import numpy as np

from linecal_env.vision.compiled import kernels
from linecal_env.vision.errors import Ambiguous, NoCross, Saturated
from linecal_env.vision.frame_stats import FrameStats
from linecal_env.vision.hough import hough_pair
from linecal_env.vision.order_stats import percentile
from linecal_env.vision.params import DetectSettings

_BACKGROUND_BLOCK = 16  # coarse px per tile of the background map
_BRIDGE_PX = 4  # gaps in a lit shape up to about twice this (full-res px) don't split it


class _Scratch(threading.local):
    """Work arrays of one coarse frame size, per thread, reused from frame to frame.

    The coarse stage's temporaries are a few full coarse frames (1.2 MB each at 640x480 float32);
    allocated anew for every frame, each one faults in fresh pages once the allocator has given
    the previous ones back to the system: ~1,300 page faults, several ms of system time per
    1280x960 frame on a VM, more than the arithmetic.
    """

    shape: tuple[int, int] | None = None

    def at(self, shape: tuple[int, int]) -> _Scratch:
        if self.shape != shape:
            self.coarse, self.smoothed, self.background, self.excess = (np.empty(shape, np.float32) for _ in range(4))
            self.flags = np.empty(shape, bool)
            self.mask, self.grown, self.cross = (np.empty(shape, np.uint8) for _ in range(3))
            self.shape = shape
        return self


_scratch = _Scratch()


@dataclass(frozen=True)
class CoarseCross:
    """Hough estimate of the cross, in full-resolution px.

    The near-horizontal line holds the points (u', v') with ``v' = v + slope_h (u' - u)``,
    the near-vertical one those with ``u' = u + slope_v (v' - v)``. ``reach`` is how far the
    lit shape extends from the centre to the right, left, up and down (px along each
    line); ``width_h``/``width_v`` are the lines' rough thickness (px, across).
    """

    u: float
    v: float
    slope_h: float  # dv/du of the near-horizontal line
    slope_v: float  # du/dv of the near-vertical line
    reach: tuple[float, float, float, float]
    width_h: float
    width_v: float
    lit_level: float  # typical lit level above background (image units, coarse frame)
    factor: int  # block size of the coarse frame


def coarse_factor(image: np.ndarray, params: DetectSettings) -> int:
    """Block size (px) that brings the frame to about ``params.coarse_width_px`` wide."""
    return max(1, int(round(image.shape[1] / params.coarse_width_px)))


def block_average(image: np.ndarray, factor: int, out: np.ndarray | None = None) -> np.ndarray:
    """Mean of every ``factor`` x ``factor`` block (float32); ragged edges are dropped.

    ``out``: a float32 array of the result's shape to write it into."""
    if factor == 1:
        small = image
    else:
        h, w = (image.shape[0] // factor) * factor, (image.shape[1] // factor) * factor
        small = cv2.resize(image[:h, :w], (w // factor, h // factor), interpolation=cv2.INTER_AREA)
    if out is None:
        return small.astype(np.float32, copy=False)
    np.copyto(out, small, casting="unsafe")
    return out


@overload
def _to_full(coarse_px: np.ndarray, factor: int) -> np.ndarray: ...
@overload
def _to_full(coarse_px: float, factor: int) -> float: ...
def _to_full(coarse_px: np.ndarray | float, factor: int) -> np.ndarray | float:
    """Coarse pixel coordinate -> full-resolution coordinate of the block's centre."""
    return coarse_px * factor + (factor - 1) / 2.0


def background_map(coarse: np.ndarray, block: int = _BACKGROUND_BLOCK, out: np.ndarray | None = None) -> np.ndarray:
    """Smooth background of a (coarse) frame: medians of ``block``-px tiles, interpolated.

    The cross's thin lines fill only a small share of most tiles, so the median ignores them
    while following ambient gradients that a single global level can't. ``out``: a float32
    array of ``coarse``'s shape to write the map into.
    """
    h, w = coarse.shape
    block = max(2, min(block, h // 2, w // 2))
    ph, pw = -h % block, -w % block
    padded = np.pad(coarse, ((0, ph), (0, pw)), mode="reflect") if ph or pw else coarse
    tiles = padded.reshape(padded.shape[0] // block, block, padded.shape[1] // block, block)
    # Every second pixel of a tile in each direction is plenty for its median.
    tiles = tiles[:, ::2, :, ::2]
    # np.median's value (the mean of the two middle ones for an even count), from a sort: numpy
    # partitions short rows far more slowly than it sorts them.
    ordered = np.sort(tiles.transpose(0, 2, 1, 3).reshape(tiles.shape[0], tiles.shape[2], -1), axis=2)
    n = ordered.shape[2]
    medians = ordered[:, :, n // 2] if n % 2 else (ordered[:, :, n // 2 - 1] + ordered[:, :, n // 2]) / 2
    # A bright (clipped, wide) line can fill more than half of the tiles it crosses, and
    # then their median is the line, not the background (the mask would lose the arms). A
    # 3x3 grey opening of the tile grid removes such ridges of one or two tiles and keeps
    # linear ambient gradients; it replaces only tiles lifted more than half-way to the
    # brightest level, so ordinary frames keep their map.
    if min(medians.shape) >= 3:
        medians = medians.astype(np.float32)
        opened = cv2.morphologyEx(medians, cv2.MORPH_OPEN, np.ones((3, 3), np.uint8), borderType=cv2.BORDER_REPLICATE)
        lifted = medians - opened > 0.5 * (float(coarse.max()) - float(opened.min()))
        medians = np.where(lifted, opened, medians)
    size = (padded.shape[1], padded.shape[0])
    if out is not None and padded.shape == coarse.shape:
        return cv2.resize(medians.astype(np.float32), size, dst=out, interpolation=cv2.INTER_LINEAR)
    full = cv2.resize(medians.astype(np.float32), size, interpolation=cv2.INTER_LINEAR)
    if out is None:
        return full[:h, :w]
    out[...] = full[:h, :w]
    return out


def _lit_mask(coarse: np.ndarray, stats: FrameStats, factor: int, params: DetectSettings,
              quantum: float = 0.0, scratch: _Scratch | None = None) -> tuple[np.ndarray, float]:
    """Black-and-white frame (uint8 0/255) of the lit pixels, and the typical lit level.

    ``quantum``: the frame's value step (1 DN for integer frames, 0 for float ones). The mask
    and the temporaries live in ``scratch`` (default: this thread's, for ``coarse``'s shape)."""
    scratch = scratch or _scratch.at(coarse.shape)
    # A 3x3 box blur first: faint crosses still show (so they get LowContrast, not
    # NoCross) while the lines, >= 2 blocks wide, keep most of their peak.
    smoothed = cv2.blur(coarse, (3, 3), dst=scratch.smoothed, borderType=cv2.BORDER_REFLECT)
    excess = np.subtract(smoothed, background_map(smoothed, out=scratch.background), out=scratch.excess)
    # Averaging n independent pixels divides the noise by sqrt(n): factor^2 * 9 of them.
    sigma_coarse = stats.noise_sigma / (3.0 * factor)
    # The floor keeps smooth background residue out of noise-free (synthetic) frames, and out
    # of integer frames with sub-DN noise: those quantize a smooth ambient gradient into steps
    # that averaging does not divide, whose residue stays below one step (an empty 8-bit
    # 2560x1920 frame of the simulated cell: 0.6 DN, 15 times the sigma assumed here).
    brightest = float(excess.max())
    floor = max(0.05 * brightest, quantum)
    lit = np.greater(excess, max(params.detect_sigmas * sigma_coarse, floor), out=scratch.flags)
    n_lit = int(np.count_nonzero(lit))
    if n_lit < 12:
        peak = brightest / max(sigma_coarse, 1e-12)
        raise NoCross(
            f"nothing stands out of the background (brightest block {peak:.1f} noise sigmas, "
            f"need {params.detect_sigmas:g}): laser off, beam off the screen, or far too faint"
        )
    level = percentile(excess[lit], 90)
    mask = np.greater(excess, params.threshold_fraction * level, out=scratch.flags).view(np.uint8)
    np.multiply(mask, 255, out=scratch.mask)
    return scratch.mask, level


def _keep_cross_shape(mask: np.ndarray, factor: int, params: DetectSettings,
                      scratch: _Scratch | None = None) -> np.ndarray:
    """The cross's connected shape alone (uint8 0/255); raise Ambiguous on a second cross.

    Camera-1 side shapes and dust are detached from the cross, so they are separate
    components; a second component of comparable size *and* extent in both directions is
    another cross (double reflection), which no rule can choose between. Shapes are found
    on the mask dilated by about ``_BRIDGE_PX`` full-resolution px, so that speckle or a dust
    shadow that breaks an arm below the threshold doesn't cut the arm off. The result and the
    dilated mask live in ``scratch`` (default: this thread's, for the mask's shape).
    """
    scratch = scratch or _scratch.at(mask.shape)
    radius = max(1, math.ceil(_BRIDGE_PX / factor))
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * radius + 1, 2 * radius + 1))
    grown = cv2.dilate(mask, kernel, dst=scratch.grown)
    # Components of the lit part of the frame only (its bounding box), labelled block-wise (BBDT)
    # without OpenCV's statistics (several times the labelling's cost): areas from a bincount,
    # extents only of the few components large enough to matter.
    x0, y0, width, height = cv2.boundingRect(grown)
    if width == 0 or height == 0:
        raise NoCross("no lit shape after thresholding")
    box = (slice(y0, y0 + height), slice(x0, x0 + width))
    n, labels = cv2.connectedComponentsWithAlgorithm(grown[box], 8, cv2.CV_32S, cv2.CCL_BBDT)
    if n <= 1:
        raise NoCross("no lit shape after thresholding")
    jit = kernels()
    areas = (jit.label_areas(labels, n) if jit is not None else np.bincount(labels.ravel(), minlength=n))[1:]
    order = np.argsort(areas)[::-1] + 1
    main = order[0]

    def extent(label: int) -> tuple[int, int, float, float]:
        """Width, height and centre (coarse px, frame) of component ``label``."""
        x, y, w, h = cv2.boundingRect(cv2.compare(labels, int(label), cv2.CMP_EQ))
        return w, h, x0 + x + 0.5 * (w - 1), y0 + y + 0.5 * (h - 1)

    w_main, h_main, u_main, v_main = extent(main)
    for other in order[1:]:
        if areas[other - 1] < params.ambiguity_ratio * areas[main - 1]:
            break
        w_other, h_other, u_other, v_other = extent(other)
        if w_other >= 0.3 * w_main and h_other >= 0.3 * h_main:
            raise Ambiguous(
                "two cross-like shapes, near coarse px "
                f"({u_main:.1f}, {v_main:.1f}) and ({u_other:.1f}, {v_other:.1f}) "
                "(double reflection or a second laser?)"
            )
    if not params.remove_side_shapes:
        return mask
    shape = scratch.cross
    shape.fill(0)
    shape[box] = cv2.bitwise_and(mask[box], cv2.compare(labels, int(main), cv2.CMP_EQ))
    return shape


def _line_shape(us: np.ndarray, vs: np.ndarray, u0: float, v0: float, direction: np.ndarray,
                other: np.ndarray) -> tuple[float, float, float]:
    """Reach forward, reach backward and thickness (px) of the lit pixels along one line."""
    du, dv = us - u0, vs - v0
    along = du * direction[0] + dv * direction[1]
    across = np.abs(du * direction[1] - dv * direction[0])
    across_other = np.abs(du * other[1] - dv * other[0])
    mine = across < across_other
    if np.count_nonzero(mine) < 4:
        return 0.0, 0.0, 1.0
    # A uniformly filled band of width w has |across| uniform on [0, w/2].
    thickness = 2.0 * percentile(across[mine], 90) / 0.9
    along = along[mine]
    return percentile(along, 99.5), -percentile(along, 0.5), thickness


def cross_from_hough(first: np.ndarray, second: np.ndarray, xs: np.ndarray, ys: np.ndarray, factor: int,
                     level: float) -> CoarseCross:
    """Centre, line slopes, reach and thickness from two Hough lines and the lit pixels.

    ``xs``, ``ys`` are the lit pixels of the (block-averaged by ``factor``) mask the lines
    came from; the result is in full-resolution px.
    """
    (rho1, th1, _), (rho2, th2, _) = first, second
    # Near-horizontal line: the one whose normal is closer to vertical.
    if abs(math.sin(th1)) < abs(math.sin(th2)):
        (rho1, th1), (rho2, th2) = (rho2, th2), (rho1, th1)
    a = np.array([[math.cos(th1), math.sin(th1)], [math.cos(th2), math.sin(th2)]])
    x, y = np.linalg.solve(a, np.array([rho1, rho2]))
    u0, v0 = float(_to_full(x, factor)), float(_to_full(y, factor))
    slope_h = -math.cos(th1) / math.sin(th1)
    slope_v = -math.sin(th2) / math.cos(th2)
    us, vs = _to_full(xs.astype(float), factor), _to_full(ys.astype(float), factor)
    dir_h = np.array([1.0, slope_h]) / math.hypot(1.0, slope_h)  # towards +u (right)
    dir_v = np.array([slope_v, 1.0]) / math.hypot(1.0, slope_v)  # towards +v (down)
    right, left, width_h = _line_shape(us, vs, u0, v0, dir_h, dir_v)
    down, up, width_v = _line_shape(us, vs, u0, v0, dir_v, dir_h)
    inside = ((us.min() - 2 * factor <= u0 <= us.max() + 2 * factor)
              and (vs.min() - 2 * factor <= v0 <= vs.max() + 2 * factor))
    if not inside:
        raise NoCross("the two lines found do not cross inside the lit shape")
    return CoarseCross(u0, v0, slope_h, slope_v, (right, left, up, down), max(width_h, 1.0), max(width_v, 1.0), level,
                       factor)


def mask_points(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Columns and rows of the non-zero pixels of a uint8 mask; NoCross if there are none."""
    points = cv2.findNonZero(mask)
    if points is None:
        raise NoCross("no lit pixel left after thresholding")
    points = points.reshape(-1, 2)
    return points[:, 0], points[:, 1]


def coarse_cross(image: np.ndarray, stats: FrameStats, params: DetectSettings) -> CoarseCross:
    """Hough estimate of the cross in ``image`` (thesis 3.3.1-3.3.2) on a block-averaged copy."""
    factor = coarse_factor(image, params)
    scratch = _scratch.at((image.shape[0] // factor, image.shape[1] // factor))
    coarse = block_average(image, factor, out=scratch.coarse)
    if stats.saturation is not None:
        at_full = np.greater_equal(coarse, 0.98 * stats.saturation, out=scratch.flags)
        overexposed = float(np.count_nonzero(at_full)) / coarse.size
        if overexposed > params.max_overexposed_fraction:
            raise Saturated(f"{100 * overexposed:.0f} % of the frame is at full scale: exposure far too long")
    mask, level = _lit_mask(coarse, stats, factor, params, 1.0 if image.dtype.kind in "ui" else 0.0, scratch)
    mask = _keep_cross_shape(mask, factor, params, scratch)
    xs, ys = mask_points(mask)
    first, second = hough_pair(mask, xs, ys, params)
    return cross_from_hough(first, second, xs, ys, factor, level)
