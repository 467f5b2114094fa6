"""The two lines of the cross from a black-and-white mask (thesis 3.3.2), and double images.

Lines are (rho, theta, votes) in OpenCV's normal form ``x cos(theta) + y sin(theta) = rho``
(x = column, y = row, px of the mask).
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from linecal_env.vision.errors import Ambiguous, NoCross
from linecal_env.vision.params import DetectSettings


def _angle_between_deg(a: np.ndarray | float, b: float) -> np.ndarray:
    """Unsigned angle (deg, 0..90) between line normals ``a`` and ``b`` (rad), modulo pi."""
    return np.degrees(np.abs((np.asarray(a) - b + math.pi / 2) % math.pi - math.pi / 2))


def _refine_hough(mask: np.ndarray, line: np.ndarray, span_deg: float, resolution_deg: float, votes: int) -> np.ndarray:
    """Hough lines at ``resolution_deg`` within +-``span_deg`` of ``line``, strongest first.

    Returned as (n, 3) rows of (rho, theta, votes), with theta kept near ``line``'s.
    """
    lo, hi = line[1] - math.radians(span_deg), line[1] + math.radians(span_deg)
    # OpenCV's theta range is [0, pi); a window across 0 or pi wraps round, with the
    # sign of rho flipped, and is mapped back next to ``line``.
    windows = [(max(lo, 0.0), min(hi, math.pi), 0.0)]
    if lo < 0:
        windows.append((math.pi + lo, math.pi, -math.pi))
    if hi > math.pi:
        windows.append((0.0, hi - math.pi, math.pi))
    found: list[np.ndarray] = [line[None, :]]
    for start, stop, shift in windows:
        if stop - start <= 0:
            continue
        lines = cv2.HoughLinesWithAccumulator(mask, 1, math.radians(resolution_deg), votes, min_theta=start,
                                              max_theta=stop)
        if lines is not None and len(lines):
            rows = lines.reshape(-1, 3).astype(np.float64)
            if shift:
                rows[:, 0] *= -1.0
                rows[:, 1] += shift
            found.append(rows)
    stacked = np.concatenate(found)
    return stacked[np.argsort(-stacked[:, 2], kind="stable")]


def hough_pair(mask: np.ndarray, xs: np.ndarray, ys: np.ndarray,
               params: DetectSettings) -> tuple[np.ndarray, np.ndarray]:
    """The strongest Hough line and the strongest one roughly perpendicular to it.

    Each is (rho, theta, votes) in OpenCV's normal form ``x cos(theta) + y sin(theta) = rho``
    (x = column, y = row). A transform at 4x the angular step finds both, then each is
    refined at ``params.hough_resolution_deg`` near its angle (a quarter of the cost).
    Raises NoCross for fewer than two lines and Ambiguous for two strong parallel lines
    (two overlapping crosses) in the refined transform.
    """
    extent = max(xs.max() - xs.min(), ys.max() - ys.min()) + 1
    votes = max(6, int(0.2 * extent))
    step = 4.0 * params.hough_resolution_deg
    # Only the mask up to its last lit row and column: OpenCV reads every pixel of what it is
    # given, but a pixel votes for rho from its own (x, y), and the accumulator is only
    # narrower (its rho range stays centred on 0, an odd number of bins), so the lines and
    # votes are the same; a quarter to a third less to read in a centred cross's mask.
    mask = mask[: int(ys.max()) + 1, : int(xs.max()) + 1]
    lines = cv2.HoughLinesWithAccumulator(mask, 1, math.radians(step), votes)
    if lines is None or len(lines) == 0:
        raise NoCross("no straight line in the lit shape")
    lines = lines.reshape(-1, 3).astype(np.float64)
    crossing = _angle_between_deg(lines[:, 1], lines[0, 1]) >= params.min_line_angle_deg
    if not crossing.any():
        raise NoCross("found only one line: the cross is incomplete (an arm hidden or off the screen?)")
    best = []
    for coarse_line in (lines[0], lines[np.argmax(crossing)]):
        top = _refine_hough(mask, coarse_line, step, params.hough_resolution_deg, votes)[0]
        if _has_parallel_copy(xs, ys, top[1]):
            raise Ambiguous("two strong parallel lines: two overlapping crosses (double reflection?)")
        best.append(top)
    return best[0], best[1]


def _has_parallel_copy(xs: np.ndarray, ys: np.ndarray, theta: float) -> bool:
    """Does the lit shape hold two parallel lines at angle ``theta`` (normal, rad)?

    Projects the lit pixels onto the line's normal: one line is one hump; a second copy
    of the cross (double reflection) makes a second hump, at least half as high, with a
    dip between them below half of the lower one. The other line of the cross projects to
    a low, flat floor.
    """
    rho = xs * math.cos(theta) + ys * math.sin(theta)
    counts = np.bincount(np.rint(rho - rho.min()).astype(np.int64)).astype(float)
    counts = np.convolve(counts, np.ones(3) / 3.0, mode="same")
    first = int(np.argmax(counts))
    # The first hump spans where the profile stays above half its height.
    low = np.flatnonzero(counts < 0.5 * counts[first])
    left = low[low < first].max() if np.any(low < first) else 0
    right = low[low > first].min() if np.any(low > first) else counts.size - 1
    index = np.arange(counts.size)
    beyond = (index <= left) | (index >= right)
    if not beyond.any():
        return False
    second = int(np.argmax(np.where(beyond, counts, 0.0)))
    if counts[second] < 0.5 * counts[first]:
        return False
    between = counts[min(first, second):max(first, second) + 1]
    return bool(between.min() < 0.5 * counts[second])
