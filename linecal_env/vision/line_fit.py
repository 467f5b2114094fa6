"""Straight-line fits to centroid samples, and the cross centre where two lines meet.

A line is ``m = offset + slope * (t - ref)``: ``t`` is the sampled image coordinate
(a column for the near-horizontal line, a row for the near-vertical one), exact by
construction; ``m`` is the measured centroid (px). Least squares in ``m`` is therefore the
right estimator (no total least squares needed), as the thesis's rotate-then-fit trick.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from linecal_env.vision.compiled import kernels
from linecal_env.vision.order_stats import median
from linecal_env.vision.robust_constants import MAD_TO_SIGMA, TUKEY_C

_MAX_LAG = 200  # correlation_time's longest lag, samples


@dataclass(frozen=True)
class FittedLine:
    """Result of :func:`fit_line`; ``covariance`` is of (offset px, slope)."""

    offset: float
    slope: float
    ref: float
    covariance: np.ndarray
    residual_rms: float
    kept: np.ndarray  # bool per input sample
    correlation_samples: float  # integrated autocorrelation time of the residuals (>= 1)

    @property
    def n_kept(self) -> int:
        return int(np.count_nonzero(self.kept))

    @property
    def n_rejected(self) -> int:
        return int(self.kept.size - self.n_kept)


def _line_from_sums(sums: np.ndarray) -> tuple[float, float]:
    """Weighted least-squares (offset, slope) of ``m`` against ``x`` from the weighted sums of
    (1, x, m, x^2, x m)."""
    sw, sx, sm, sxx, sxm = sums.tolist()
    xm, mm = sx / sw, sm / sw
    vxx = sxx - sx * xm
    slope = (sxm - sx * mm) / vxx if vxx > 0 else 0.0
    return mm - slope * xm, slope


def _robust_scale(r: np.ndarray) -> float:
    """Robust sigma of residuals about a fitted line (their median is ~0 by construction)."""
    return MAD_TO_SIGMA * median(np.abs(r))


def correlation_time(residuals: np.ndarray, segment: np.ndarray, max_lag: int = _MAX_LAG) -> float:
    """Integrated autocorrelation time (samples, >= 1) of residuals within each segment.

    Neighbouring centroids share defocus blur and speckle, so their errors are correlated;
    the least-squares sigmas are scaled by this factor to stay honest. Geyer's initial
    positive sequence: autocorrelations are summed in pairs (lags 2k, 2k+1) for as long as
    a pair's sum stays positive, which is less easily cut short by noise than stopping at
    the first negative lag.
    """
    n = residuals.size
    if n < 8:
        return 1.0
    r = residuals - residuals.mean()
    denom = float(np.dot(r, r))
    if denom <= 0:
        return 1.0

    def rho(lag: int) -> float | None:
        same = segment[lag:] == segment[:-lag]
        if not same.any():
            return None
        return float(np.dot(r[lag:][same], r[:-lag][same])) / denom * n / same.sum()

    tau = -1.0
    previous = 1.0  # rho(0)
    for lag in range(1, min(max_lag, n // 4) + 1, 2):
        odd, even = rho(lag), rho(lag + 1)
        if odd is None or even is None:
            break
        pair = previous + odd
        if pair <= 0:
            break
        tau += 2.0 * pair
        previous = even
    return float(max(tau, 1.0))


def fit_line(
    t: np.ndarray,
    m: np.ndarray,
    ref: float,
    segment: np.ndarray,
    robust: bool,
    outlier_sigmas: float = 4.0,
    estimate_correlation: bool = True,
    max_iterations: int = 8,
) -> FittedLine:
    """Fit ``m = offset + slope * (t - ref)``; ``segment`` labels the arm of each sample.

    ``robust``: Tukey-biweight iteratively reweighted least squares, then samples beyond
    ``outlier_sigmas`` robust sigmas are dropped and the line is refitted by ordinary
    least squares. Otherwise a single ordinary least-squares fit (the thesis's).
    ``estimate_correlation`` False skips the (slower) correlation-time estimate for
    intermediate fits; their covariance then assumes independent samples.
    """
    t = np.asarray(t, float)
    m = np.asarray(m, float)
    jit = kernels()
    if jit is not None and t.size:  # the same steps in loops: ~60 numpy calls fewer per fit
        offset, slope, kept, variance, tau, mean_square, (n, s1, s2) = jit.fit_line(
            t, m, float(ref), np.asarray(segment, np.int64), robust, outlier_sigmas, estimate_correlation,
            max_iterations, _MAX_LAG)
        return _fitted(offset, slope, ref, n, s1, s2, variance, tau, mean_square, kept)
    x = t - ref
    kept = np.ones(t.size, bool)
    m0 = float(m.mean()) if m.size else 0.0  # centred, so that the sums keep their precision
    mc = m - m0
    # Every weighted fit below needs the same five weighted sums, one product with the weights.
    basis = np.stack([np.ones_like(x), x, mc, x * x, x * mc])
    if robust:
        offset, slope = _line_from_sums(basis.sum(axis=1))
        r = mc - (offset + slope * x)
        scale = max(_robust_scale(r), 1e-9)
        reach = float(np.abs(x).max()) if x.size else 0.0
        for _ in range(max_iterations):
            w = r * (1.0 / (TUKEY_C * scale))
            np.multiply(w, w, out=w)
            np.subtract(1.0, w, out=w)
            np.maximum(w, 0.0, out=w)
            np.multiply(w, w, out=w)  # Tukey's biweight (1 - z^2)^2 inside |z| < 1, else 0
            new_offset, new_slope = _line_from_sums(basis @ w)
            step = abs(new_offset - offset) + abs(new_slope - slope) * reach
            offset, slope = new_offset, new_slope
            r = mc - (offset + slope * x)
            if step < 1e-4 * scale:
                break
        scale = max(_robust_scale(r), 1e-9)
        kept = np.abs(r) <= outlier_sigmas * scale
        sums = basis[:, kept].sum(axis=1)
    else:
        sums = basis.sum(axis=1)
    offset, slope = _line_from_sums(sums)
    r = mc - (offset + slope * x)
    rk = r[kept]
    dof = max(rk.size - 2, 1)
    variance = float(np.dot(rk, rk)) / dof
    tau = correlation_time(rk, np.asarray(segment)[kept]) if estimate_correlation else 1.0
    return _fitted(offset + m0, slope, ref, float(sums[0]), float(sums[1]), float(sums[3]), variance, tau,
                   float(np.mean(rk * rk)), kept)


def _fitted(offset: float, slope: float, ref: float, n: float, s1: float, s2: float, variance: float, tau: float,
            mean_square: float, kept: np.ndarray) -> FittedLine:
    """The :class:`FittedLine` of a fit whose kept samples' normal matrix is [[n, s1], [s1, s2]]
    (sums of 1 and x, x^2), with residual ``variance`` (px^2, per degree of freedom) and mean
    square (px^2), and correlation time ``tau`` (samples)."""
    det = n * s2 - s1 * s1  # the normal matrix, inverted in closed form
    covariance = np.array([[s2, -s1], [-s1, n]]) / det * (variance * tau)
    return FittedLine(offset, slope, ref, covariance, math.sqrt(mean_square), kept, tau)


def intersect(horizontal: FittedLine, vertical: FittedLine) -> tuple[float, float, np.ndarray]:
    """Crossing point (u, v px) of ``v = h(u)`` and ``u = g(v)`` and its 2x2 covariance."""

    def crossing(p: np.ndarray) -> np.ndarray:
        a_h, b_h, a_v, b_v = p
        u = (a_v + b_v * (a_h - b_h * horizontal.ref - vertical.ref)) / (1.0 - b_v * b_h)
        return np.array([u, a_h + b_h * (u - horizontal.ref)])

    p = np.array([horizontal.offset, horizontal.slope, vertical.offset, vertical.slope])
    cov = np.zeros((4, 4))
    cov[:2, :2], cov[2:, 2:] = horizontal.covariance, vertical.covariance
    steps = np.sqrt(np.maximum(np.diag(cov), 1e-18)) * 1e-3 + 1e-9
    jac = np.empty((2, 4))
    for k in range(4):
        dp = np.zeros(4)
        dp[k] = steps[k]
        jac[:, k] = (crossing(p + dp) - crossing(p - dp)) / (2 * steps[k])
    u, v = crossing(p)
    return float(u), float(v), jac @ cov @ jac.T


def line_angle_deg(line: FittedLine, direction: str) -> tuple[float, float]:
    """A line's rotation (deg, cross-angle convention) and its 1-sigma (deg).

    Near-horizontal ``v = a + b u`` points along (cos t, -sin t), so t = -atan(b); the
    near-vertical ``u = a + b v`` runs up along (-sin t, -cos t), so t = +atan(b).
    """
    sign = -1.0 if direction == "horizontal" else 1.0
    angle = sign * math.degrees(math.atan(line.slope))
    sigma = math.degrees(math.sqrt(max(line.covariance[1, 1], 0.0)) / (1.0 + line.slope**2))
    return angle, sigma
