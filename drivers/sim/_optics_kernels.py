"""numba kernels behind :meth:`drivers.sim.laser.StandardPath.trace` and
:meth:`drivers.sim.exposure.Shakes.sizes` (importing this module needs numba).

The numpy code (``StandardPath._trace_numpy``, ``Shakes._twist_sizes_numpy``) stays the
reference; these kernels are its elementwise arithmetic beam by beam (frame by frame), the same
operations in the same order, so the results are the same floats (IEEE +, −, ×, ÷, |·|, √ are
exact functions of their operands; no fused multiply-add, no reassociation: ``fastmath=False``).
The matrix-vector products stay with numpy (BLAS rounds a row differently with the layout and
the number of rows): the caller computes them and hands them in. Comments name the numpy lines
they stand for. ``error_model="numpy"``: a beam parallel to a plane gives inf/NaN as numpy does.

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


@jit
def _fold(x: float) -> float:
    """fold_cross_angle of one angle (rad) into (−45°, 45°]: −((−x + π/4) % (π/2) − π/4). A NaN
    (an unseen beam) comes out as numpy's arithmetic hands it through, sign bit included."""
    if x != x:
        return x
    return -((-x + 0.25 * np.pi) % (0.5 * np.pi) - 0.25 * np.pi)


@jit
def shake_classes(meets: np.ndarray, peaks: np.ndarray, rot: np.ndarray, move: np.ndarray, negligible: float,
                  max_rad: float, max_cross: float, on_standard: bool) -> tuple:
    """Per frame (N, F): ``shaken`` (meets a shake of at least ``negligible``) and ``small``
    (shaken, and linear by the bounds: every shaken frame where the path is not standard), and
    the arms with a small frame (expose's step 1)."""
    n, f = meets.shape
    shaken = np.empty((n, f), dtype=np.bool_)
    small = np.empty((n, f), dtype=np.bool_)
    any_shaken = False
    for a in range(n):
        for k in range(f):
            shaken[a, k] = meets[a, k] and peaks[a, k] >= negligible
            any_shaken = any_shaken or shaken[a, k]
    probed = np.empty(n, dtype=np.int64)
    count = 0
    for a in range(n):
        has = False
        for k in range(f):
            if on_standard and any_shaken:
                small[a, k] = shaken[a, k] and rot[a, k] <= max_rad and rot[a, k] * move[a, k] <= max_cross
            else:
                small[a, k] = shaken[a, k]
            has = has or small[a, k]
        if has and on_standard and any_shaken:
            probed[count] = a
            count += 1
    return shaken, small, probed[:count]


