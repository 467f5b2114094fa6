"""The default, improved sub-pixel stage: background-subtracted windowed centroids, robust fits.

Per direction of the cross (near-horizontal line sampled per column, near-vertical per row):

1. Strips across the line around the Hough estimate; a thresholded centroid finds the line
   and each strip's peak. Each arm runs out from the centre until its peak stays below
   ``arm_end_amplitude`` of the typical peak for ``max_gap_samples`` (so detached side
   shapes and the arm's soft end are left out); a strip leaving the image ends it too.
2. Two passes of a background-subtracted centroid (thesis Eq. 3.1 with the local
   background removed) in a window exactly symmetric about the current line, its width
   following the line's measured width; after each pass a Tukey-biweight line fit.
3. Strips much wider than the line (dust, speckle clumps), clipped cores without an
   unclipped flank on both sides of the plateau, and residual outliers are dropped; the
   fit's sigmas are inflated by the residuals' correlation length.

Clipped line cores (peaks at full scale) are measured like any other: the centroid of a
clipped symmetric profile over a symmetric window is its centre (see
:func:`_windowed_passes`). Too many cross-sections without flanks on an arm raise Saturated.

Compared with the thesis stage this removes the background bias of plain centroids over
fixed rectangles (which pulls tilted lines towards the rectangle's middle), ignores dust
and speckle outliers, and uses the arms' full length.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from linecal_env.vision.assemble import (
    LineMeasurement,
    assemble_detection,
    check_arm_lengths,
    check_clipping,
    saturated_share,
)
from linecal_env.vision.coarse import CoarseCross
from linecal_env.vision.compiled import kernels
from linecal_env.vision.frame_stats import FrameStats
from linecal_env.vision.line_fit import FittedLine, fit_line
from linecal_env.vision.order_stats import median, percentile
from linecal_env.vision.params import DetectSettings
from linecal_env.vision.profiles import (
    ARM_SMOOTHING,
    Clipping,
    Strips,
    WindowedCentroids,
    clipping,
    edge_background,
    edge_gradient,
    gather_strips,
    reaches_full_scale,
    scan_centroids,
    smooth_arms,
    windowed_centroids,
)
from linecal_env.vision.results import CrossDetection

_FWHM_PER_SIGMA = 2.0 * math.sqrt(2.0 * math.log(2.0))
_EDGE_PIXELS = 3  # background pixels beyond the window on each side of a strip
_WINDOW_PASSES = 2
_SCAN_STEP = 2  # the first look along an arm uses every 2nd column/row
_END_TRIM = 10  # samples dropped at the outer end of each arm (the soft, widening tip)
_NOISE_GATE_SIGMAS = 4.0  # a strip's peak must clear the noise by this much to count as lit


def _truncated_rms_ratio(k: float) -> float:
    """rms width of a Gaussian cut at +-k sigma, in sigmas (corrects measured widths)."""
    phi = math.exp(-0.5 * k * k) / math.sqrt(2 * math.pi)
    return math.sqrt(max(1.0 - 2.0 * k * phi / math.erf(k / math.sqrt(2.0)), 1e-6))


@dataclass(frozen=True)
class _Geometry:
    """One direction of the cross in sampling (t) / measured (m) coordinates."""

    direction: str
    t_centre: float
    m_centre: float
    slope: float  # dm/dt
    n_t: int  # image size along the sampling axis
    arms: tuple[tuple[int, float], tuple[int, float]]  # (sign of t outward, reach px) per arm
    sigma_axis: float  # expected profile sigma along the measured axis, px
    exclusion: float  # |t - t_centre| below this is the centre area, px

    @property
    def cos_tilt(self) -> float:
        return 1.0 / math.hypot(1.0, self.slope)


def _geometry(coarse: CoarseCross, direction: str, image_shape: tuple[int, int],
              params: DetectSettings) -> tuple[_Geometry, int]:
    """Sampling geometry of one line from the Hough estimate, and the first-pass half-window."""
    h, w = image_shape
    if direction == "horizontal":
        t_c, m_c, slope, n_t = coarse.u, coarse.v, coarse.slope_h, w
        other_slope, width, other_width = coarse.slope_v, coarse.width_h, coarse.width_v
        arms = ((+1, coarse.reach[0]), (-1, coarse.reach[1]))  # right, left
    else:
        t_c, m_c, slope, n_t = coarse.v, coarse.u, coarse.slope_v, h
        other_slope, width, other_width = coarse.slope_h, coarse.width_v, coarse.width_h
        arms = ((-1, coarse.reach[2]), (+1, coarse.reach[3]))  # up, down
    cos_tilt = 1.0 / math.hypot(1.0, slope)
    sigma_axis = max(width / _FWHM_PER_SIGMA, 1.0) / cos_tilt
    # Room for the Hough line's offset (about a block) and angle error (about 1/reach rad).
    half1 = math.ceil(3.0 * sigma_axis + 2.0 * coarse.factor + 2.0 + 0.01 * max(r for _, r in arms))
    if params.centre_exclusion_px is not None:
        exclusion = params.centre_exclusion_px
    else:
        other_sigma = max(other_width / _FWHM_PER_SIGMA, 1.0) * math.hypot(1.0, other_slope)
        exclusion = abs(other_slope) * (half1 + _EDGE_PIXELS) + 3.5 * other_sigma + 2.0 * coarse.factor + 3.0
    return _Geometry(direction, t_c, m_c, slope, n_t, arms, sigma_axis, exclusion), half1


def _arm_positions(geo: _Geometry, sign: int, reach: float, step: int = 1) -> tuple[np.ndarray, bool]:
    """Sampling coordinates of one arm, centre outwards (every ``step``-th), and whether the
    image border cut the range short."""
    start = geo.t_centre + sign * geo.exclusion
    end = geo.t_centre + sign * (reach * geo.cos_tilt * 1.1 + 30.0)
    if sign > 0:
        t = np.arange(math.ceil(start), math.floor(end) + 1, step)
        clipped = t.size > 0 and t[-1] > geo.n_t - 1
        t = t[t <= geo.n_t - 1]
    else:
        t = np.arange(math.floor(start), math.ceil(end) - 1, -step)
        clipped = t.size > 0 and t[-1] < 0
        t = t[t >= 0]
    return t.astype(np.int64), bool(clipped)


def _spread(flags: np.ndarray, arm: np.ndarray, reach: int) -> np.ndarray:
    """``flags`` widened by ``reach`` samples either way, within each arm (samples in order)."""
    jit = kernels()
    if jit is not None:
        return jit.spread(flags, arm, reach)
    out = np.zeros_like(flags)
    kernel = np.ones(2 * reach + 1, np.int32)
    for k in range(2):
        sel = np.flatnonzero(arm == k)
        if sel.size:
            out[sel] = np.convolve(flags[sel].astype(np.int32), kernel, mode="same") > 0
    return out


def _walk_arm(lit: np.ndarray, inside: np.ndarray, max_gap: int) -> tuple[int, bool]:
    """Samples (from the centre) that belong to the arm, and whether a border stopped it.

    The arm ends before the first run of ``max_gap`` unlit samples or the first strip that
    sticks out of the image.
    """
    jit = kernels()
    if jit is not None:
        return jit.walk_arm(lit, inside, max_gap)
    n = lit.size
    stop_gap = n
    if n >= max_gap:
        dark_run = np.convolve((~lit).astype(np.int32), np.ones(max_gap, np.int32), mode="valid") == max_gap
        if dark_run.any():
            stop_gap = int(np.argmax(dark_run))
    outside = np.flatnonzero(~inside)
    stop_edge = int(outside[0]) if outside.size else n
    return min(stop_gap, stop_edge), stop_edge < n and stop_edge <= stop_gap


@dataclass(frozen=True)
class _ArmScan:
    """First look along one arm (every ``_SCAN_STEP``-th sample): thresholded centroids."""

    t: np.ndarray
    centroid: np.ndarray
    peak: np.ndarray
    inside: np.ndarray
    clipped: bool  # the image border cut the sample range short


@dataclass(frozen=True)
class _Arm:
    """Where one arm was found: all its sampling coordinates and first centroids."""

    t: np.ndarray  # every sampling coordinate from the centre area to the arm's end
    scan_t: np.ndarray  # the lit coordinates of the first look
    scan_centroid: np.ndarray
    cut_by_edge: bool


def _scan_arm(image: np.ndarray, geo: _Geometry, arm_index: int, half: int, reach: float | None = None) -> _ArmScan:
    sign, coarse_reach = geo.arms[arm_index]
    reach = coarse_reach if reach is None else reach
    t, clipped = _arm_positions(geo, sign, reach, _SCAN_STEP)
    if t.size == 0:
        empty = np.empty(0)
        return _ArmScan(t, empty, empty, np.empty(0, bool), True)
    predicted = geo.m_centre + geo.slope * (t - geo.t_centre)
    centroid, peak, inside = scan_centroids(image, geo.direction, t, predicted, half + _EDGE_PIXELS)
    return _ArmScan(t, centroid, peak, inside, clipped)


def _follow_arm(scan: _ArmScan, sign: int, gate_level: float, params: DetectSettings) -> _Arm:
    """The arm is the lit run of the scan from the centre outwards (see :func:`_walk_arm`)."""
    lit = (scan.peak >= gate_level) & scan.inside
    n_arm, stopped_by_edge = _walk_arm(lit, scan.inside, max(2, params.max_gap_samples // _SCAN_STEP))
    cut = stopped_by_edge or (n_arm == scan.t.size and scan.clipped)
    lit_in_arm = np.flatnonzero(lit[:n_arm])
    if lit_in_arm.size == 0:
        return _Arm(np.empty(0, np.int64), scan.t[:0], scan.centroid[:0], cut)
    every = np.arange(scan.t[0], scan.t[lit_in_arm[-1]] + sign, sign, dtype=np.int64)
    return _Arm(every, scan.t[lit_in_arm], scan.centroid[lit_in_arm], cut)


@dataclass(frozen=True)
class _Located:
    """Both arms of one line found: every sample coordinate, its arm, a first line fit."""

    t: np.ndarray
    arm: np.ndarray
    fit: FittedLine
    cut_flags: tuple[bool, bool]
    gate_level: float  # a strip's peak (or amplitude) below this is unlit


def _locate_arms(image: np.ndarray, stats: FrameStats, geo: _Geometry, half1: int, params: DetectSettings) -> _Located:
    """Step 1: scan both arms, follow each to its end, fit a first line to the scan."""
    scans = [_scan_arm(image, geo, k, half1) for k in range(2)]
    peaks = np.concatenate([scan.peak[scan.inside] for scan in scans])
    if peaks.size == 0:
        check_arm_lengths(geo.direction, (0, 0), (True, True), params)
    # (Too faint a cross was already refused by the screening, see detect_cross.)
    gate_level = max(params.arm_end_amplitude * percentile(peaks, 75), _NOISE_GATE_SIGMAS * stats.noise_sigma)
    arms = [_follow_arm(scan, geo.arms[k][0], gate_level, params) for k, scan in enumerate(scans)]
    for k, (scan, found) in enumerate(zip(scans, arms)):
        if scan.t.size and found.t.size and found.t[-1] == scan.t[-1] and not scan.clipped:
            # Still lit where the coarse reach ended (speckle can break the coarse mask):
            # look on to the image border; the walk stops at the real end of the arm.
            scans[k] = _scan_arm(image, geo, k, half1, reach=float(geo.n_t))
            arms[k] = _follow_arm(scans[k], geo.arms[k][0], gate_level, params)
    cut_flags = (arms[0].cut_by_edge, arms[1].cut_by_edge)
    check_arm_lengths(geo.direction, (arms[0].t.size, arms[1].t.size), cut_flags, params)
    scan_arm = np.concatenate([np.full(a.scan_t.size, k) for k, a in enumerate(arms)])
    fit = fit_line(
        np.concatenate([a.scan_t for a in arms]), np.concatenate([a.scan_centroid for a in arms]),
        geo.t_centre, scan_arm, True, params.outlier_sigmas, estimate_correlation=False, max_iterations=4,
    )
    t = np.concatenate([a.t for a in arms])
    arm = np.concatenate([np.full(a.t.size, k) for k, a in enumerate(arms)])
    return _Located(t, arm, fit, cut_flags, gate_level)


@dataclass(frozen=True)
class _Windowed:
    """Step 2's result: final-pass centroids and the strips and widths they came from."""

    strips: Strips
    centroids: WindowedCentroids
    sigma: np.ndarray  # smoothed profile sigma along the measured axis, px
    amplitude: np.ndarray  # line peak estimate per sample
    good: np.ndarray  # inside the image and lit
    clip: Clipping  # cores at full scale, and whether each still has both flanks in its window


