"""numba kernels behind the detector's hot loops (importing this module needs numba).

The numpy code stays the reference (:mod:`~linecal_env.vision.line_fit`,
:mod:`~linecal_env.vision.profiles`, :mod:`~linecal_env.vision.robust_method`, one count in
:mod:`~linecal_env.vision.coarse`); each kernel names the function it stands for. The fine stage
works on arrays of a few hundred samples, where numpy's per-call overhead, not the arithmetic, is
the time; here the same formulas run in loops, a step in one call where numpy needs dozens.
:func:`linecal_env.vision.compiled.kernels` says when they are used.

How close to the numpy code:

- Strips, their edge means, the thresholded weights and the windowed centroids are float32 as
  the numpy code, every elementwise step in the same order (``fastmath=False``: no fused
  multiply-add, no reassociation), and their row sums are numpy's pairwise summation
  (:func:`_sum_f32`): bit for bit. This matters: the windowed centroids steer the next window
  and the sample selection, where a float32 rounding difference (1e-7) grows to ~1e-6 px in
  the result.
- Medians, running medians, arm walks, spreads, selections and counts: bit for bit (a median of
  values that hold both 0.0 and -0.0 may come out as either).
- :func:`fit_line` and :func:`correlation_time`: float64, the same steps and decisions; the
  sums are added in another order than numpy's (BLAS, pairwise), so the results agree to
  rounding (~1e-15 relative).

Units: px (positions, widths), image units (values); ``t``/``m`` as in line_fit.
"""

from __future__ import annotations

import numba
import numpy as np

from linecal_env.vision.robust_constants import MAD_TO_SIGMA, TUKEY_C

jit = numba.njit(cache=True, error_model="numpy", fastmath=False)
# Small helpers are inlined into their callers (numba's IR): a call per row sum costs more
# than the sum itself.
inline = numba.njit(cache=True, error_model="numpy", fastmath=False, inline="always")

_PW_BLOCK = 128  # numpy's PW_BLOCKSIZE: above it, pairwise summation splits in two


