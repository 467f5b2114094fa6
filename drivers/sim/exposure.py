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
_STEPS = np.arange(EXPOSURE_SAMPLES, dtype=float)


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
    # (F, 16): np.linspace(t0, t1, 16) of every frame, in its arithmetic (the same floats).
    times = _STEPS * ((t1s - t0s) / (EXPOSURE_SAMPLES - 1))[:, None] + t0s[:, None]
    times[:, -1] = t1s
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
    # Row k of `samples` lists the traced poses frame k read: 16 shaken instants, or the rest
    # pose 16 times (a frame at rest then gets the rest reading and no smear, set below
    # exactly: a sum of 16 equal numbers need not be 16 times the number).
    samples = np.zeros((f, EXPOSURE_SAMPLES), dtype=np.intp)
    samples[shaken_frames] = 1 + np.arange(len(shaken_frames) * EXPOSURE_SAMPLES).reshape(-1, EXPOSURE_SAMPLES)
    # Both cameras at once: axis 0 is the camera.
    readings = np.stack([camera.readings(hits) for hits, camera in zip(screens, cameras)])  # (2, M, 3)
    visible = np.stack([hits.visible for hits in screens])  # (2, M)
    rows = readings[:, samples]  # (2, F, 16, 3)
    seen = visible[:, :1] & visible[:, samples].all(axis=-1)  # (2, F)
    mean = average_readings(rows)  # (2, F, 3)
    d = rows[..., :2] - mean[..., None, :2]
    smear = np.where(seen, np.sqrt(0.5 * np.add.reduce(np.add.reduce(d * d, axis=-1), axis=-1) / EXPOSURE_SAMPLES),
                     0.0)
    optical = np.stack([hits.path_mm for hits in screens])
    path = np.where(seen, (optical[:, :1] + np.add.reduce(optical[:, samples], axis=-1)) / (EXPOSURE_SAMPLES + 1), 0.0)
    if len(shaken_frames) < f:
        at_rest = np.ones(f, bool)
        at_rest[shaken_frames] = False
        mean[:, at_rest] = average_readings(readings[:, :1])[:, None]
        smear[:, at_rest] = 0.0
        path[:, at_rest] = np.where(seen[:, at_rest], optical[:, :1], 0.0)
    half = np.array([camera.half_field_mm for camera in cameras])[:, None, :]  # (2, 1, 2)
    centre = np.abs(mean[..., :2])
    with np.errstate(invalid="ignore"):
        in_view = seen & np.all(centre <= half, axis=-1)
        readable = seen & np.all(centre <= half * (1.0 - 2.0 * edge_margin_fraction), axis=-1)
    blocked = []
    for hits in screens:
        if hits.visible.all():
            blocked.append([""] * f)
        else:  # what stopped the beam: at rest, else at the first instant it was stopped
            names = hits.blocked_by
            blocked.append([str(names[0]) or next((str(b) for b in names[row] if b), "") for row in samples])
    return ExposureBatch(list(starts), _by_frame(mean), _by_frame(smear), _by_frame(seen),
                         _by_frame(np.broadcast_to(readings[:, :1], (2, f, 3))), list(zip(*blocked)),
                         _by_frame(path), _by_frame(in_view), _by_frame(readable), peaks)


def _by_frame(per_camera: np.ndarray) -> np.ndarray:
    """(2, F, ...) → (F, 2, ...): the batch's layout, frame first."""
    return np.swapaxes(per_camera, 0, 1)
