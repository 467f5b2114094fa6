"""Cross-sections of a line: pixel strips across it and their sub-pixel centroids.

A strip is sampled at integer positions ``t`` along the *sampling* axis (columns for the
near-horizontal line, rows for the near-vertical one) and runs across the line along the
*measured* axis. Everything here is vectorised over all samples of a line at once.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.lib.stride_tricks import as_strided

from linecal_env.vision.compiled import kernels
from linecal_env.vision.order_stats import median

ARM_SMOOTHING = 31  # samples of smooth_arms' running median


@dataclass(frozen=True)
class Strips:
    """Pixel values across a line at each sample, with their measured-axis coordinates.

    ``values[i, j]`` is the pixel at sampling coordinate ``t[i]`` and measured coordinate
    ``first[i] + j`` (px). ``inside[i]`` says the whole strip lies within the image.
    """

    t: np.ndarray  # (n,) int
    first: np.ndarray  # (n,) int
    values: np.ndarray  # (n, k) float32
    inside: np.ndarray  # (n,) bool


def gather_strips(image: np.ndarray, direction: str, t: np.ndarray, centre: np.ndarray, half: int) -> Strips:
    """Strips of ``2 * half + 1`` pixels centred (to the nearest pixel) on ``centre``.

    ``direction`` "horizontal": ``t`` are columns and strips run down rows; "vertical": ``t``
    are rows and strips run along columns. Pixels beyond the border are clamped to it and
    their strips flagged as not ``inside``.
    """
    jit = kernels()
    if jit is not None:  # one pass over the pixels, no index arrays
        first, values, inside = jit.gather_strips(image, direction == "horizontal", np.asarray(t, np.int64),
                                                  np.asarray(centre, float), half)
        return Strips(t, first, values, inside)
    n_measured = image.shape[0] if direction == "horizontal" else image.shape[1]
    first = np.rint(centre).astype(np.int64) - half
    k = 2 * half + 1
    inside = (first >= 0) & (first + 2 * half < n_measured)
    if k <= n_measured and bool(inside.all()):
        # Every strip within the image: index a view of all strips' windows (no index arithmetic).
        s_row, s_col = image.strides
        if direction == "horizontal":
            windows = as_strided(image, (n_measured - k + 1, image.shape[1], k), (s_row, s_col, s_row))
            values = windows[first, t]
        else:
            windows = as_strided(image, (image.shape[0], n_measured - k + 1, k), (s_row, s_col, s_col))
            values = windows[t, first]
        return Strips(t, first, values.astype(np.float32), inside)
    across = first[:, None] + np.arange(k)[None, :]
    across = np.clip(across, 0, n_measured - 1)
    # Flat indices into the raveled frame: one gather instead of 2-D fancy indexing.
    width = image.shape[1]
    flat = across * width + t[:, None] if direction == "horizontal" else t[:, None] * width + across
    values = np.take(image.reshape(-1), flat)
    return Strips(t, first, values.astype(np.float32), inside)


def edge_background(strips: Strips, n_edge: int = 3) -> np.ndarray:
    """Background level at the middle of each strip: the mean of its ``n_edge`` outermost
    pixels on both sides (exact at the middle for a linear background)."""
    low, high = _edge_means(strips.values, n_edge)
    return 0.5 * (low + high)


def _edge_means(values: np.ndarray, n_edge: int) -> tuple[np.ndarray, np.ndarray]:
    """Mean of the first and of the last ``n_edge`` pixels of each strip (float32)."""
    jit = kernels()
    if jit is not None:
        return jit.edge_means(np.ascontiguousarray(values, dtype=np.float32), n_edge)
    # sum / n is np.mean's arithmetic (a float32 sum, then one division) without its overhead
    return values[:, :n_edge].sum(axis=1) / n_edge, values[:, -n_edge:].sum(axis=1) / n_edge


def edge_gradient(strips: Strips, arm: np.ndarray, n_edge: int = 3, smooth: int = 101,
                  saturation: float | None = None) -> np.ndarray:
    """Background slope across each strip (image units per px), smoothed along each arm.

    A constant background cancels in a centroid over a symmetric window, but a slope
    across the window (ambient gradients) pulls it by slope * sum((x - c)^2) / flux, tens
    of millipixels on a faint, wide line. One strip's slope is noisy, the ambient light
    varies slowly, so a running median over ``smooth`` samples of the same arm is used.
    Strips whose edge pixels reach ``saturation`` (glare, a clipped plateau wider than the
    strip) measure no background slope: they are left out and get their neighbours' value.
    """
    v = strips.values
    k = v.shape[1]
    spacing = (k - 1) - (n_edge - 1)
    low, high = _edge_means(v, n_edge)
    slope = (high - low) / spacing
    usable = np.ones(slope.size, bool)
    full_scale = reaches_full_scale(v, saturation)
    jit = kernels()
    if jit is not None and not full_scale:  # every strip measures its slope: each arm smoothed as it is
        return jit.smooth_groups(slope, arm, np.unique(arm), smooth)
    if full_scale:
        edges = np.concatenate([v[:, :n_edge], v[:, -n_edge:]], axis=1)
        usable = ~(edges >= np.float32(0.999 * float(saturation or 0.0))).any(axis=1)
    out = np.zeros_like(slope)
    for a in np.unique(arm):
        sel = np.flatnonzero(arm == a)
        good = sel[usable[sel]]
        if good.size == 0:
            continue
        smoothed = smooth_along(slope[good], smooth)
        out[sel] = np.interp(sel, good, smoothed) if good.size < sel.size else smoothed
    return out


def thresholded_centroid(strips: Strips, background: np.ndarray,
                         fraction: float = 0.3) -> tuple[np.ndarray, np.ndarray]:
    """Centroid (px) of the part of each strip above ``fraction`` of its peak, and the peak.

    Coarse but hard to fool: used to find the line before the exact windowed centroid.
    """
    jit = kernels()
    if jit is not None:
        weight, peak, total = jit.thresholded_weights(np.ascontiguousarray(strips.values, dtype=np.float32),
                                                      background.astype(np.float32), fraction)
    else:
        excess = strips.values - background.astype(np.float32)[:, None]
        peak = excess.max(axis=1)
        weight = np.maximum(excess - np.float32(fraction) * peak[:, None], np.float32(0.0))
        total = weight.sum(axis=1)
    return _weighted_centroid(strips.first, weight, total), peak.astype(np.float64)


def _weighted_centroid(first: np.ndarray, weight: np.ndarray, total: np.ndarray) -> np.ndarray:
    """Centroid (px) of each strip's ``weight`` (n, k float32) whose sum is ``total``; a strip
    without weight gets its middle."""
    safe = np.where(total > 0, total, np.float32(1.0))
    offsets = np.arange(weight.shape[1], dtype=np.float32)
    centre_of_strip = 0.5 * (weight.shape[1] - 1)
    centroid = first + np.where(total > 0, (weight @ offsets) / safe, centre_of_strip)
    return centroid.astype(np.float64)


def scan_centroids(image: np.ndarray, direction: str, t: np.ndarray, centre: np.ndarray, half: int,
                   n_edge: int = 3, fraction: float = 0.3) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`thresholded_centroid` of the strips :func:`gather_strips` gives, over their
    :func:`edge_background`: (centroid px, peak, inside) per strip. Compiled: one call for the
    three (the strips themselves are not needed after)."""
    jit = kernels()
    if jit is None:
        strips = gather_strips(image, direction, t, centre, half)
        centroid, peak = thresholded_centroid(strips, edge_background(strips, n_edge), fraction)
        return centroid, peak, strips.inside
    first, inside, weight, peak, total = jit.scan_weights(image, direction == "horizontal", np.asarray(t, np.int64),
                                                          np.asarray(centre, float), half, n_edge, fraction)
    return _weighted_centroid(first, weight, total), peak.astype(np.float64), inside


