"""The detector's compiled kernels (numba, linecal_env/vision/_kernels.py) against its numpy code.

The numpy code is the reference. Kernels that reproduce numpy's float32 arithmetic and order
statistics (strips, edge means, windowed centroids, thresholded weights, running medians,
sample selections) must give its numbers bit for bit; the float64 line fits agree to rounding.
A whole detection must agree to 1e-9 px / deg, with the same refusals and sample counts.
"""

from __future__ import annotations

import dataclasses
import importlib.util
import math

import numpy as np
import pytest

from linecal_env.kinematics import jit as kinematics_jit
from linecal_env.optics.cross_image import CrossImageSpec, render_cross
from linecal_env.vision import DetectionError, DetectSettings, detect_cross, line_fit, profiles, robust_method
from linecal_env.vision.compiled import kernels

pytestmark = pytest.mark.skipif(importlib.util.find_spec("numba") is None, reason="numba is not installed")

SMALL = CrossImageSpec(width=400, height=300, arm_half_length_px=120.0, arm_end_softness_px=8.0,
                       line_sigma_px=2.0, line_sigma_end_px=2.5)
MEDIUM = CrossImageSpec(width=1024, height=768, arm_half_length_px=340.0, arm_end_softness_px=11.0)


@pytest.fixture(autouse=True)
def _compiled_on():
    """Each test starts on the compiled path and leaves the process on the path it was on."""
    before = kinematics_jit.available()
    if not kinematics_jit.enable(True) or kernels() is None:
        kinematics_jit.enable(before)
        pytest.skip("the compiled path is switched off")
    yield
    kinematics_jit.enable(before)


def both(fn, *args, **kwargs):
    """``fn(*args, **kwargs)`` on the numpy path, then on the compiled one."""
    kinematics_jit.enable(False)
    try:
        reference = fn(*args, **kwargs)
    finally:
        kinematics_jit.enable(True)
    return reference, fn(*args, **kwargs)


def same_bits(a: np.ndarray, b: np.ndarray) -> bool:
    a, b = np.asarray(a), np.asarray(b)
    return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()


def same_numbers(a: np.ndarray, b: np.ndarray) -> bool:
    """Equal values of one dtype: a median of values that include 0.0 and -0.0 may be either."""
    a, b = np.asarray(a), np.asarray(b)
    return a.dtype == b.dtype and a.shape == b.shape and np.array_equal(a, b, equal_nan=True)


def strips_of(rng: np.random.Generator, n: int, k: int, clipped: bool = False) -> profiles.Strips:
    """``n`` random line profiles of ``k`` px (float32), a Gaussian over a sloped background."""
    x = np.arange(k)[None, :]
    centre = 0.5 * (k - 1) + rng.uniform(-3, 3, (n, 1))
    values = 20 + rng.uniform(-0.3, 0.3, (n, 1)) * x + 180 * np.exp(-0.5 * ((x - centre) / 2.5) ** 2)
    values = np.round(values + rng.normal(0, 2, (n, k)))
    if clipped:
        values = np.minimum(values, 150)
    t = np.arange(n, dtype=np.int64)
    first = rng.integers(0, 100, n)
    return profiles.Strips(t, first, values.astype(np.float32), np.ones(n, bool))


def test_float32_row_sums_are_numpys():
    sum_f32 = kernels()._sum_f32
    rng = np.random.default_rng(1)
    for n in [*range(0, 140), 255, 256, 257, 1000, 4097]:
        a = (rng.standard_normal(n) * 100).astype(np.float32)
        assert same_bits(np.float32(sum_f32(a, 0, n)), a.sum()), n