def _smoothed_widths(measured: np.ndarray, usable: np.ndarray, fallback: float, arm: np.ndarray) -> np.ndarray:
    """Profile sigmas (px) along the arms for the next window: the ``measured`` ones of the
    ``usable`` samples, the others filled with their median (``fallback`` if there is none),
    smoothed along each arm, at least 0.5 px."""
    jit = kernels()
    if jit is not None:
        return jit.smoothed_widths(measured, usable, fallback, arm, ARM_SMOOTHING)
    measured = np.where(usable, measured, np.nan)
    valid = measured[~np.isnan(measured)]
    typical = median(valid) if valid.size else fallback
    return np.maximum(smooth_arms(np.where(np.isnan(measured), typical, measured), arm), 0.5)


def _windowed_passes(image: np.ndarray, stats: FrameStats, geo: _Geometry, located: _Located,
                     params: DetectSettings) -> _Windowed:
    """Step 2: background-subtracted centroids in windows that follow the line and its width.

    A clipped core needs nothing special: the window is symmetric about the line, and so is
    a plateau cut from a symmetric profile, so the centroid stays on the centre while its
    unclipped flanks carry the position (and their scatter sets the fit's sigma). Only the
    cross-sections whose plateau has no flank on a side inside the window are marked.
    """
    t, arm, fit = located.t, located.arm, located.fit
    sigma = np.full(t.size, geo.sigma_axis)
    rms_ratio = _truncated_rms_ratio(params.window_sigmas)
    gradient = None
    for window_pass in range(_WINDOW_PASSES):
        predicted = fit.offset + fit.slope * (t - geo.t_centre)
        half_width = params.window_sigmas * sigma
        strips = gather_strips(image, geo.direction, t, predicted,
                               math.ceil(float(half_width.max())) + 1 + _EDGE_PIXELS)
        if gradient is None:  # the ambient slope (DN/px) doesn't depend on the window
            gradient = edge_gradient(strips, arm, saturation=stats.saturation)
        background = edge_background(strips)
        result = windowed_centroids(strips, background, predicted, half_width, params.centroid_power, gradient)
        amplitude = result.flux / (math.sqrt(2.0 * math.pi) * sigma)
        good = strips.inside & (amplitude >= located.gate_level)
        if reaches_full_scale(strips.values, stats.saturation):
            offsets = (strips.first - predicted)[:, None] + np.arange(strips.values.shape[1])[None, :]
            in_window = np.abs(offsets) < half_width[:, None] + 0.5
            clip = clipping(strips.values, stats.saturation, background + _NOISE_GATE_SIGMAS * stats.noise_sigma,
                            in_window)
        else:
            clip = Clipping.none(t.size)
        usable = good & clip.measurable  # a plateau without both flanks steers neither widths nor lines
        sigma = _smoothed_widths(result.sigma / rms_ratio, usable, geo.sigma_axis, arm)
        if window_pass < _WINDOW_PASSES - 1 and usable.sum() >= 2:
            fit = fit_line(t[usable], result.centroid[usable], geo.t_centre, arm[usable], True, params.outlier_sigmas,
                           estimate_correlation=False, max_iterations=4)
    return _Windowed(strips, result, sigma, amplitude, good, clip)