@dataclass(frozen=True)
class WindowedCentroids:
    """Background-subtracted centroids in windows centred exactly on a predicted line."""

    centroid: np.ndarray  # px, measured axis
    sigma: np.ndarray  # rms width about the centroid inside the window, px (measured axis)
    flux: np.ndarray  # sum of background-subtracted light in the window
    pixels: np.ndarray  # effective number of window pixels


def windowed_centroids(strips: Strips, background: np.ndarray, centre: np.ndarray, half_width: np.ndarray,
                       power: float = 1.0, gradient: np.ndarray | None = None) -> WindowedCentroids:
    """Eq. 3.1 with the background removed, over a window symmetric about ``centre``.

    The background is ``background`` at the strip's middle plus ``gradient`` (per px)
    across it. The window spans ``centre +- half_width`` (px, per sample) with fractional
    weights for the two edge pixels, so it is symmetric about a sub-pixel centre and
    truncating the profile's tails can't pull the centroid. With ``power == 1`` the signed
    excess is used (noise then averages out instead of biasing); otherwise
    ``max(excess, 0) ** power``. Arithmetic is float32 on coordinates relative to
    ``centre`` (|d| < 100 px).
    """
    f32 = np.float32
    jit = kernels()
    if jit is not None and power == 1.0:  # the same floats, without ~20 numpy calls on (n, k) arrays
        values = np.ascontiguousarray(strips.values, dtype=f32)
        use_gradient = gradient is not None
        grad = gradient.astype(f32) if gradient is not None else np.zeros(1, f32)
        return WindowedCentroids(*jit.windowed_centroids(values, strips.first.astype(np.int64),
                                                         np.asarray(centre, float), np.asarray(half_width, float),
                                                         background.astype(f32), grad, use_gradient))
    k = strips.values.shape[1]
    offsets = np.arange(k, dtype=f32)
    d = (strips.first - centre).astype(f32)[:, None] + offsets[None, :]
    window = np.clip(half_width.astype(f32)[:, None] + f32(0.5) - np.abs(d), f32(0.0), f32(1.0))
    excess = strips.values - background.astype(f32)[:, None]
    if gradient is not None:
        excess -= gradient.astype(f32)[:, None] * (offsets - f32(0.5 * (k - 1)))[None, :]
    if power != 1.0:
        excess = np.maximum(excess, f32(0.0)) ** f32(power)
    w = window * excess
    flux = w.sum(axis=1)
    safe = np.where(np.abs(flux) > 0, flux, f32(1.0))
    shift = (w * d).sum(axis=1) / safe
    second = (w * np.square(d - shift[:, None])).sum(axis=1) / safe
    return WindowedCentroids(
        centre + shift.astype(np.float64),
        np.sqrt(np.maximum(second, 0.0)).astype(np.float64),
        flux.astype(np.float64),
        window.sum(axis=1).astype(np.float64),
    )


