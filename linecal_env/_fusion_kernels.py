"""numba kernel behind :meth:`linecal_env.fusion.ReadingFuser.fuse_rows` (importing this
module needs numba).

:meth:`ReadingFuser.fuse` stays the reference: this is its loop, frame by frame, over rows of
frames already known (the batched simulator's, whose frames follow from its exposure batch
and noise stream), with the vector env's arithmetic (:meth:`ReadingFuser.fuse_batch`): the
same operations in the same order, so the same floats (``fastmath=False``: no fused
multiply-add, no reassociation). tests/test_fusion.py checks it against both.

Units: x, z mm, gamma rad; rows are arms.
"""

from __future__ import annotations

import math

import numba
import numpy as np

jit = numba.njit(cache=True, error_model="numpy", fastmath=False)

OK, NO_CROSS, VIBRATION, INCOMPLETE = 0, 1, 2, 3  # outcome codes of a row


@jit
def _update(x: np.ndarray, P: np.ndarray, z: np.ndarray, r: np.ndarray) -> None:
    """One Kalman update of x, P (3,) with frame z (ReadingFuser._update_batch, one row)."""
    for i in range(3):
        p = P[i]
        k = p / (p + r[i])
        x[i] += k * (z[i] - x[i])
        one_minus = 1.0 - k
        P[i] = one_minus * one_minus * p + k * k * r[i]  # (1.0 - k) ** 2 * p + k * k * r


@jit
def fuse_rows(frames: np.ndarray, count: np.ndarray, r: np.ndarray, target: np.ndarray, gate: float,
              widen: float, min_frames: int, max_frames: int, max_failed_reads: int, max_rejection: float,
              min_used: int) -> tuple:
    """Fuse each row's frames (k, W, 3) in order (NaN x: no cross), of which the first
    ``count[i]`` exist, as ReadingFuser.fuse takes them. Returns x, P (k, 3) (NaN unless OK),
    frames used, rejected, failed, taken (k,) and the outcome code (k,): OK, NO_CROSS,
    VIBRATION, or INCOMPLETE where the row ran out of frames before the fusion ended."""
    k = frames.shape[0]
    x, P = np.full((k, 3), np.nan), np.full((k, 3), np.nan)
    used, rejected = np.zeros(k, dtype=np.int64), np.zeros(k, dtype=np.int64)
    failed, taken = np.zeros(k, dtype=np.int64), np.zeros(k, dtype=np.int64)
    outcome = np.zeros(k, dtype=np.int64)
    first = np.empty((min_frames, 3))
    column = np.empty(min_frames)
    xa, Pa, start = np.empty(3), np.empty(3), np.empty(3)
    mid = min_frames // 2
    for a in range(k):
        n, t, lost, got, code = count[a], 0, 0, 0, OK
        while got < min_frames:  # the first frames with a cross
            if t >= n:
                code = INCOMPLETE
                break
            z = frames[a, t]
            t += 1
            if math.isnan(z[0]):
                lost += 1
                if lost > max_failed_reads:
                    code = NO_CROSS
                    break
                continue
            first[got] = z
            got += 1
        taken[a], failed[a] = t, lost
        if code != OK:
            outcome[a] = code
            continue
        for i in range(3):  # their median (_median_rows): the column sorted by insertion (a few values)
            for j in range(min_frames):
                v, m = first[j, i], j
                while m > 0 and column[m - 1] > v:
                    column[m] = column[m - 1]
                    m -= 1
                column[m] = v
            start[i] = column[mid] if min_frames % 2 else (column[mid - 1] + column[mid]) / 2.0
            xa[i] = start[i]
            Pa[i] = 1e6 * r[i]
        good = bad = 0
        for j in range(min_frames):  # gated against the median, then fused
            z = first[j]
            d2 = 0.0
            for i in range(3):
                y = z[i] - start[i]
                d2 += y * y / (r[i] * widen)
            if d2 <= gate:
                _update(xa, Pa, z, r)
                good += 1
            else:
                bad += 1
        seen = min_frames
        while True:  # one frame at a time until converged or the frame limit
            if good >= min_frames and Pa[0] <= target[0] and Pa[1] <= target[1] and Pa[2] <= target[2]:
                break
            if seen >= max_frames:
                break
            if t >= n:
                code = INCOMPLETE
                break
            z = frames[a, t]
            t += 1
            seen += 1
            if math.isnan(z[0]):
                lost += 1
                if lost > max_failed_reads:
                    break
                continue
            d2 = 0.0
            for i in range(3):
                y = z[i] - xa[i]
                d2 += y * y / (Pa[i] + r[i])
            if d2 <= gate:
                _update(xa, Pa, z, r)
                good += 1
            else:
                bad += 1
        taken[a], failed[a], used[a], rejected[a] = t, lost, good, bad
        if code == OK and (good < min_used or bad > max_rejection * (good + bad)):
            code = VIBRATION
        outcome[a] = code
        if code == OK:
            x[a], P[a] = xa, Pa
    return x, P, used, rejected, failed, taken, outcome