def _final_fit(geo: _Geometry, located: _Located, win: _Windowed,
               params: DetectSettings) -> tuple[np.ndarray, FittedLine]:
    """Step 3: drop the arm tips, over-wide strips (dust, speckle clumps) and the fit's
    outliers, each with its neighbours (a dust grain that throws one centroid out also
    nudges the ones beside it, by less than the outlier cut), then fit the line.

    Returns the candidate samples (mask over ``located.t``) and the fit, whose ``kept``
    refers to the candidates, so that its rejected count includes every dropped sample.
    """
    t, arm, centroid = located.t, located.arm, win.centroids.centroid
    check_clipping(geo.direction, arm[win.good], win.clip.unflanked[win.good], params)
    candidate, use = _selected_samples(geo, located, win, params)
    counts = (int(np.count_nonzero(use & (arm == 0))), int(np.count_nonzero(use & (arm == 1))))
    check_arm_lengths(geo.direction, counts, located.cut_flags, params)
    fit = fit_line(t[use], centroid[use], geo.t_centre, arm[use], True, params.outlier_sigmas)
    kept = np.flatnonzero(use)[fit.kept]
    kept_flags = np.zeros(t.size, bool)
    kept_flags[kept] = True
    return candidate, dataclasses.replace(fit, kept=kept_flags[candidate])


