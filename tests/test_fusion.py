"""Kalman fusion of repeated frames: gating of shaken frames and honest covariance."""

from __future__ import annotations

import numpy as np
import pytest

from linecal_env.failures import Failure
from linecal_env.fusion import FusionConfig, FusionError, ReadingFuser

SIGMA = np.array([0.005, 0.005, np.radians(0.005)])


def frames(rng, truth, shaken=(), dropped=(), shake=0.2):
    """A take_frame() callable: Gaussian frames, some shaken by ``shake`` mm, some missing."""
    count = {"n": 0}

    def take():
        i = count["n"]
        count["n"] += 1
        if i in dropped:
            return None
        z = truth + rng.normal(0, SIGMA)
        if i in shaken:
            z = z + np.array([shake, -shake, 0.0])
        return z

    take.count = count
    return take


def test_fused_estimate_lies_within_its_covariance():
    rng = np.random.default_rng(0)
    fuser = ReadingFuser(FusionConfig(repeatability=tuple(SIGMA), max_frames=8))
    truth = np.array([1.0, -2.0, 0.01])
    d2 = []
    for _ in range(400):
        fused = fuser.fuse(frames(rng, truth))
        e = fused.mean - truth
        d2.append(e @ np.linalg.solve(fused.cov, e))
    # Mahalanobis² of a consistent 3-D Gaussian estimate averages 3.
    assert np.mean(d2) == pytest.approx(3.0, rel=0.15)
    assert fused.frames_used >= 3


def test_gate_rejects_shaken_frames_and_counts_them():
    rng = np.random.default_rng(1)
    fuser = ReadingFuser(FusionConfig(repeatability=tuple(SIGMA), max_frames=10))
    truth = np.zeros(3)
    fused = fuser.fuse(frames(rng, truth, shaken={0, 4, 5}))
    assert fused.frames_rejected == 3
    assert np.all(np.abs(fused.mean - truth) < 4 * fused.std)
    # Without the gate the shaken frames would have pulled the mean ~0.06 mm off.
    assert abs(fused.mean[0]) < 0.01


def test_stops_at_target_or_frame_limit():
    rng = np.random.default_rng(2)
    take = frames(rng, np.zeros(3))
    fused = ReadingFuser(FusionConfig(repeatability=tuple(SIGMA), target_std_ratio=0.5, max_frames=20)).fuse(take)
    assert fused.frames_used == 4  # σ/√4 = σ/2 reaches the target
    take = frames(rng, np.zeros(3))
    fused = ReadingFuser(FusionConfig(repeatability=tuple(SIGMA), target_std_ratio=0.1, max_frames=6)).fuse(take)
    assert take.count["n"] == 6


def test_no_cross_and_all_shaken_raise_with_reasons():
    rng = np.random.default_rng(3)
    fuser = ReadingFuser(FusionConfig(repeatability=tuple(SIGMA)))
    with pytest.raises(FusionError) as info:
        fuser.fuse(lambda: None)
    assert info.value.reason is Failure.NO_CROSS

    def wild():
        return rng.normal(0, 1.0, 3)  # 200 σ scatter: a shaking floor

    with pytest.raises(FusionError) as info:
        fuser.fuse(wild)
    assert info.value.reason is Failure.VIBRATION and info.value.frames_rejected > 0


def test_missing_frames_are_tolerated_up_to_a_limit():
    rng = np.random.default_rng(4)
    fused = ReadingFuser(FusionConfig(repeatability=tuple(SIGMA))).fuse(frames(rng, np.zeros(3), dropped={1, 3}))
    assert fused.frames_failed == 2 and fused.frames_used >= 3


def test_a_reading_most_of_whose_frames_the_gate_rejects_is_a_vibration_failure():
    """Two frames that agree by chance among ten shaken ones are no reading of the arm at rest."""
    rng = np.random.default_rng(5)
    shaken = set(range(2, 10))
    config = FusionConfig(repeatability=tuple(SIGMA), max_frames=10, target_std_ratio=0.1)
    fused = ReadingFuser(config).fuse(frames(rng, np.zeros(3), shaken=shaken))
    assert fused.frames_used == 2 and fused.rejection_rate == 0.8  # the default takes it (1: never fail)
    strict = FusionConfig(repeatability=tuple(SIGMA), max_frames=10, target_std_ratio=0.1, max_rejection=0.5)
    with pytest.raises(FusionError) as info:
        ReadingFuser(strict).fuse(frames(rng, np.zeros(3), shaken=shaken))
    assert info.value.reason is Failure.VIBRATION and info.value.frames_rejected == 8
    half = ReadingFuser(strict).fuse(frames(rng, np.zeros(3), shaken={2, 3, 4, 5, 6}))  # 5 of 10: not more than half
    assert half.rejection_rate == 0.5
    with pytest.raises(ValueError, match="max_rejection"):
        FusionConfig(max_rejection=0.0)
