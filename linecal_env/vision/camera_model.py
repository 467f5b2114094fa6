"""Pixels to millimetres on a camera's screen, and back (a scale, a centre, a mirror; or a homography).

Screen frame (thesis Eq. 4.9; docs/DESIGN.md, "Conventions": x and z across the screen, y along
the nominal laser line): x to the right of the displayed, un-mirrored image, z up, both in mm
across the screen; y (not used here) along the nominal laser line.
Camera 2 sees the cross through the beam splitter's reflection, so its image is mirrored
left-right: x and the cross angle change sign. gamma is the cross angle on the screen in
degrees (counter-clockwise, as seen un-mirrored), wrapped to (-45, 45].

Pixel frame: u = column, v = row (px, origin at the centre of the top-left pixel).

A calibration is either the linear model (``mm_per_px``, centre, mirror) of a camera that
looks square-on at its screen, or a plane-to-plane **homography** ``H`` (3x3) from pixels to
unfolded screen mm, ``[x, z, 1]ᵀ ~ H [u, v, 1]ᵀ``, fitted to images of a printed
chessboard laid on the screen (``linecal cameras calibrate``); it also covers a camera that
is tilted or rotated against its screen. Camera 2's homography contains the mirror
(negative determinant of its 2x2 part). With a homography, ``mm_per_px`` is the local scale
at the screen origin and ``(u0, v0)`` the origin's image position (both derived).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from linecal_env.vision.results import CrossDetection

ArrayOrFloat = float | np.ndarray


def _wrap_deg(angle: ArrayOrFloat) -> ArrayOrFloat:
    """Wrap cross angles (deg) into (-45, 45], scalars or arrays."""
    wrapped = -((-np.asarray(angle, float) + 45.0) % 90.0 - 45.0)
    wrapped = np.where(wrapped == -45.0, 45.0, wrapped)
    return float(wrapped) if np.ndim(wrapped) == 0 else wrapped


@dataclass(frozen=True)
class ScreenCross:
    """A cross detection in screen coordinates (mm, deg) with 1-sigma uncertainties."""

    x_mm: float
    z_mm: float
    gamma_deg: float
    sigma_x_mm: float
    sigma_z_mm: float
    sigma_gamma_deg: float


def _apply_homography(H: np.ndarray, a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``H`` (3, 3) applied to the points (a, b) (same-shape arrays)."""
    w = H[2, 0] * a + H[2, 1] * b + H[2, 2]
    return (H[0, 0] * a + H[0, 1] * b + H[0, 2]) / w, (H[1, 0] * a + H[1, 1] * b + H[1, 2]) / w


def _homography_jacobian(H: np.ndarray, a: float, b: float) -> np.ndarray:
    """d(output)/d(input) (2, 2) of ``H`` at the point (a, b)."""
    w = H[2, 0] * a + H[2, 1] * b + H[2, 2]
    x, z = _apply_homography(H, np.asarray(a, float), np.asarray(b, float))
    return np.array([[H[0, 0] - x * H[2, 0], H[0, 1] - x * H[2, 1]],
                     [H[1, 0] - z * H[2, 0], H[1, 1] - z * H[2, 1]]]) / w


def _map_cross_angle(H: np.ndarray, a: float, b: float, angle_deg: float, to_image: bool) -> float:
    """A cross angle carried through ``H`` at (a, b): both arms mapped by the local Jacobian,
    their directions averaged on the quarter-turn circle (a sheared cross is no longer square).

    Image directions at a displayed angle phi are (cos phi, -sin phi) (v points down); screen
    directions at gamma are (cos gamma, sin gamma) (z points up)."""
    J = _homography_jacobian(H, a, b)
    fours = []
    for arm in (0.0, 90.0):
        phi = math.radians(angle_deg + arm)
        d = np.array([math.cos(phi), -math.sin(phi)]) if not to_image else np.array([math.cos(phi), math.sin(phi)])
        m = J @ d
        out = math.atan2(m[1], m[0]) if not to_image else math.atan2(-m[1], m[0])
        fours.append(4.0 * (out - math.radians(arm)))
    mean = 0.25 * math.atan2(sum(math.sin(f) for f in fours), sum(math.cos(f) for f in fours))
    return float(_wrap_deg(math.degrees(mean)))


