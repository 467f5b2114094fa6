"""The simulator against what it did before the fast path (tests/data/sim_reference.npz).

The reference was recorded from main 25d323c (tests/sim_reference.py says how). With noise
and disturbances off, the same poses and actions must give the same readings to 1e-9 mm;
with them on and the same seeds, the same night to 1e-9 as well (the random streams are
drawn in the same order); and with other seeds the same distributions (two-sample
Kolmogorov–Smirnov tests) of the per-frame reading error, the backlash shift and the
readings under vibration bursts.
"""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import sim_reference as ref
from scipy.stats import ks_2samp

import linecal_env  # noqa: F401  (registers the ids)

DATA = np.load(Path(__file__).parent / "data" / "sim_reference.npz")
KS_P_MIN = 1e-3  # a two-sample KS test below this says the distributions differ


def recorded(prefix: str) -> dict[str, np.ndarray]:
    return {k[len(prefix):]: DATA[k] for k in DATA.files if k.startswith(prefix)}


def assert_same_rows(got: dict[str, np.ndarray], want: dict[str, np.ndarray]) -> None:
    for key in ("terminated", "truncated", "is_success", "failure", "moves", "images", "steps"):
        np.testing.assert_array_equal(got[key], want[key], err_msg=key)
    np.testing.assert_allclose(got["reading"], want["reading"], atol=1e-9, rtol=0, err_msg="readings (mm, rad)")
    np.testing.assert_allclose(got["joints"], want["joints"], atol=1e-9, rtol=0, err_msg="joints (rad)")
    np.testing.assert_allclose(got["sim_time"], want["sim_time"], atol=1e-9, rtol=0, err_msg="clock (s)")
    np.testing.assert_allclose(got["obs"], want["obs"], atol=1e-5, rtol=1e-6, err_msg="observations (float32)")
    np.testing.assert_allclose(got["reward"], want["reward"], atol=1e-6, rtol=0, err_msg="rewards")


@pytest.mark.parametrize("prefix", ["quiet_env_", "noisy_env_"])
def test_env_replays_the_recorded_episodes(prefix):
    quiet = prefix.startswith("quiet")
    kwargs = {"cell_overrides": ref.QUIET, "fusion": ref.QUIET_FUSION} if quiet else {}
    env = gym.make("LineCal-Sim-v0", **ref.ENV_KWARGS, **kwargs)
    try:
        want = recorded(prefix)
        got = ref.replay(env, want, seed=int(DATA["seeds"][0 if quiet else 1]))
    finally:
        env.close()
    assert got["is_success"].sum() >= 5 and (got["failure"] != "").any()  # the script covers both
    assert_same_rows(got, want)


def test_frames_around_the_nominal_pose_read_as_recorded():
    want = recorded("quiet_frame_")
    got = ref.frames_around_nominal(5)
    np.testing.assert_array_equal(got["visible"], want["visible"])
    np.testing.assert_array_equal(got["in_view"], want["in_view"])
    assert 0.2 < want["visible"].mean() < 0.8  # beams on and off the screens
    np.testing.assert_allclose(got["reading"], want["reading"], atol=1e-9, rtol=0)
    np.testing.assert_allclose(got["truth"], want["truth"], atol=1e-9, rtol=0)
    np.testing.assert_allclose(got["time"], want["time"], atol=1e-9, rtol=0)


@pytest.fixture(scope="module")
def samples_same_seed():
    return ref.disturbance_samples(6)


@pytest.fixture(scope="module")
def samples_other_seed():
    return ref.disturbance_samples(61)


def test_disturbances_with_the_recorded_seed_are_the_recorded_ones(samples_same_seed):
    for key in ("stat_frame_error", "stat_backlash_low", "stat_backlash_high", "stat_burst"):
        np.testing.assert_allclose(samples_same_seed[key], DATA[key], atol=1e-9, rtol=0, err_msg=key)


def _ks(a: np.ndarray, b: np.ndarray, what: str) -> None:
    # Rounded to 1e-12 (mm, rad): a smear of 1e-17 mm where the other code has 0.0 is rounding,
    # not a different distribution (KS tests see every tie).
    a, b = np.round(a[np.isfinite(a)], 12), np.round(b[np.isfinite(b)], 12)
    assert len(a) > 50 and len(b) > 50, what
    p = ks_2samp(a, b).pvalue
    assert p > KS_P_MIN, f"{what}: KS p = {p:.2g}, the distributions differ"


def test_disturbances_keep_their_distributions(samples_other_seed):
    got, want = samples_other_seed, DATA
    for camera in (1, 2):
        g, w = got["stat_frame_error"], want["stat_frame_error"]
        for k, name in enumerate(("x", "z", "gamma"), start=1):
            _ks(g[g[:, 0] == camera, k], w[w[:, 0] == camera, k], f"camera {camera} {name} error per frame")
    shift_got = got["stat_backlash_low"] - got["stat_backlash_high"]
    shift_want = want["stat_backlash_low"] - want["stat_backlash_high"]
    assert np.abs(shift_want[:, 0]).mean() > 0.05  # the backlash shift is there (mm)
    for k, name in enumerate(("x1", "z1", "x2", "z2", "gamma")):
        _ks(shift_got[:, k], shift_want[:, k], f"backlash shift {name}")
    g, w = got["stat_burst"], want["stat_burst"]
    assert (w[:, 1] > 1e-3).mean() > 0.2  # bursts shook a good part of the frames
    for k, name in ((1, "shake peak"), (2, "smear"), (3, "x error"), (4, "z error")):
        _ks(g[:, k], w[:, k], f"under bursts: {name}")