@dataclass(frozen=True)
class Clipping:
    """Which cross-sections reach full scale, and which of those can still be located.

    A line core clipped at full scale is a flat plateau, but a plateau cut from a symmetric
    profile is symmetric about the same centre, and its unclipped flanks still carry the
    position. A clipped cross-section is *measurable* when, inside the pixels given, there
    is at least one unclipped flank pixel above the noise on each side of the plateau; with
    a flank missing (the plateau runs into the window's edge, glare beside the line) its
    centroid would be pulled towards the missing side.
    """

    saturated: np.ndarray  # (n,) bool: some pixel of the cross-section is at full scale
    measurable: np.ndarray  # (n,) bool: unclipped, or clipped with a flank on both sides

    @property
    def unflanked(self) -> np.ndarray:
        """(n,) bool: clipped with no unclipped flank on at least one side."""
        return ~self.measurable

    @classmethod
    def none(cls, n: int) -> Clipping:
        """``n`` cross-sections of which none is clipped."""
        return cls(np.zeros(n, bool), np.ones(n, bool))


def reaches_full_scale(values: np.ndarray, saturation: float | None) -> bool:
    """Whether any pixel of ``values`` is at full scale (the quick test before :func:`clipping`)."""
    return saturation is not None and values.size > 0 and float(values.max()) >= 0.999 * saturation