def _selected_samples(geo: _Geometry, located: _Located, win: _Windowed,
                      params: DetectSettings) -> tuple[np.ndarray, np.ndarray]:
    """:func:`_final_fit`'s samples: the candidates (lit, measurable, arm tips dropped) and
    those of them for the final fit (masks over ``located.t``)."""
    t, arm, centroid = located.t, located.arm, win.centroids.centroid
    candidate = win.good & win.clip.measurable
    jit = kernels()
    if jit is not None:  # one call instead of ~30 numpy calls and two kernels
        trimmed, use, done = jit.selected_samples(
            t, arm, centroid, candidate, win.centroids.sigma / _truncated_rms_ratio(params.window_sigmas), win.sigma,
            geo.t_centre, _END_TRIM, params.min_samples_per_arm, params.max_width_ratio, params.outlier_sigmas)
        if done:  # (not done: no narrow sample left; the numpy code below says what follows)
            return trimmed, use
    for k in range(2):
        idx = np.flatnonzero((arm == k) & candidate)
        n_trim = min(_END_TRIM, max(idx.size - params.min_samples_per_arm, 0))
        candidate[idx[idx.size - n_trim:]] = False
    wide = candidate & (win.centroids.sigma / _truncated_rms_ratio(params.window_sigmas)
                        > params.max_width_ratio * win.sigma)
    narrow = candidate & ~wide
    first = fit_line(t[narrow], centroid[narrow], geo.t_centre, arm[narrow], True, params.outlier_sigmas,
                     estimate_correlation=False, max_iterations=4)
    bad = wide.copy()
    bad[np.flatnonzero(narrow)[~first.kept]] = True
    reach = math.ceil(2.0 * median(win.sigma)) + 2
    return candidate, candidate & ~_spread(bad, arm, reach)