@pytest.mark.parametrize("dtype", [np.uint8, np.uint16, np.float32, np.float64])
@pytest.mark.parametrize("direction", ["horizontal", "vertical"])
def test_strips_and_their_edges_are_numpys(dtype, direction):
    rng = np.random.default_rng(2)
    image = (rng.random((90, 120)) * 200).astype(dtype)
    n_t = image.shape[1] if direction == "horizontal" else image.shape[0]
    t = np.arange(0, n_t, 3, dtype=np.int64)
    across = image.shape[0] if direction == "horizontal" else image.shape[1]
    for centre in (np.full(t.size, 0.5 * across) + 0.37 * np.sin(t), np.linspace(-5.0, across + 5.0, t.size)):
        reference, compiled = both(profiles.gather_strips, image, direction, t, centre, 7)
        for name in ("t", "first", "values", "inside"):
            assert same_bits(getattr(reference, name), getattr(compiled, name)), name
        assert same_bits(*both(profiles.edge_background, reference))
        assert all(same_bits(a, b) for a, b in zip(*both(profiles.thresholded_centroid, reference,
                                                        profiles.edge_background(reference))))


@pytest.mark.parametrize("k", [17, 33, 129, 141])
def test_windowed_centroids_are_numpys(k):
    rng = np.random.default_rng(k)
    strips = strips_of(rng, 300, k)
    background = profiles.edge_background(strips)
    centre = strips.first + 0.5 * (k - 1) + rng.uniform(-1, 1, 300)
    half_width = rng.uniform(2.0, 0.5 * (k - 1) - 1, 300)
    gradient = rng.normal(0, 0.2, 300).astype(np.float32)
    for grad in (None, gradient):
        reference, compiled = both(profiles.windowed_centroids, strips, background, centre, half_width, 1.0, grad)
        for name in ("centroid", "sigma", "flux", "pixels"):
            assert same_bits(getattr(reference, name), getattr(compiled, name)), name


def test_running_medians_and_gradients_are_numpys():
    rng = np.random.default_rng(4)
    for n0, n1 in ((40, 35), (300, 331), (10, 200), (31, 31), (0, 120), (5, 3)):
        arm = np.r_[np.zeros(n0, np.int64), np.ones(n1, np.int64)]
        for values in (rng.normal(size=n0 + n1), np.round(rng.normal(size=n0 + n1), 1).astype(np.float32)):
            assert same_numbers(*both(profiles.smooth_arms, values, arm))
            assert same_numbers(*both(profiles.smooth_arms, values, rng.permutation(arm)))  # arms not in runs
            assert same_numbers(*both(profiles.smooth_along, values, 101))
        strips = strips_of(rng, n0 + n1, 25)
        for saturation in (None, 255.0):
            assert same_numbers(*both(profiles.edge_gradient, strips, arm, saturation=saturation))
        clipped = strips_of(rng, n0 + n1, 25, clipped=True)  # clipped edges: the numpy code on both paths
        assert same_numbers(*both(profiles.edge_gradient, clipped, arm, saturation=150.0))