@jit
def linear_frames(readings: np.ndarray, visible: np.ndarray, optical: np.ndarray, rest_angle: np.ndarray,
                  slack: np.ndarray, reach: np.ndarray, f: int, probed: np.ndarray, small: np.ndarray,
                  move: np.ndarray, rot: np.ndarray, twist: np.ndarray, slack_factor: float, probe: float) -> tuple:
    """expose's step 2 up to the products: from both cameras' readings (2, M, 3), visibility and
    optical paths (2, M) of the N rest beams and then 12 probes per probed arm, and
    ``rest_angle`` (2, N) = arctan2(sin 4γ, cos 4γ) of the rest readings' angles γ: the frames at
    rest (``mean`` (2, N, F, 3): exposure._at_rest, ``seen``, ``smear`` (zero), ``path`` (2, N, F)), which frames are
    ``linear`` (N, F) and, for those (la, lf in row-major order), the derivatives' differences
    over 2h ``D`` (2, P, 6, 3), the index of each one's arm among the probed, its mean shake
    (L, 6) and the shake less its mean (L, 16, 6)."""
    n = rest_angle.shape[1]
    p = probed.shape[0]
    mean = np.empty((2, n, f, 3))
    seen = np.empty((2, n, f), dtype=np.bool_)
    smear = np.zeros((2, n, f))
    path = np.empty((2, n, f))
    for c in range(2):
        for a in range(n):
            gamma = _fold(0.25 * rest_angle[c, a])  # fold_cross_angle(0.25 * arctan2(...))
            for k in range(f):
                mean[c, a, k, 0] = readings[c, a, 0]  # np.repeat(rest_mean[:, :, None, :], f, axis=2)
                mean[c, a, k, 1] = readings[c, a, 1]
                mean[c, a, k, 2] = gamma
                seen[c, a, k] = visible[c, a]
                path[c, a, k] = optical[c, a] if visible[c, a] else 0.0  # np.where(seen, optical[:, :n, None], 0.0)
    linear = np.zeros((n, f), dtype=np.bool_)
    for i in range(p):
        a = probed[i]
        probe_seen = True  # np.logical_and.reduce(visible[:, n:].reshape(2, P, 12), axis=(0, 2))
        for c in range(2):
            for j in range(12):
                probe_seen = probe_seen and visible[c, n + 12 * i + j]
        for k in range(f):
            # bound = SLACK_FACTOR * (max(move, PROBE) + (reach + 10.0) * max(rot, PROBE))
            bound = slack_factor * (max(move[a, k], probe) + (reach[a] + 10.0) * max(rot[a, k], probe))
            linear[a, k] = small[a, k] and bound < slack[a] and probe_seen
    D = np.empty((2, p, 6, 3))
    two_h = 2.0 * probe
    for c in range(2):
        for i in range(p):
            for s in range(6):
                plus, minus = n + 12 * i + s, n + 12 * i + 6 + s  # probe[:, :, 0] - probe[:, :, 1]
                for j in range(3):
                    d = readings[c, plus, j] - readings[c, minus, j]
                    if j == 2:  # an angle difference across the ±45° fold
                        d = _fold(d)
                    D[c, i, s, j] = d / two_h
    count = 0
    for a in range(n):
        for k in range(f):
            if linear[a, k]:
                count += 1
    la = np.empty(count, dtype=np.int64)
    lf = np.empty(count, dtype=np.int64)
    row = np.empty(count, dtype=np.int64)  # np.searchsorted(probed, la)
    mean_tw = np.empty((count, 6))
    centred = np.empty((count, twist.shape[2], 6))
    samples = twist.shape[2]
    m = 0
    for i in range(p):  # probed is ascending: la in row-major order
        a = probed[i]
        for k in range(f):
            if linear[a, k]:
                la[m], lf[m], row[m] = a, k, i
                for j in range(6):  # np.add.reduce(tw, axis=1) / 16: the instants summed in order
                    total = twist[a, k, 0, j]
                    for s in range(1, samples):
                        total += twist[a, k, s, j]
                    mean_tw[m, j] = total / samples
                for s in range(samples):
                    for j in range(6):
                        centred[m, s, j] = twist[a, k, s, j] - mean_tw[m, j]
                m += 1
    return mean, seen, smear, path, linear, D, la, lf, row, mean_tw, centred


@jit
def finish_frames(mean: np.ndarray, smear: np.ndarray, seen: np.ndarray, readings: np.ndarray, la: np.ndarray,
                  lf: np.ndarray, moved: np.ndarray, spread: np.ndarray, samples: int, half: np.ndarray) -> tuple:
    """expose after the products: the linear frames' mean (rest reading + J · mean shake
    ``moved`` (2, L, 3), its angle folded) and smear from ``spread`` (2, L) (in place), then every
    frame's ``in_view`` and ``readable`` (2, N, F) by the half fields ``half`` (2, 2, 2) (whole,
    inside the edge margin; camera; x, z) and ``truth`` (2, N, F, 3), the rest readings."""
    for c in range(2):
        for m in range(la.shape[0]):
            a, k = la[m], lf[m]
            for j in range(3):
                v = readings[c, a, j] + moved[c, m, j]  # readings[:, la] + (Jl @ mean_tw)
                if j == 2:
                    v = _fold(v)
                mean[c, a, k, j] = v
            smear[c, a, k] = math.sqrt(0.5 * spread[c, m] / samples)
    _, n, f = seen.shape
    in_view = np.empty((2, n, f), dtype=np.bool_)
    readable = np.empty((2, n, f), dtype=np.bool_)
    truth = np.empty((2, n, f, 3))
    for c in range(2):
        for a in range(n):
            for k in range(f):
                x, z = abs(mean[c, a, k, 0]), abs(mean[c, a, k, 1])
                in_view[c, a, k] = seen[c, a, k] and x <= half[0, c, 0] and z <= half[0, c, 1]
                readable[c, a, k] = seen[c, a, k] and x <= half[1, c, 0] and z <= half[1, c, 1]
                for j in range(3):
                    truth[c, a, k, j] = readings[c, a, j]
    return in_view, readable, truth