@dataclass(frozen=True)
class CameraCalibration:
    """Pixel -> screen map of one camera.

    Linear (``homography`` None): ``x = +-(u - u0) s``, ``z = -(v - v0) s`` with ``s`` =
    ``mm_per_px``. Homography: ``[x, z, 1] ~ H [u, v, 1]`` (unfolded screen mm); build it with
    :meth:`from_homography`, which derives ``mm_per_px``, ``u0``, ``v0`` and ``mirror``.
    ``residual_mm`` / ``residual_px``: RMS fit residual of the calibration (None: unknown).
    """

    mm_per_px: float  # screen mm per image pixel (square pixels; local scale at the origin)
    u0: float  # px: the screen origin (nominal laser line) in the image
    v0: float
    mirror: bool = False  # camera 2: the image is mirrored left-right
    homography: tuple[tuple[float, float, float], ...] | None = None  # pixel -> screen mm, 3x3 rows
    residual_mm: float | None = None
    residual_px: float | None = None

    def __post_init__(self) -> None:
        if not (self.mm_per_px > 0 and math.isfinite(self.mm_per_px)):
            raise ValueError(f"mm_per_px must be a positive number, got {self.mm_per_px}")
        if self.homography is not None:
            H = np.asarray(self.homography, dtype=float)
            if H.shape != (3, 3) or not np.all(np.isfinite(H)):
                raise ValueError(f"homography must be 3x3 finite numbers, got shape {H.shape}")
            if abs(np.linalg.det(H[:2, :2])) < 1e-15 or abs(np.linalg.det(H)) < 1e-15:
                raise ValueError("homography is singular")

    @classmethod
    def from_homography(cls, H: np.ndarray, residual_mm: float | None = None,
                        residual_px: float | None = None) -> CameraCalibration:
        """A calibration from ``H`` (3, 3), pixel -> unfolded screen mm (normalised to H[2,2] = 1)."""
        H = np.asarray(H, dtype=float)
        if H.shape != (3, 3) or not np.all(np.isfinite(H)):
            raise ValueError(f"homography must be 3x3 finite numbers, got shape {H.shape}")
        if abs(H[2, 2]) < 1e-15 or abs(np.linalg.det(H)) < 1e-15:
            raise ValueError("homography is singular")
        H = H / H[2, 2]
        u0, v0 = _apply_homography(np.linalg.inv(H), np.asarray(0.0), np.asarray(0.0))
        J = _homography_jacobian(H, float(u0), float(v0))
        det = float(np.linalg.det(J))
        return cls(math.sqrt(abs(det)), float(u0), float(v0), det > 0,
                   tuple((float(r[0]), float(r[1]), float(r[2])) for r in H), residual_mm, residual_px)

    @classmethod
    def from_mapping(cls, config: Mapping) -> CameraCalibration:
        """From a config mapping: ``homography: [[..], [..], [..]]`` (optional ``residual_mm``,
        ``residual_px``), or ``mm_per_px``, ``centre_px: [u0, v0]``, optional ``mirror``."""
        if "homography" in config:
            try:
                H = np.array(config["homography"], dtype=float)
            except (TypeError, ValueError) as error:
                raise ValueError(f"homography must be 3 rows of 3 numbers ({error})") from None
            res = {k: (None if config.get(k) is None else float(config[k])) for k in ("residual_mm", "residual_px")}
            return cls.from_homography(H, **res)
        try:
            u0, v0 = (float(c) for c in config["centre_px"])
            return cls(float(config["mm_per_px"]), u0, v0, bool(config.get("mirror", False)))
        except (KeyError, TypeError, ValueError) as error:
            raise ValueError(f"camera config needs mm_per_px and centre_px: [u0, v0] ({error})") from None

    def matrix(self) -> np.ndarray:
        """The pixel -> unfolded screen-mm homography (3, 3), also for a linear calibration."""
        if self.homography is not None:
            return np.array(self.homography, dtype=float)
        s, sx = self.mm_per_px, self._x_sign
        return np.array([[sx * s, 0.0, -sx * s * self.u0], [0.0, -s, s * self.v0], [0.0, 0.0, 1.0]])

    @property
    def _x_sign(self) -> float:
        return -1.0 if self.mirror else 1.0

    def to_screen_mm(self, u: ArrayOrFloat, v: ArrayOrFloat,
                     angle_deg: ArrayOrFloat) -> tuple[ArrayOrFloat, ArrayOrFloat, ArrayOrFloat]:
        """Image (u, v px, angle deg) -> screen (x mm, z mm, gamma deg)."""
        if self.homography is not None:
            return self._through(self.matrix(), u, v, angle_deg, to_image=False)
        x = self._x_sign * (np.asarray(u, float) - self.u0) * self.mm_per_px
        z = -(np.asarray(v, float) - self.v0) * self.mm_per_px
        gamma = _wrap_deg(self._x_sign * np.asarray(angle_deg, float))
        if np.ndim(x) == 0:
            return float(x), float(z), float(gamma)
        return x, z, gamma

    def to_pixels(self, x_mm: ArrayOrFloat, z_mm: ArrayOrFloat,
                  gamma_deg: ArrayOrFloat) -> tuple[ArrayOrFloat, ArrayOrFloat, ArrayOrFloat]:
        """Screen (x mm, z mm, gamma deg) -> image (u, v px, angle deg); inverse of to_screen_mm."""
        if self.homography is not None:
            return self._through(np.linalg.inv(self.matrix()), x_mm, z_mm, gamma_deg, to_image=True)
        u = self.u0 + self._x_sign * np.asarray(x_mm, float) / self.mm_per_px
        v = self.v0 - np.asarray(z_mm, float) / self.mm_per_px
        angle = _wrap_deg(self._x_sign * np.asarray(gamma_deg, float))
        if np.ndim(u) == 0:
            return float(u), float(v), float(angle)
        return u, v, angle

    @staticmethod
    def _through(H: np.ndarray, a: ArrayOrFloat, b: ArrayOrFloat, angle: ArrayOrFloat,
                 to_image: bool) -> tuple[ArrayOrFloat, ArrayOrFloat, ArrayOrFloat]:
        a_arr, b_arr = np.broadcast_arrays(np.asarray(a, float), np.asarray(b, float))
        ang = np.broadcast_to(np.asarray(angle, float), a_arr.shape)
        p, q = _apply_homography(H, a_arr, b_arr)
        out = np.array([_map_cross_angle(H, float(x), float(y), float(g), to_image)
                        for x, y, g in zip(a_arr.ravel(), b_arr.ravel(), ang.ravel())]).reshape(a_arr.shape)
        if np.ndim(p) == 0:
            return float(p), float(q), float(out)
        return p, q, out

    def local_mm_per_px(self, u: float, v: float) -> float:
        """Screen mm per pixel at the image point (u, v) (sqrt of the local area scale)."""
        if self.homography is None:
            return self.mm_per_px
        return math.sqrt(abs(float(np.linalg.det(_homography_jacobian(self.matrix(), u, v)))))

    def screen_cross(self, detection: CrossDetection) -> ScreenCross:
        """A detection in screen coordinates, its sigmas scaled to mm."""
        x, z, gamma = self.to_screen_mm(detection.u, detection.v, detection.angle_deg)
        s = self.local_mm_per_px(detection.u, detection.v)
        return ScreenCross(float(x), float(z), float(gamma),
                           detection.sigma_u * s, detection.sigma_v * s, detection.sigma_angle_deg)