@inline
def _block_sum_f32(a: np.ndarray, lo: int, n: int) -> np.float32:
    """numpy's pairwise sum of ``a[lo:lo + n]``, ``n <= 128``: sequential below 8 values, else
    eight running sums, added in pairs, then the rest one by one."""
    if n < 8:
        res = np.float32(-0.0)
        for i in range(lo, lo + n):
            res += a[i]
        return res
    r0, r1, r2, r3 = a[lo], a[lo + 1], a[lo + 2], a[lo + 3]
    r4, r5, r6, r7 = a[lo + 4], a[lo + 5], a[lo + 6], a[lo + 7]
    i = 8
    while i < n - (n % 8):
        j = lo + i
        r0 += a[j]
        r1 += a[j + 1]
        r2 += a[j + 2]
        r3 += a[j + 3]
        r4 += a[j + 4]
        r5 += a[j + 5]
        r6 += a[j + 6]
        r7 += a[j + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += a[lo + i]
        i += 1
    return res


@inline
def _sum_f32(a: np.ndarray, lo: int, n: int) -> np.float32:
    """``a[lo:lo + n].sum()`` of a contiguous float32 array exactly as numpy adds it (pairwise
    summation: blocks of at most 128 values, longer runs halved at a multiple of 8 and the two
    halves' sums added, onto the reduction's start 0.0, so that no sum is -0.0)."""
    return np.float32(0.0) + (_block_sum_f32(a, lo, n) if n <= _PW_BLOCK else _long_sum_f32(a, lo, n))


@jit
def _long_sum_f32(a: np.ndarray, lo: int, n: int) -> np.float32:
    """:func:`_sum_f32` of more than 128 values. The halving runs on a stack, not by recursion,
    which numba's cache does not load reliably."""
    los, ns = np.empty(64, np.int64), np.empty(64, np.int64)  # tasks: n >= 0 a run, n < 0 "add the top two"
    sums = np.empty(32, np.float32)
    los[0], ns[0] = lo, n
    tasks, done = 1, 0
    while tasks:
        tasks -= 1
        start, size = los[tasks], ns[tasks]
        if size < 0:
            done -= 1
            sums[done - 1] = sums[done - 1] + sums[done]
        elif size <= _PW_BLOCK:
            sums[done] = _block_sum_f32(a, start, size)
            done += 1
        else:
            half = size // 2
            half -= half % 8
            los[tasks], ns[tasks] = 0, -1  # after both halves
            los[tasks + 1], ns[tasks + 1] = start + half, size - half  # the right half second
            los[tasks + 2], ns[tasks + 2] = start, half  # the left half first
            tasks += 3
    return sums[0]


@jit
def gather_strips(image: np.ndarray, horizontal: bool, t: np.ndarray, centre: np.ndarray,
                  half: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """profiles.gather_strips: (first, values float32 (n, 2 * half + 1), inside) of the strips at
    sampling coordinates ``t`` (int64) centred on ``centre`` (px), down rows if ``horizontal``."""
    n_measured = image.shape[0] if horizontal else image.shape[1]
    n, k = t.size, 2 * half + 1
    first = np.empty(n, np.int64)
    values = np.empty((n, k), np.float32)
    inside = np.empty(n, np.bool_)
    for i in range(n):
        f = np.int64(np.rint(centre[i])) - half
        first[i] = f
        inside[i] = f >= 0 and f + 2 * half < n_measured
        if inside[i]:
            if horizontal:
                for j in range(k):
                    values[i, j] = image[f + j, t[i]]
            else:
                for j in range(k):
                    values[i, j] = image[t[i], f + j]
            continue
        for j in range(k):
            a = min(max(f + j, 0), n_measured - 1)  # beyond the border: clamped to it
            values[i, j] = image[a, t[i]] if horizontal else image[t[i], a]
    return first, values, inside


@jit
def edge_means(values: np.ndarray, n_edge: int) -> tuple[np.ndarray, np.ndarray]:
    """Mean of each row's first and of its last ``n_edge`` values (float32, as numpy's
    ``v[:, :n_edge].sum(axis=1) / n_edge``); ``values`` (n, k) float32 C-contiguous."""
    n, k = values.shape
    low, high = np.empty(n, np.float32), np.empty(n, np.float32)
    count = np.float32(n_edge)
    for i in range(n):
        row = values[i]
        low[i] = _sum_f32(row, 0, n_edge) / count
        high[i] = _sum_f32(row, k - n_edge, n_edge) / count
    return low, high


@jit
def windowed_centroids(values: np.ndarray, first: np.ndarray, centre: np.ndarray, half_width: np.ndarray,
                       background: np.ndarray, gradient: np.ndarray,
                       use_gradient: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """profiles.windowed_centroids with ``power == 1``: (centroid, sigma, flux, pixels) per strip.

    ``values`` (n, k) float32 C-contiguous; ``first`` (n,) int64; ``centre``, ``half_width``
    (n,) float64; ``background``, ``gradient`` (n,) float32 (``gradient`` read only with
    ``use_gradient``).
    """
    n, k = values.shape
    f32 = np.float32
    centroid, sigma = np.empty(n), np.empty(n)
    flux_out, pixels = np.empty(n), np.empty(n)
    d, window, w, tmp = np.empty(k, f32), np.empty(k, f32), np.empty(k, f32), np.empty(k, f32)
    offsets = np.arange(k).astype(f32)
    ramp = offsets - f32(0.5 * (k - 1))  # offsets from the strip's middle
    for i in range(n):
        d0 = f32(first[i] - centre[i])  # (first - centre).astype(f32)
        hw = f32(half_width[i]) + f32(0.5)
        bg = background[i]
        row = values[i]
        for j in range(k):
            dj = d0 + offsets[j]
            d[j] = dj
            x = hw - abs(dj)
            x = f32(0.0) if x < f32(0.0) else x  # np.clip(.., 0, 1)
            window[j] = f32(1.0) if x > f32(1.0) else x
        if use_gradient:  # two loops, so that the test is not made per pixel
            grad = gradient[i]
            for j in range(k):
                w[j] = window[j] * ((row[j] - bg) - grad * ramp[j])
        else:
            for j in range(k):
                w[j] = window[j] * (row[j] - bg)
        flux = _sum_f32(w, 0, k)
        safe = flux if abs(flux) > 0 else f32(1.0)
        for j in range(k):
            tmp[j] = w[j] * d[j]
        shift = _sum_f32(tmp, 0, k) / safe
        for j in range(k):
            dd = d[j] - shift
            tmp[j] = w[j] * (dd * dd)
        second = _sum_f32(tmp, 0, k) / safe
        centroid[i] = centre[i] + np.float64(shift)
        sigma[i] = np.float64(f32(np.sqrt(max(second, f32(0.0)))))  # a float32 root, as numpy's
        flux_out[i] = np.float64(flux)
        pixels[i] = np.float64(_sum_f32(window, 0, k))
    return centroid, sigma, flux_out, pixels


@jit
def _first_not_below(a: np.ndarray, lo: int, hi: int, value: float) -> int:
    """The first index in [lo, hi) of sorted ``a`` whose value is >= ``value`` (hi if none)."""
    while lo < hi:
        mid = (lo + hi) // 2
        if a[mid] < value:
            lo = mid + 1
        else:
            hi = mid
    return lo


@jit
def _first_above(a: np.ndarray, lo: int, hi: int, value: float) -> int:
    """The first index in [lo, hi) of sorted ``a`` whose value is > ``value`` (hi if none)."""
    while lo < hi:
        mid = (lo + hi) // 2
        if a[mid] > value:
            hi = mid
        else:
            lo = mid + 1
    return lo


@jit
def running_median(values: np.ndarray, size: int) -> np.ndarray:
    """scipy.ndimage.median_filter(values, size, mode="nearest") of a 1-D array, ``size`` odd:
    a window kept sorted, one value out and one in per step."""
    n = values.size
    half = size // 2
    out = np.empty_like(values)
    window = np.empty(size, values.dtype)
    for j in range(size):  # the window at 0: the edge value repeated ("nearest")
        window[j] = values[min(max(j - half, 0), n - 1)]
    window.sort()
    out[0] = window[half]
    for i in range(1, n):
        leaving = values[min(max(i - 1 - half, 0), n - 1)]
        entering = values[min(i + half, n - 1)]
        # any copy of ``leaving`` will do (equal values are interchangeable)
        pos = _first_not_below(window, 0, size - 1, leaving)
        # ``entering`` takes the place of ``leaving``: the values between shift by one
        if entering > window[pos]:
            place = _first_not_below(window, pos + 1, size, entering) - 1
            for j in range(pos, place):
                window[j] = window[j + 1]
        else:
            place = _first_above(window, 0, pos, entering)
            for j in range(pos, place, -1):
                window[j] = window[j - 1]
        window[place] = entering
        out[i] = window[half]
    return out


@jit
def _select(a: np.ndarray, k: int) -> float:
    """The ``k``-th smallest value of ``a`` (reordered in place): quickselect, the values
    before index ``k`` end up no larger than it."""
    lo, hi = 0, a.size - 1
    while lo < hi:
        pivot = a[(lo + hi) // 2]
        i, j = lo, hi
        while i <= j:
            while a[i] < pivot:
                i += 1
            while a[j] > pivot:
                j -= 1
            if i <= j:
                a[i], a[j] = a[j], a[i]
                i += 1
                j -= 1
        if k <= j:
            hi = j
        elif k >= i:
            lo = i
        else:
            break
    return a[k]


@jit
def _median_in_place(a: np.ndarray) -> float:
    """order_stats.median of a non-empty NaN-free 1-D array, in its dtype (reorders ``a``)."""
    n = a.size
    k = n // 2
    upper = _select(a, k)
    if n % 2:
        return upper
    # the (k-1)-th value is the largest of those before k; * 0.5 is / 2 exactly, in a's dtype
    return (a[:k].max() + upper) * np.float32(0.5)


@jit
def median(values: np.ndarray) -> float:
    """order_stats.median of a non-empty NaN-free 1-D array."""
    return _median_in_place(values.copy())


@jit
def smooth_groups(values: np.ndarray, groups: np.ndarray, labels: np.ndarray, size: int) -> np.ndarray:
    """profiles.smooth_along over the samples of each label in ``labels`` (in their order in
    ``values``), others unchanged: a running median of ``size`` (odd) with "nearest" ends, or
    the group's median when it has fewer than ``size`` samples."""
    out = values.copy()
    idx = np.empty(values.size, np.int64)
    group = np.empty_like(values)
    for label in labels:
        m = 0  # the group's samples, gathered by hand (numba's fancy indexing is slow on short arrays)
        for i in range(values.size):
            if groups[i] == label:
                idx[m] = i
                group[m] = values[i]
                m += 1
        if m == 0:
            continue
        if m < size:
            typical = _median_in_place(group[:m])
            for q in range(m):
                out[idx[q]] = typical
        else:
            smoothed = running_median(group[:m], size)
            for q in range(m):
                out[idx[q]] = smoothed[q]
    return out


@jit
def smoothed_widths(measured: np.ndarray, usable: np.ndarray, fallback: float, arm: np.ndarray,
                    size: int) -> np.ndarray:
    """robust_method._smoothed_widths, smoothed over ``size`` samples."""
    n = measured.size
    filled = np.empty(n)
    valid = np.empty(n)
    count = 0
    for i in range(n):
        filled[i] = measured[i] if usable[i] else np.nan
        if not np.isnan(filled[i]):
            valid[count] = filled[i]
            count += 1
    typical = _median_in_place(valid[:count]) if count else fallback
    for i in range(n):
        if np.isnan(filled[i]):
            filled[i] = typical
    out = smooth_groups(filled, arm, np.arange(2), size)
    for i in range(n):
        out[i] = max(out[i], 0.5)
    return out


@jit
def thresholded_weights(values: np.ndarray, background: np.ndarray,
                        fraction: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """profiles.thresholded_centroid up to its weighted sum of offsets (left to numpy: its
    matrix product is BLAS's, whose order of additions no loop here reproduces): each strip's
    weights above ``fraction`` of its peak (n, k), the peak and the weights' sum (float32)."""
    n, k = values.shape
    weight = np.empty((n, k), np.float32)
    peak, total = np.empty(n, np.float32), np.empty(n, np.float32)
    cut = np.float32(fraction)
    for i in range(n):
        bg = background[i]
        top = values[i, 0] - bg
        for j in range(1, k):
            top = max(top, values[i, j] - bg)
        level = cut * top
        for j in range(k):
            weight[i, j] = max((values[i, j] - bg) - level, np.float32(0.0))
        peak[i] = top
        total[i] = _sum_f32(weight[i], 0, k)
    return weight, peak, total


@jit
def scan_weights(image: np.ndarray, horizontal: bool, t: np.ndarray, centre: np.ndarray, half: int, n_edge: int,
                 fraction: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """profiles.scan_centroids up to the weighted sum: :func:`gather_strips`, the edge background
    and :func:`thresholded_weights` in one call: (first, inside, weight, peak, total)."""
    first, values, inside = gather_strips(image, horizontal, t, centre, half)
    low, high = edge_means(values, n_edge)
    background = np.float32(0.5) * (low + high)  # profiles.edge_background
    weight, peak, total = thresholded_weights(values, background, fraction)
    return first, inside, weight, peak, total


@jit
def walk_arm(lit: np.ndarray, inside: np.ndarray, max_gap: int) -> tuple[int, bool]:
    """robust_method._walk_arm: samples of the arm from the centre, and whether a border stopped it."""
    n = lit.size
    stop_gap = n
    if n >= max_gap:
        run = 0
        for i in range(n):
            run = 0 if lit[i] else run + 1
            if run == max_gap:
                stop_gap = i - max_gap + 1
                break
    stop_edge = n
    for i in range(n):
        if not inside[i]:
            stop_edge = i
            break
    return min(stop_gap, stop_edge), stop_edge < n and stop_edge <= stop_gap


@jit
def spread(flags: np.ndarray, arm: np.ndarray, reach: int) -> np.ndarray:
    """robust_method._spread: ``flags`` widened by ``reach`` samples either way within each of
    the arms 0 and 1 (samples in order)."""
    out = np.zeros_like(flags)
    for label in range(2):
        idx = np.flatnonzero(arm == label)
        m = idx.size
        for j in range(m):
            for q in range(max(j - reach, 0), min(j + reach + 1, m)):
                if flags[idx[q]]:
                    out[idx[j]] = True
                    break
    return out


@jit
def _abs_median(values: np.ndarray) -> float:
    """order_stats.median(np.abs(values)) of a non-empty float64 array (NaN-free)."""
    return _median_in_place(np.abs(values))


@inline
def _line_from_sums(sw: float, sx: float, sm: float, sxx: float, sxm: float) -> tuple[float, float]:
    """line_fit._line_from_sums."""
    xm, mm = sx / sw, sm / sw
    vxx = sxx - sx * xm
    slope = (sxm - sx * mm) / vxx if vxx > 0 else 0.0
    return mm - slope * xm, slope


@jit
def correlation_time(residuals: np.ndarray, segment: np.ndarray, max_lag: int) -> float:
    """line_fit.correlation_time."""
    n = residuals.size
    if n < 8:
        return 1.0
    r = residuals - residuals.sum() / n
    denom = 0.0
    for i in range(n):
        denom += r[i] * r[i]
    if denom <= 0:
        return 1.0
    tau = -1.0
    previous = 1.0  # rho(0)
    for lag in range(1, min(max_lag, n // 4) + 1, 2):
        rho = np.zeros(2)
        for q in range(2):  # lags ``lag`` (odd) and ``lag + 1`` (even)
            shift = lag + q
            dot, same = 0.0, 0
            for i in range(shift, n):
                if segment[i] == segment[i - shift]:
                    dot += r[i] * r[i - shift]
                    same += 1
            if same == 0:
                return max(tau, 1.0)
            rho[q] = dot / denom * n / same
        pair = previous + rho[0]
        if pair <= 0:
            break
        tau += 2.0 * pair
        previous = rho[1]
    return max(tau, 1.0)


@jit
def fit_line(t: np.ndarray, m: np.ndarray, ref: float, segment: np.ndarray, robust: bool, outlier_sigmas: float,
             estimate_correlation: bool, max_iterations: int,
             max_lag: int) -> tuple[float, float, np.ndarray, float, float, float, np.ndarray]:
    """line_fit.fit_line's arithmetic (n >= 1 samples).

    Returns (offset, slope, kept, residual variance, tau, residual mean square, [n, s1, s2]
    of the normal matrix).
    """
    n = t.size
    x = t - ref
    m0 = m.sum() / n  # centred, so that the sums keep their precision
    mc = m - m0
    kept = np.ones(n, np.bool_)
    if robust:
        sw = sx = sm = sxx = sxm = 0.0
        for i in range(n):
            sw += 1.0
            sx += x[i]
            sm += mc[i]
            sxx += x[i] * x[i]
            sxm += x[i] * mc[i]
        offset, slope = _line_from_sums(sw, sx, sm, sxx, sxm)
        r = mc - (offset + slope * x)
        scale = max(MAD_TO_SIGMA * _abs_median(r), 1e-9)
        reach = np.abs(x).max()
        for _ in range(max_iterations):
            sw = sx = sm = sxx = sxm = 0.0
            inverse = 1.0 / (TUKEY_C * scale)
            for i in range(n):
                z = r[i] * inverse
                wi = max(1.0 - z * z, 0.0)
                wi = wi * wi  # Tukey's biweight
                sw += wi
                sx += x[i] * wi
                sm += mc[i] * wi
                sxx += (x[i] * x[i]) * wi
                sxm += (x[i] * mc[i]) * wi
            new_offset, new_slope = _line_from_sums(sw, sx, sm, sxx, sxm)
            step = abs(new_offset - offset) + abs(new_slope - slope) * reach
            offset, slope = new_offset, new_slope
            r = mc - (offset + slope * x)
            if step < 1e-4 * scale:
                break
        scale = max(MAD_TO_SIGMA * _abs_median(r), 1e-9)
        kept = np.abs(r) <= outlier_sigmas * scale
    sw = sx = sm = sxx = sxm = 0.0
    for i in range(n):
        if kept[i]:
            sw += 1.0
            sx += x[i]
            sm += mc[i]
            sxx += x[i] * x[i]
            sxm += x[i] * mc[i]
    offset, slope = _line_from_sums(sw, sx, sm, sxx, sxm)
    rk = (mc - (offset + slope * x))[kept]
    variance = 0.0
    for v in rk:
        variance += v * v
    mean_square = variance / rk.size
    variance /= max(rk.size - 2, 1)
    tau = correlation_time(rk, segment[kept], max_lag) if estimate_correlation else 1.0
    return offset + m0, slope, kept, variance, tau, mean_square, np.array([sw, sx, sxx])


@jit
def label_areas(labels: np.ndarray, n: int) -> np.ndarray:
    """``np.bincount(labels.ravel(), minlength=n)`` of a 2-D array of labels 0..n-1
    (coarse._keep_cross_shape's component areas): one pass, no conversion to intp."""
    areas = np.zeros(n, np.int64)
    for i in range(labels.shape[0]):
        # runs of one label: a count in a register, not a store per pixel to the same counter
        current, run = labels[i, 0], 0
        for j in range(labels.shape[1]):
            label = labels[i, j]
            if label == current:
                run += 1
            else:
                areas[current] += run
                current, run = label, 1
        areas[current] += run
    return areas


@jit
def selected_samples(t: np.ndarray, arm: np.ndarray, centroid: np.ndarray, candidate: np.ndarray,
                     width: np.ndarray, smoothed_width: np.ndarray, ref: float, end_trim: int, min_per_arm: int,
                     max_width_ratio: float, outlier_sigmas: float) -> tuple[np.ndarray, np.ndarray, bool]:
    """robust_method._selected_samples: (candidates, samples for the final fit, done).

    ``candidate``: the lit and measurable samples (not changed); ``width``: each sample's
    measured profile sigma, ``smoothed_width`` the smoothed one (px). Not done (and the numpy
    code to take over) when no narrow sample is left for the first fit.
    """
    candidate = candidate.copy()
    for label in range(2):  # the arm tips
        idx = np.flatnonzero((arm == label) & candidate)
        n_trim = min(end_trim, max(idx.size - min_per_arm, 0))
        candidate[idx[idx.size - n_trim:]] = False
    wide = candidate & (width > max_width_ratio * smoothed_width)
    narrow = np.flatnonzero(candidate & ~wide)
    if narrow.size == 0:
        return candidate, candidate, False
    # the first fit, without the correlation time (so no lags)
    kept = fit_line(t[narrow].astype(np.float64), centroid[narrow], ref, arm[narrow], True, outlier_sigmas, False, 4,
                    0)[2]
    bad = wide.copy()
    bad[narrow[~kept]] = True
    reach = int(np.ceil(2.0 * median(smoothed_width))) + 2
    return candidate, candidate & ~spread(bad, arm, reach), True