@jit
def reflect_rows(v: np.ndarray, vn: np.ndarray, normal: np.ndarray) -> np.ndarray:
    """Directions v (M, 3) mirrored across the plane of unit ``normal``, from v · n (M,):
    box_layout.reflect_directions, ``v - 2.0 * (v @ n)[..., None] * n``."""
    out = np.empty((v.shape[0], 3))
    for i in range(v.shape[0]):
        k = 2.0 * vn[i]
        for j in range(3):
            out[i, j] = v[i, j] - k * normal[j]
    return out


@jit
def screen_arms(point: np.ndarray, centre: np.ndarray, direction: np.ndarray, arm_z: np.ndarray, zn: np.ndarray,
                dn: np.ndarray) -> tuple:
    """For ScreenCamera.displayed_at: the offsets ``point - centre`` of beams meeting a screen
    and the laser Z arm moved along the beam into the screen plane, ``arm_z - (zn / dn)[:, None]
    * direction`` (M, 3 each), from arm_z · n and direction · n (M,)."""
    m = point.shape[0]
    offset, arm = np.empty((m, 3)), np.empty((m, 3))
    for i in range(m):
        k = zn[i] / dn[i]
        for j in range(3):
            offset[i, j] = point[i, j] - centre[j]
            arm[i, j] = arm_z[i, j] - k * direction[i, j]
    return offset, arm


@jit
def screen_readings(out: np.ndarray, x: np.ndarray, z: np.ndarray, angle: np.ndarray, mirrored: bool) -> None:
    """ScreenCamera.readings_at's last lines into ``out`` (M, 3): x, z (mm) and the angle (rad)
    folded into (−45°, 45°], the mirror image undone (x and the angle negated, folded again)."""
    for i in range(out.shape[0]):
        g = _fold(angle[i])
        if mirrored:
            out[i, 0] = -x[i]
            g = _fold(-g)
        else:
            out[i, 0] = x[i]
        out[i, 1] = z[i]
        out[i, 2] = g


@jit
def exposure_instants(t0: np.ndarray, exposure_s: float, samples: int) -> np.ndarray:
    """exposure.exposure_times: ``samples`` instants (F, S) of exposures from ``t0`` (F,), in
    np.linspace's arithmetic: i · ((t1 − t0) / (S − 1)) + t0, the last one t1."""
    out = np.empty((t0.shape[0], samples))
    for k in range(t0.shape[0]):
        t1 = t0[k] + exposure_s
        step = (t1 - t0[k]) / (samples - 1)
        for i in range(samples - 1):
            out[k, i] = float(i) * step + t0[k]
        out[k, samples - 1] = t1
    return out


@jit
def ringing_arguments(times: np.ndarray, t0: np.ndarray, end: float, start: float, duration: float,
                      omega: float, phase: float) -> tuple:
    """For exposure.frame_shakes and a ringing (Oscillation.twist, kind "ringing"): the frames
    it meets (``end >= t0``), the first and one past the last of them, and at their instants
    (row-major) the time since its start s, the exponent −max(s, 0) / duration and the sine's
    argument ω s + phase."""
    f, samples = times.shape
    meets = np.empty(f, dtype=np.bool_)
    first, last = -1, -1
    for k in range(f):
        meets[k] = end >= t0[k]
        if meets[k]:
            if first < 0:
                first = k
            last = k
    count = 0 if first < 0 else (last + 1 - first) * samples
    s, decay, angle = np.empty(count), np.empty(count), np.empty(count)
    m = 0
    for k in range(max(first, 0), last + 1):
        for i in range(samples):
            si = times[k, i] - start
            s[m] = si
            decay[m] = -(si if si >= 0.0 else 0.0) / duration  # -np.maximum(s, 0.0) / duration
            angle[m] = omega * si + phase  # 2 * np.pi * frequency * s + phase
            m += 1
    return meets, first, last + 1, s, decay, angle


@jit
def add_ringing(twist: np.ndarray, first: int, s: np.ndarray, envelope: np.ndarray, sine: np.ndarray,
                vector: np.ndarray) -> None:
    """twist[first:] += the ringing's twist at the instants of :func:`ringing_arguments`, in
    place: envelope (exp(decay) where s >= 0, else 0) × sine × the peak vector (6,)."""
    samples = twist.shape[1]
    for m in range(s.shape[0]):
        k, i = first + m // samples, m % samples
        wave = (envelope[m] if s[m] >= 0 else 0.0) * sine[m]
        for j in range(6):
            twist[k, i, j] += wave * vector[j]