def _measure_line(image: np.ndarray, stats: FrameStats, coarse: CoarseCross, direction: str,
                  params: DetectSettings) -> tuple[LineMeasurement, float]:
    """Sub-pixel centroids along one direction and the robust line through them, and the
    line's median peak over the pixel noise."""
    geo, half1 = _geometry(coarse, direction, image.shape, params)
    located = _locate_arms(image, stats, geo, half1, params)
    win = _windowed_passes(image, stats, geo, located, params)
    candidate, fit = _final_fit(geo, located, win, params)
    kept = np.flatnonzero(candidate)[fit.kept]
    measurement = LineMeasurement(
        direction=direction,
        t=located.t[candidate].astype(float),
        centroid=win.centroids.centroid[candidate],
        arm=located.arm[candidate],
        fit=fit,
        width_fwhm_px=_FWHM_PER_SIGMA * median(win.sigma[kept]) / math.hypot(1.0, fit.slope),
        saturated=win.clip.saturated[candidate],
        pixels=int(round(float(win.centroids.pixels[kept].sum()))),
    )
    return measurement, median(win.amplitude[kept]) / stats.noise_sigma


def measure_robust(image: np.ndarray, stats: FrameStats, coarse: CoarseCross, params: DetectSettings) -> CrossDetection:
    """Robust sub-pixel cross measurement from a Hough estimate (see module docstring)."""
    horizontal, snr_h = _measure_line(image, stats, coarse, "horizontal", params)
    vertical, snr_v = _measure_line(image, stats, coarse, "vertical", params)
    peak_snr = min(snr_h, snr_v)
    return assemble_detection(horizontal, vertical, "robust", "bisector", stats, peak_snr,
                              saturated_share((horizontal, vertical)))
