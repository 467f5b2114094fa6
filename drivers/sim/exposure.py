"""What the cameras' exposures see, for several frames at once: :class:`ExposureBatch`.

A frame exposes for ``exposure_s`` from its start: the beam is traced from the arm's true
laser pose at rest and, while a shake (:class:`~drivers.sim.disturbances.Vibration`) is
active, at :data:`EXPOSURE_SAMPLES` instants of the exposure; the frame reads the mean of the
shaken readings (the rest reading when nothing shakes) and their spread on the screen (the
smear). Between two moves nothing of this depends on which camera looks or on the random
streams, only on the frame's start, and frames follow each other at fixed intervals. So
the cell computes the frames of a whole step — the next :data:`FRAME_BATCH` start times — in
one trace, and each capture takes its frame from the batch (or starts a new batch when the
clock is not where the batch expected it: a timeout, an idle wait, another move).

Units: mm, rad, s; readings are each camera's unfolded (x, z, gamma), box frame.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from drivers.sim.cameras import ScreenCamera, average_readings
from drivers.sim.disturbances import NEGLIGIBLE_SHAKE, Vibration
from drivers.sim.laser import LaserTracer
from linecal_env.rotations import homogeneous, rotation_exp

EXPOSURE_SAMPLES = 16  # instants per exposure at which a shaken beam is traced
FRAME_BATCH = 8  # frames computed at once: one step of the default fusion (4 per camera)


def frame_starts(t0: float, count: int, exposure_s: float, transfer_s: float) -> list[float]:
    """Start times (s) of ``count`` back-to-back frames from ``t0``, as the clock adds them
    (exposure, then transfer: the same floating-point sums)."""
    starts, t = [], float(t0)
    for _ in range(count):
        starts.append(t)
        t = (t + exposure_s) + transfer_s
    return starts


@dataclass(frozen=True)
class ExposureBatch:
    """The frames starting at ``starts`` (F,), per camera c = 0, 1 (arrays (F, 2, ...)).

    ``mean`` reading and ``smear_mm`` of the exposure, ``visible`` (the beam reached the screen
    at every instant), ``truth`` (the rest reading, NaN where the rest beam is not seen),
    ``blocked_by`` (what stopped the beam, "" if nothing), ``path_mm`` (mean optical path),
    ``in_view`` (the mean inside the image) and ``readable`` (inside it by the analytic
    readings' edge margin); ``shake_peak`` (F,) the largest shake (mm or rad).
    """

    starts: list[float]
    mean: np.ndarray
    smear_mm: np.ndarray
    visible: np.ndarray
    truth: np.ndarray
    blocked_by: list[tuple[str, str]]
    path_mm: np.ndarray
    in_view: np.ndarray
    readable: np.ndarray
    shake_peak: np.ndarray

    def index(self, start: float) -> int | None:
        """The frame starting at ``start`` exactly, if the batch has it."""
        try:
            return self.starts.index(start)
        except ValueError:
            return None


def expose(
    starts: list[float],
    exposure_s: float,
    rest_pose: np.ndarray,
    vibration: Vibration,
    tracer: LaserTracer,
    cameras: Sequence[ScreenCamera],
    edge_margin_fraction: float,
) -> ExposureBatch:
    """The frames starting at ``starts`` with the laser at ``rest_pose`` (4, 4, base frame)."""
    f = len(starts)
    t0s = np.asarray(starts, dtype=float)
    t1s = t0s + exposure_s
    times = np.linspace(t0s, t1s, EXPOSURE_SAMPLES, axis=1)  # (F, 16), as np.linspace per frame
    # The shakes of the whole batch, then which of them each frame's exposure meets (the
    # conditions of Vibration.active, frame by frame; summed in its order).
    twist = np.zeros((f, EXPOSURE_SAMPLES, 6))
    shaken_at_all = np.zeros(f, bool)
    for shake in vibration.active(float(t0s[0]), float(t1s[-1])):
        meets = shake.end >= t0s
        if shake.kind != "ringing":
            meets &= shake.start <= t1s
        if meets.any():
            twist[meets] += shake.twist(times[meets].reshape(-1)).reshape(-1, EXPOSURE_SAMPLES, 6)
            shaken_at_all |= meets
    peaks = np.where(shaken_at_all, np.abs(twist).max(axis=(1, 2)), 0.0)
    shaken_frames = np.flatnonzero(shaken_at_all & (peaks >= NEGLIGIBLE_SHAKE))
    poses = rest_pose[None]
    if len(shaken_frames):
        tw = twist[shaken_frames].reshape(-1, 6)
        poses = np.concatenate([poses, rest_pose @ homogeneous(rotation_exp(tw[:, 3:]), tw[:, :3])])
    screens = tracer.trace(poses).screens
    shape = (f, 2)
    mean, truth = np.zeros(shape + (3,)), np.full(shape + (3,), np.nan)
    smear, path = np.zeros(shape), np.zeros(shape)
    visible, in_view, readable = np.zeros(shape, bool), np.zeros(shape, bool), np.zeros(shape, bool)
    blocked = [["", ""] for _ in range(f)]
    for c, (hits, camera) in enumerate(zip(screens, cameras)):
        readings = camera.readings(hits)
        if hits.visible[0]:
            truth[:, c] = readings[0]
        rest_blocked = str(hits.blocked_by[0])
        # Frames at rest read the rest reading; shaken frames their instants' mean.
        at_rest = np.ones(f, bool)
        at_rest[shaken_frames] = False
        mean[at_rest, c] = average_readings(readings[:1])
        visible[at_rest, c] = bool(hits.visible[0])
        path[at_rest, c] = hits.path_mm[0] if hits.visible[0] else 0.0
        for k in np.flatnonzero(at_rest):
            blocked[k][c] = rest_blocked
        if len(shaken_frames):
            rows = readings[1:].reshape(len(shaken_frames), EXPOSURE_SAMPLES, 3)
            seen = hits.visible[1:].reshape(len(shaken_frames), EXPOSURE_SAMPLES)
            all_seen = hits.visible[0] & seen.all(axis=1)
            means = average_readings(rows)
            spread = np.sqrt(0.5 * np.mean(np.sum((rows[..., :2] - means[:, None, :2]) ** 2, axis=-1), axis=-1))
            mean[shaken_frames, c] = means
            visible[shaken_frames, c] = all_seen
            smear[shaken_frames, c] = np.where(all_seen, spread, 0.0)
            with np.errstate(invalid="ignore"):
                paths = (hits.path_mm[0] + hits.path_mm[1:].reshape(len(shaken_frames), -1).sum(axis=1)) / (
                    EXPOSURE_SAMPLES + 1)
            path[shaken_frames, c] = np.where(all_seen, paths, 0.0)
            if not seen.all():
                names = hits.blocked_by[1:].reshape(len(shaken_frames), EXPOSURE_SAMPLES)
                for j, k in enumerate(shaken_frames):
                    blocked[k][c] = rest_blocked or next((str(b) for b in names[j] if b), "")
            elif rest_blocked:
                for k in shaken_frames:
                    blocked[k][c] = rest_blocked
        in_view[:, c] = visible[:, c] & camera.in_view(mean[:, c])
        readable[:, c] = visible[:, c] & camera.in_view(mean[:, c], edge_margin_fraction)
    return ExposureBatch(list(starts), mean, smear, visible, truth, [tuple(b) for b in blocked],  # type: ignore[misc]
                         path, in_view, readable, peaks)
