"""Kalman fusion of repeated cross readings of one camera at one pose (filterpy).

The robot stands still while a camera takes frames, so the state is static: the true reading
(x mm, z mm, gamma rad) of that camera. Each frame is a measurement with the camera's
repeatability as noise R. Before ``update`` every frame's innovation is gated with a
chi-square test on yᵀ S⁻¹ y, so frames shaken by floor vibration (thesis 6.3: whole data
sets were lost to vibration during the nominal image) are rejected and counted instead of
averaged in. Frames are taken until the fused standard deviation is below a target or a
frame limit is reached.

The filter starts from the component-wise median of the first ``min_frames`` frames, so a
single shaken frame at the start cannot capture it. When the gate rejects more than
``max_rejection`` of the frames, the floor is shaking: the few frames that passed agree with
each other by chance, not with the robot at rest, so the fusion fails (``vibration``) rather
than report them.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from filterpy.kalman import KalmanFilter
from scipy.stats import chi2

from linecal_env.failures import Failure

DIM = 3  # x, z, gamma


@dataclass(frozen=True)
class FusionConfig:
    """Frames, gate and target of the fusion; noise in mm, mm, rad (1 sigma per frame)."""

    repeatability: tuple[float, float, float] = (0.005, 0.005, np.radians(0.005))
    min_frames: int = 3
    max_frames: int = 12
    gate_probability: float = 0.999
    target_std_ratio: float = 0.5  # stop when every fused std ≤ ratio × per-frame sigma
    max_failed_reads: int = 3
    max_rejection: float = 1.0  # share of gated frames rejected beyond which the reading fails (1: never)

    def __post_init__(self) -> None:
        if not 1 <= self.min_frames <= self.max_frames:
            raise ValueError("fusion needs 1 <= min_frames <= max_frames")
        if not 0.0 < self.max_rejection <= 1.0:
            raise ValueError("max_rejection must lie in (0, 1]")
        if not 0.5 < self.gate_probability < 1.0:
            raise ValueError("gate_probability must lie in (0.5, 1)")
        if min(self.repeatability) <= 0:
            raise ValueError("repeatability sigmas must be positive")

    @property
    def gate(self) -> float:
        """Chi-square threshold on the squared Mahalanobis innovation (3 dof)."""
        return float(chi2.ppf(self.gate_probability, DIM))


@dataclass
class FusedReading:
    """The fused reading of one camera (x mm, z mm, gamma rad) and how it came about."""

    mean: np.ndarray
    cov: np.ndarray
    frames_used: int
    frames_rejected: int
    frames_failed: int
    innovations: list[float] = field(default_factory=list)  # Mahalanobis² of every gated frame

    @property
    def std(self) -> np.ndarray:
        return np.sqrt(np.diag(self.cov))

    @property
    def rejection_rate(self) -> float:
        total = self.frames_used + self.frames_rejected
        return self.frames_rejected / total if total else 0.0


class FusionError(RuntimeError):
    """Too few usable frames: the laser was not seen (``reason`` :attr:`Failure.NO_CROSS`)
    or vibration spoiled every frame (:attr:`Failure.VIBRATION`)."""

    def __init__(self, message: str, reason: Failure, frames_rejected: int = 0, frames_failed: int = 0):
        super().__init__(message)
        self.reason = reason
        self.frames_rejected = frames_rejected
        self.frames_failed = frames_failed


class ReadingFuser:
    """Fuses frames from a ``take_frame()`` callable returning a reading (3,) or None."""

    def __init__(self, config: FusionConfig | None = None):
        self.config = config or FusionConfig()
        self._R = np.diag(np.square(self.config.repeatability))
        self._gate = self.config.gate  # once: the chi-square quantile costs more than a frame's update

    def fuse(self, take_frame: Callable[[], np.ndarray | None]) -> FusedReading:
        cfg = self.config
        failed = 0
        first: list[np.ndarray] = []
        while len(first) < cfg.min_frames:
            reading = take_frame()
            if reading is None:
                failed += 1
                if failed > cfg.max_failed_reads:
                    raise FusionError(
                        f"no cross in {failed} frames", Failure.NO_CROSS, frames_failed=failed
                    )
                continue
            first.append(np.asarray(reading, dtype=float))
        # Robust start: gate the first frames against their median (whose own variance is
        # about π/2 · σ²/n), then fuse the ones that pass from an uninformative prior.
        start = np.median(first, axis=0)
        kf = KalmanFilter(dim_x=DIM, dim_z=DIM)
        kf.F, kf.H, kf.Q, kf.R = np.eye(DIM), np.eye(DIM), np.zeros((DIM, DIM)), self._R.copy()
        kf.x = start.reshape(DIM, 1)
        kf.P = self._R * 1e6
        S_start = self._R * (1.0 + 0.5 * np.pi / len(first))
        used = rejected = 0
        innovations: list[float] = []
        target = np.square(cfg.target_std_ratio * np.asarray(cfg.repeatability))
        frames_seen = len(first)
        for z in first:
            y = z - start
            d2 = float(y @ np.linalg.solve(S_start, y))
            innovations.append(d2)
            if d2 > self._gate:
                rejected += 1
            else:
                kf.update(z.reshape(DIM, 1))
                used += 1
        while True:
            converged = used >= cfg.min_frames and np.all(np.diag(kf.P) <= target)
            if converged or frames_seen >= cfg.max_frames:
                break
            reading = take_frame()
            frames_seen += 1
            if reading is None:
                failed += 1
                if failed > cfg.max_failed_reads:
                    break
                continue
            z = np.asarray(reading, dtype=float).reshape(DIM, 1)
            y = z - kf.x
            d2 = float((y.T @ np.linalg.solve(kf.P + kf.R, y))[0, 0])
            innovations.append(d2)
            if d2 > self._gate:
                rejected += 1
            else:
                kf.update(z)
                used += 1
        if used < max(1, cfg.min_frames // 2 + 1) or rejected > cfg.max_rejection * (used + rejected):
            raise FusionError(
                f"only {used} of {used + rejected} frames passed the vibration gate",
                Failure.VIBRATION,
                frames_rejected=rejected,
                frames_failed=failed,
            )
        return FusedReading(
            mean=kf.x.reshape(DIM).copy(),
            cov=kf.P.copy(),
            frames_used=used,
            frames_rejected=rejected,
            frames_failed=failed,
            innovations=innovations,
        )