def clipping(values: np.ndarray, saturation: float | None, lit_floor: np.ndarray | float,
             valid: np.ndarray | None = None) -> Clipping:
    """:class:`Clipping` of cross-sections ``values`` (n, k) at full scale ``saturation``.

    A pixel at ``0.999 * saturation`` or above is clipped; a flank pixel is an unclipped
    pixel above ``lit_floor`` (per cross-section, image units) outside the clipped run.
    ``valid`` (n, k) limits both to the pixels that enter the measurement (the window).
    """
    n = values.shape[0]
    if saturation is None or not reaches_full_scale(values, saturation):
        return Clipping.none(n)
    valid = np.ones(values.shape, bool) if valid is None else valid
    clipped = (values >= np.float32(0.999 * saturation)) & valid
    saturated = clipped.any(axis=1)
    k = values.shape[1]
    first = np.argmax(clipped, axis=1)
    last = k - 1 - np.argmax(clipped[:, ::-1], axis=1)
    floor = np.broadcast_to(np.asarray(lit_floor, np.float32), (n,))
    flank = valid & ~clipped & (values > floor[:, None])
    index = np.arange(k)[None, :]
    left = (flank & (index < first[:, None])).any(axis=1)
    right = (flank & (index > last[:, None])).any(axis=1)
    return Clipping(saturated, ~saturated | (left & right))


def plain_centroid(values: np.ndarray, positions: np.ndarray, power: float = 1.0) -> np.ndarray:
    """Thesis Eq. 3.1: sum(y * I^p) / sum(I^p) over every pixel given, per row of ``values``."""
    weight = np.maximum(values, 0.0) ** power if power != 1.0 else values
    total = weight.sum(axis=1)
    return (weight * positions).sum(axis=1) / np.where(total != 0, total, 1.0)


def smooth_along(values: np.ndarray, size: int = 31) -> np.ndarray:
    """Running median along a line (for per-sample widths); short inputs get their median."""
    if values.size == 0:
        return values
    if values.size < size:
        return np.full_like(values, median(values))
    return _median_filter(values, size)


def _median_filter(values: np.ndarray, size: int) -> np.ndarray:
    """``scipy.ndimage.median_filter(values, size, mode="nearest")`` of a 1-D array, ``size``
    odd (compiled when numba is on: the same numbers without scipy's per-call overhead)."""
    jit = kernels()
    if jit is not None:
        return jit.running_median(np.ascontiguousarray(values), size)
    from scipy.ndimage import median_filter  # here: `linecal detect --help` starts without scipy

    return median_filter(values, size=size, mode="nearest")


def smooth_arms(values: np.ndarray, arm: np.ndarray, size: int = ARM_SMOOTHING) -> np.ndarray:
    """:func:`smooth_along` of each arm's samples (``arm``: 0/1 per sample), both arms in one
    filter call when each is one run of at least ``size`` samples, arm 0 first: laid end to end
    with ``size // 2`` copies of each one's end value between them, which is what the filter's
    "nearest" edges show it; the same numbers as one call per arm."""
    jit = kernels()
    if jit is not None:  # arm by arm, no joining needed
        return jit.smooth_groups(values, arm, np.arange(2), size)
    first, second = np.flatnonzero(arm == 0), np.flatnonzero(arm == 1)
    runs = all(idx.size >= size and idx[-1] - idx[0] + 1 == idx.size for idx in (first, second))
    out = values.copy()
    if not runs or first.size + second.size != values.size or first[-1] > second[0]:
        for idx in (first, second):
            out[idx] = smooth_along(values[idx], size)
        return out
    half = size // 2
    a, b = values[first], values[second]
    joined = np.concatenate([a, np.full(half, a[-1]), np.full(half, b[0]), b])
    smoothed = _median_filter(joined, size)
    out[first] = smoothed[:a.size]
    out[second] = smoothed[a.size + 2 * half:]
    return out
