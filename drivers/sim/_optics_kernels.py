"""numba kernels behind :meth:`drivers.sim.laser.StandardPath.trace` and
:meth:`drivers.sim.exposure.Shakes.sizes` (importing this module needs numba).

The numpy code (``StandardPath._trace_numpy``, ``Shakes._twist_sizes_numpy``) stays the
reference; these kernels are its elementwise arithmetic beam by beam (frame by frame), the same operations in the same order, so the results
are the same floats (IEEE +, −, ×, ÷, |·|, √ are exact functions of their operands; no fused
multiply-add, no reassociation: ``fastmath=False``). The matrix-vector products stay with
numpy (BLAS rounds a row differently with the layout and the number of rows): the caller
computes them and hands them in. Comments name the numpy lines they stand for.
``error_model="numpy"``: a beam parallel to a plane gives inf/NaN as numpy does.

Units: mm, box frame; arrays float64, rows are beams.
"""

from __future__ import annotations

import math

import numba
import numpy as np

jit = numba.njit(cache=True, error_model="numpy", fastmath=False)


@jit
def path_points(o: np.ndarray, d: np.ndarray, dn: np.ndarray, c: np.ndarray, normal: np.ndarray,
                centre: np.ndarray, screen2_x: float) -> tuple:
    """From origins o, directions d (M, 3), d·n (M,) and (centre − o)·n (M,): the splitter
    distance t (M,), splitter point, its offset from the plate centre, screen 1 point, reflected
    direction, screen 2 point (M, 3 each)."""
    m = o.shape[0]
    t = np.empty(m)
    split, q, at1, r, at2 = np.empty((m, 3)), np.empty((m, 3)), np.empty((m, 3)), np.empty((m, 3)), np.empty((m, 3))
    for i in range(m):
        ti = c[i] / dn[i]  # t = ((centre - o) @ n) / dn
        t[i] = ti
        for j in range(3):
            split[i, j] = o[i, j] + ti * d[i, j]  # split = o + t[:, None] * d
            q[i, j] = split[i, j] - centre[j]  # q = split - centre
        k1 = (-split[i, 1]) / d[i, 1]
        two_dn = 2.0 * dn[i]
        for j in range(3):
            at1[i, j] = split[i, j] + k1 * d[i, j]  # at1 = split + (-split[:, 1] / dy)[:, None] * d
            r[i, j] = d[i, j] - two_dn * normal[j]  # r = d - 2.0 * dn[:, None] * n
        k2 = (screen2_x - split[i, 0]) / r[i, 0]
        for j in range(3):
            at2[i, j] = split[i, j] + k2 * r[i, j]  # at2 = split + ((screen2_x - split[:, 0]) / r[:, 0])[:, None] * r
    return t, split, q, at1, r, at2


@jit
def path_margins(o: np.ndarray, d: np.ndarray, dn: np.ndarray, t: np.ndarray, split: np.ndarray, q: np.ndarray,
                 qu: np.ndarray, qu_slack: np.ndarray, at1: np.ndarray, r: np.ndarray, at2: np.ndarray,
                 faces: np.ndarray, half_sizes: np.ndarray, outer: float, lo: np.ndarray, hi: np.ndarray,
                 screen2_y: float, max_range: float) -> tuple:
    """Which beams are on the path (M,), the legs' lengths (3, M) and the slack of the first
    len(qu_slack) beams, from :func:`path_points`' results and q·u of all beams (``qu``) and of
    those first ones alone (``qu_slack``)."""
    m = o.shape[0]
    s_rows = qu_slack.shape[0]
    ok = np.empty(m, dtype=np.bool_)
    legs = np.empty((3, m))
    slack = np.empty(s_rows)
    margin = np.empty(18)
    for i in range(m):
        dy = d[i, 1]
        for f in range(2):  # the window at both faces of the front wall
            s = (faces[f, 0] - o[i, 1]) / dy  # s = (faces - o[:, 1]) / dy
            margin[2 * f] = half_sizes[2 * f, 0] - abs(o[i, 0] + s * d[i, 0])  # window = o.T + s * d.T
            margin[2 * f + 1] = half_sizes[2 * f + 1, 0] - abs(o[i, 2] + s * d[i, 2])
        margin[4] = half_sizes[4, 0] - abs(qu[i])  # half_sizes - np.abs(across)
        margin[5] = half_sizes[5, 0] - abs(q[i, 2])
        margin[6] = half_sizes[6, 0] - abs(at1[i, 0])
        margin[7] = half_sizes[7, 0] - abs(at1[i, 2])
        margin[8] = half_sizes[8, 0] - abs(at2[i, 1] - screen2_y)
        margin[9] = half_sizes[9, 0] - abs(at2[i, 2])
        margin[10] = outer - o[i, 1]
        margin[11] = -split[i, 1]
        for j in range(3):
            margin[12 + j] = split[i, j] - lo[j]
            margin[15 + j] = hi[j] - split[i, j]
        inside = dy > 0.0 and t[i] > 0.0 and r[i, 0] > 0.0 and t[i] <= max_range
        for k in range(18):
            inside = inside and margin[k] > 0.0
        ok[i] = inside
        # legs = np.sqrt(np.add.reduce(legs * legs, axis=2)): the squares summed in order
        a0, a1, a2 = split[i, 0] - o[i, 0], split[i, 1] - o[i, 1], split[i, 2] - o[i, 2]
        legs[0, i] = math.sqrt((a0 * a0 + a1 * a1) + a2 * a2)
        a0, a1, a2 = at1[i, 0] - split[i, 0], at1[i, 1] - split[i, 1], at1[i, 2] - split[i, 2]
        legs[1, i] = math.sqrt((a0 * a0 + a1 * a1) + a2 * a2)
        a0, a1, a2 = at2[i, 0] - split[i, 0], at2[i, 1] - split[i, 1], at2[i, 2] - split[i, 2]
        legs[2, i] = math.sqrt((a0 * a0 + a1 * a1) + a2 * a2)
        if i < s_rows:
            steep = dy > 0.1 and abs(dn[i]) > 0.1 and r[i, 0] > 0.1
            if inside and steep:
                margin[4] = half_sizes[4, 0] - abs(qu_slack[i])  # this row's product over these rows alone
                least = margin[0]
                for k in range(1, 18):
                    least = min(least, margin[k])
                slack[i] = least
            else:
                slack[i] = -np.inf
    return ok, legs, slack


@jit
def twist_sizes(tw: np.ndarray) -> tuple:
    """Per frame of shakes ``tw`` (K, F, S, 6) (mm, rad): the largest |entry|, and the largest
    translation and rotation (K, F each) over the S instants (Shakes._twist_sizes_numpy)."""
    k, f, s = tw.shape[0], tw.shape[1], tw.shape[2]
    peak, move, rot = np.empty((k, f)), np.empty((k, f)), np.empty((k, f))
    for a in range(k):
        for b in range(f):
            largest, move2, rot2 = 0.0, 0.0, 0.0
            for i in range(s):
                x = tw[a, b, i]
                for j in range(6):
                    largest = max(largest, abs(x[j]))
                move2 = max(move2, (x[0] * x[0] + x[1] * x[1]) + x[2] * x[2])  # the three squares summed in order
                rot2 = max(rot2, (x[3] * x[3] + x[4] * x[4]) + x[5] * x[5])
            peak[a, b], move[a, b], rot[a, b] = largest, math.sqrt(move2), math.sqrt(rot2)
    return peak, move, rot
