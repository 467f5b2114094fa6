"""What each camera sees of the beam: screen readings (mm, rad) and image positions (px, deg).

A :class:`ScreenCamera` turns :class:`~drivers.sim.laser.ScreenHits` (box frame) into

- *displayed* image coordinates: ``u`` = column to the right, ``v`` = row down (px, origin at
  the centre of the top-left pixel, screen centre at the image centre) and the cross angle
  counter-clockwise as displayed (deg, (−45, 45]), worked out from the physical placement of
  the camera, so camera 2's mirror image comes out of the geometry; and
- *readings* in the unfolded box frame (:mod:`linecal_env.optics.box_geometry`): screen
  x, z (mm) and the cross angle gamma (rad), the same for both cameras — what a detector
  reports after undoing camera 2's mirror.

The cross angle is that of the laser-Z arm: the line where the Z fan plane (beam and laser
Z axis) cuts the screen.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from drivers.sim.box_layout import CameraPlacement
from drivers.sim.laser import ScreenHits
from linecal_env.optics.box_geometry import fold_cross_angle
from linecal_env.vision.camera_model import CameraCalibration


def average_readings(readings: np.ndarray) -> np.ndarray:
    """Mean (..., 3) of readings (..., K, 3) over an exposure: x and z plainly, the cross angle
    on the quarter-turn circle (a cross at +44.9° and one at −44.9° average to 45°, not 0°)."""
    r = np.asarray(readings, dtype=float)
    n = r.shape[-2]
    four = 4.0 * r[..., 2]
    total = np.add.reduce  # np.mean is this sum over n, without its Python overhead
    gamma = 0.25 * np.arctan2(total(np.sin(four), axis=-1) / n, total(np.cos(four), axis=-1) / n)
    return np.stack([total(r[..., 0], axis=-1) / n, total(r[..., 1], axis=-1) / n, fold_cross_angle(gamma)], axis=-1)


@dataclass(frozen=True)
class ScreenCamera:
    """Camera ``index`` (1 or 2) of ``width`` x ``height`` px at ``mm_per_px`` on its screen."""

    index: int
    placement: CameraPlacement
    width: int
    height: int
    mm_per_px: float

    @property
    def mirrored(self) -> bool:
        return self.placement.mirrored

    @cached_property
    def axes(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, bool]:
        """The screen's centre and normal, the image's right and up directions (box frame) and
        whether the image is mirrored, once (the placement's properties compute them per call)."""
        p = self.placement
        return p.screen.centre, p.screen.normal, p.image_right, p.up, p.mirrored

    @property
    def centre_px(self) -> tuple[float, float]:
        """Image position (u, v) of the screen centre: the image centre."""
        return (self.width - 1) / 2.0, (self.height - 1) / 2.0

    @property
    def half_field_mm(self) -> tuple[float, float]:
        """Half the screen area the image covers (x, z), mm."""
        return 0.5 * self.width * self.mm_per_px, 0.5 * self.height * self.mm_per_px

    def displayed_at(self, point: np.ndarray, direction: np.ndarray, arm_z: np.ndarray) -> np.ndarray:
        """(N, 3): screen position to the right and up as displayed (mm) and angle (rad) of
        beams meeting the screen at ``point`` along ``direction`` with the laser Z axis
        ``arm_z`` (N, 3 each, box frame)."""
        screen = self.placement.screen
        right, up = self.placement.image_right, self.placement.up
        offset = point - screen.centre
        # The Z arm on the screen: the arm axis moved along the beam into the screen plane.
        arm = arm_z - ((arm_z @ screen.normal) / (direction @ screen.normal))[:, None] * direction
        out = np.empty((len(point), 3))
        out[:, 0], out[:, 1] = offset @ right, offset @ up
        out[:, 2] = fold_cross_angle(np.arctan2(-(arm @ right), arm @ up))
        return out

    def displayed(self, hits: ScreenHits) -> np.ndarray:
        """(N, 3): :meth:`displayed_at` of the hits; NaN where unseen."""
        out = self.displayed_at(hits.point, hits.direction, hits.arm_z)
        out[~hits.visible] = np.nan
        return out

    def readings_at(self, point: np.ndarray, direction: np.ndarray, arm_z: np.ndarray) -> np.ndarray:
        """(N, 3) unfolded readings x (mm), z (mm), gamma (rad) of beams (see :meth:`displayed_at`)."""
        out = self.displayed_at(point, direction, arm_z)
        if self.mirrored:  # undo the mirror image
            out[:, 0], out[:, 2] = -out[:, 0], fold_cross_angle(-out[:, 2])
        return out

    def readings(self, hits: ScreenHits) -> np.ndarray:
        """(N, 3) unfolded readings x (mm), z (mm), gamma (rad); NaN where unseen."""
        out = self.readings_at(hits.point, hits.direction, hits.arm_z)
        out[~hits.visible] = np.nan
        return out

    def calibration(self) -> CameraCalibration:
        """The pixel ↔ screen-mm model a detector needs for this camera (scale, centre, mirror)."""
        cu, cv = self.centre_px
        return CameraCalibration(self.mm_per_px, cu, cv, self.mirrored)

    def to_pixels(self, readings: np.ndarray) -> np.ndarray:
        """Unfolded readings (N, 3) (mm, mm, rad) → displayed (u px, v px, angle deg) (N, 3)."""
        r = np.atleast_2d(np.asarray(readings, dtype=float))
        u, v, angle = self.calibration().to_pixels(r[:, 0], r[:, 1], np.degrees(r[:, 2]))
        return np.column_stack([u, v, angle])

    def in_view(self, readings: np.ndarray, margin_fraction: float = 0.0) -> np.ndarray:
        """(N,) True where the cross centre lies inside the image, ``margin_fraction`` of its size in."""
        r = np.atleast_2d(np.asarray(readings, dtype=float))
        hx, hz = self.half_field_mm
        with np.errstate(invalid="ignore"):
            return ((np.abs(r[:, 0]) <= hx * (1 - 2 * margin_fraction))
                    & (np.abs(r[:, 1]) <= hz * (1 - 2 * margin_fraction)))