def test_arm_walks_spreads_and_widths_are_numpys():
    rng = np.random.default_rng(5)
    for n in (1, 6, 7, 50, 400):
        lit, inside = rng.random(n) < 0.8, rng.random(n) < 0.98
        for gap in (2, 3, 7):
            reference, compiled = both(robust_method._walk_arm, lit, inside, gap)
            assert reference == compiled
    for n in (60, 400):  # (arms of at least 2 * reach + 1 samples: the numpy code's np.convolve needs them)
        arm = np.r_[np.zeros(n // 2, np.int64), np.ones(n - n // 2, np.int64)]
        for reach in (0, 1, 6):
            assert same_numbers(*both(robust_method._spread, rng.random(n) < 0.05, arm, reach))
        measured = rng.uniform(1.0, 4.0, n)
        measured[rng.random(n) < 0.1] = np.nan
        for usable in (rng.random(n) < 0.9, np.zeros(n, bool)):
            assert same_numbers(*both(robust_method._smoothed_widths, measured, usable, 2.5, arm))


def test_line_fits_agree_to_rounding():
    rng = np.random.default_rng(6)
    for n in (3, 8, 40, 650):
        t = np.arange(n, dtype=float) + 100
        m = 300 + 0.02 * t + np.cumsum(rng.normal(0, 0.02, n)) + np.where(rng.random(n) < 0.05, 2.0, 0.0)
        arm = (t > t.mean()).astype(np.int64)
        for robust in (True, False):
            for estimate in (True, False):
                reference, compiled = both(line_fit.fit_line, t, m, 150.0, arm, robust, 4.0,
                                           estimate_correlation=estimate, max_iterations=8)
                assert np.array_equal(reference.kept, compiled.kept)
                assert compiled.offset == pytest.approx(reference.offset, abs=1e-12)
                assert compiled.slope == pytest.approx(reference.slope, abs=1e-14)
                assert compiled.residual_rms == pytest.approx(reference.residual_rms, rel=1e-10)
                assert compiled.correlation_samples == pytest.approx(reference.correlation_samples, rel=1e-10)
                np.testing.assert_allclose(compiled.covariance, reference.covariance, rtol=1e-9)


def test_component_areas_are_bincounts():
    rng = np.random.default_rng(7)
    labels = rng.integers(0, 5, (60, 80)).astype(np.int32)
    labels[10:40, 5:70] = 2  # long runs, as a lit shape gives
    assert same_bits(kernels().label_areas(labels, 7), np.bincount(labels.ravel(), minlength=7))


def _frames():
    """Small and medium frames with every nuisance the detector handles, and some it refuses."""
    rng = np.random.default_rng(8)
    for seed in range(3):
        yield render_cross(dataclasses.replace(SMALL, angle_deg=rng.uniform(-30, 30)), seed)[0]
    nuisances = [{"dust_count": 6, "dust_amplitude": 0.5}, {"dust_count": 6, "dust_amplitude": -0.8},
                 {"side_shapes": True}, {"mirror": True, "bit_depth": 12},
                 {"ambient_fraction": 0.1, "ambient_gradient_fraction": 0.08}, {"peak_fraction": 2.0},
                 {"peak_fraction": 4.0, "angle_deg": 20.0}, {"angle_deg": 44.0, "blur_sigma_px": 3.0},
                 {"read_noise_e": 900.0}, {"centre_u": 990.0}]
    for seed, changes in enumerate(nuisances):
        yield render_cross(dataclasses.replace(MEDIUM, **{"angle_deg": rng.uniform(-5, 5), **changes}), seed)[0]


def _outcome(image: np.ndarray, params: DetectSettings) -> dict:
    try:
        d = detect_cross(image, params)
    except DetectionError as error:
        return {"refused": error.reason}
    flat = {}
    for key, value in d.to_dict().items():
        for sub, item in (value.items() if isinstance(value, dict) else [("", value)]):
            flat[f"{key}.{sub}"] = item
    return flat


@pytest.mark.parametrize("method", ["robust", "thesis"])
def test_detections_agree_with_the_numpy_path(method):
    params = DetectSettings(method=method)
    measured = 0
    for image in _frames():
        reference, compiled = both(_outcome, image, params)
        assert reference.keys() == compiled.keys()
        measured += "refused" not in reference
        for key, value in reference.items():
            if isinstance(value, float) and math.isfinite(value):
                assert compiled[key] == pytest.approx(value, abs=1e-9), key
            else:
                assert compiled[key] == value, key
    assert measured >= 6


def test_scan_centroids_are_numpys():
    rng = np.random.default_rng(9)
    image = (rng.random((120, 160)) * 200).astype(np.uint8)
    for direction in ("horizontal", "vertical"):
        t = np.arange(0, 100, 2, dtype=np.int64)
        centre = np.linspace(-3.0, 125.0, t.size)
        for a, b in zip(*both(profiles.scan_centroids, image, direction, t, centre, 9)):
            assert same_bits(a, b)
