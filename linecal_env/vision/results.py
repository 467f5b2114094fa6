"""What the detector returns: the cross pose in pixels, its uncertainty and quality figures.

Frames: u = column, v = row (px, origin at the centre of the top-left pixel); angles in
degrees, counter-clockwise from an upright "+" as displayed, wrapped to (-45, 45].
"""

from __future__ import annotations

from dataclasses import asdict, dataclass


@dataclass(frozen=True)
class LineFit:
    """A straight-line fit to one direction of the cross (both of its arms together).

    The near-horizontal line is ``v = offset_px + slope * (u - ref_px)``; the near-vertical
    one is ``u = offset_px + slope * (v - ref_px)``: the coordinate that was *sampled*
    (column or row) is exact, the other is the measured centroid.
    """

    direction: str  # "horizontal" (sampled per column) or "vertical" (sampled per row)
    offset_px: float
    slope: float
    ref_px: float
    angle_deg: float  # this line's rotation, same convention as the cross angle
    sigma_offset_px: float
    sigma_angle_deg: float
    residual_rms_px: float  # rms of the centroids about the line (samples kept)
    samples_used: int
    samples_rejected: int  # outliers: dust, speckle, partial shadows
    arm_samples: tuple[int, int]  # used per arm: (right, left) or (up, down)
    arm_width_px: float  # median FWHM of the line, perpendicular to it
    correlation_samples: float  # residual correlation length used to inflate the sigmas


@dataclass(frozen=True)
class CrossDetection:
    """Centre and angle of the laser cross in one image, with uncertainty and quality."""

    u: float  # px
    v: float  # px
    angle_deg: float
    sigma_u: float  # px, 1-sigma, from the fit residuals
    sigma_v: float
    sigma_angle_deg: float
    method: str
    horizontal: LineFit
    vertical: LineFit
    skew_deg: float  # horizontal line's rotation minus the vertical line's (non-orthogonality)
    # Of the arm cross-sections in the fits, the share whose core is clipped at full scale
    # (measured from their flanks; the sigmas come from the same fits, so they include it).
    saturated_fraction: float
    pixels_used: int  # pixels that entered the centroids
    peak_snr: float  # median arm peak over the background noise of one pixel
    background: float  # DN (or image units)
    noise_sigma: float  # DN per pixel

    @property
    def saturated(self) -> bool:
        """Some of the cross-sections used were clipped at full scale (the exposure is long)."""
        return self.saturated_fraction > 0.0

    @property
    def samples_used(self) -> int:
        """Centroid samples (columns plus rows) that entered the two line fits."""
        return self.horizontal.samples_used + self.vertical.samples_used

    def to_dict(self) -> dict:
        """Plain JSON-ready dictionary of every field."""
        data = asdict(self)
        data["samples_used"] = self.samples_used
        data["saturated"] = self.saturated
        return data
