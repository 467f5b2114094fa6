"""The synthetic cross renderer: geometry against its ground truth, sensor model, speed."""

from __future__ import annotations

import dataclasses
import math
import threading
import time

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from linecal_env.optics.cross_image import CrossImageSpec, render_cross, wrap_cross_angle_deg

SMALL = CrossImageSpec(width=320, height=240, arm_half_length_px=100.0, arm_end_softness_px=6.0)
# No noise, no dots, no ambient light, constant width: the pure geometry of the cross.
CLEAN = dataclasses.replace(
    SMALL, speckle_contrast=0.0, read_noise_e=0.0, shot_noise=False, ambient_fraction=0.0,
    ambient_gradient_fraction=0.0, black_level_fraction=0.0, bit_depth=16, arm_falloff=0.0,
    line_sigma_end_px=SMALL.line_sigma_px,
)


def column_centroid(image: np.ndarray, column: int, rows: slice) -> float:
    """Intensity centroid (row px) of one column over ``rows``."""
    profile = image[rows, column].astype(float)
    return float((profile * np.arange(rows.start, rows.stop)).sum() / profile.sum())


def test_default_frame_is_an_eo5012_8bit_image():
    image, truth = render_cross(CrossImageSpec(), np.random.default_rng(0))
    assert image.shape == (1920, 2560) and image.dtype == np.uint8
    assert (truth.u, truth.v) == (1279.5, 959.5)
    assert truth.full_scale == 255


@pytest.mark.parametrize("bits, dtype", [(8, np.uint8), (10, np.uint16), (12, np.uint16), (16, np.uint16)])
def test_bit_depth_sets_container_and_full_scale(bits, dtype):
    spec = dataclasses.replace(SMALL, bit_depth=bits, peak_fraction=3.0)  # overexposed: reaches full scale
    image, truth = render_cross(spec, 1)
    assert image.dtype == dtype
    assert int(image.max()) == (1 << bits) - 1 == truth.full_scale
    assert truth.saturated_pixels > 0


def test_same_seed_same_image_and_different_seed_different_noise():
    a, _ = render_cross(SMALL, 7)
    b, _ = render_cross(SMALL, 7)
    c, _ = render_cross(SMALL, 8)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)


def test_line_centre_follows_the_counter_clockwise_angle():
    """Right arm of a cross rotated +10 deg (CCW as displayed, v down) rises: v = v0 - s tan(10)."""
    spec = dataclasses.replace(CLEAN, angle_deg=10.0, centre_u=150.3, centre_v=120.6)
    image, truth = render_cross(spec, 0)
    assert truth.angle_deg == pytest.approx(10.0)
    for du in (30, 60, -45):
        column = int(round(truth.u + du))
        expected = truth.v - (column - truth.u) * math.tan(math.radians(10.0))
        rows = slice(int(expected) - 15, int(expected) + 16)
        assert column_centroid(image, column, rows) == pytest.approx(expected, abs=0.01)


def test_vertical_line_passes_through_the_centre():
    spec = dataclasses.replace(CLEAN, angle_deg=-7.0, centre_u=160.25, centre_v=118.8)
    image, truth = render_cross(spec, 0)
    for dv in (-60, 40):
        row = int(round(truth.v + dv))
        # The upright arm rotated by -7 deg (clockwise): moving up (dv < 0), u grows.
        expected = truth.u + (row - truth.v) * math.tan(math.radians(-7.0))
        cols = slice(int(expected) - 15, int(expected) + 16)
        profile = image[row, cols].astype(float)
        centroid = (profile * np.arange(cols.start, cols.stop)).sum() / profile.sum()
        assert centroid == pytest.approx(expected, abs=0.01)


def _profile_rms(image: np.ndarray, column: int, centre_row: float) -> float:
    rows = np.arange(int(centre_row) - 20, int(centre_row) + 21)
    profile = image[rows, column].astype(float)
    mean = (profile * rows).sum() / profile.sum()
    return math.sqrt((profile * (rows - mean) ** 2).sum() / profile.sum())


def test_line_profile_width_matches_the_reported_sigma():
    image, truth = render_cross(CLEAN, 0)
    assert _profile_rms(image, int(truth.u) + 50, truth.v) == pytest.approx(truth.line_sigma_px, rel=0.03)


def test_line_widens_towards_the_arm_ends():
    spec = dataclasses.replace(CLEAN, line_sigma_px=2.0, line_sigma_end_px=4.0, blur_sigma_px=0.5)
    image, truth = render_cross(spec, 0)
    near, far = _profile_rms(image, int(truth.u) + 10, truth.v), _profile_rms(image, int(truth.u) + 90, truth.v)
    expected = [math.sqrt(s**2 + 0.25 + 1 / 12) for s in (2.0 + 2.0 * 10 / 100, 2.0 + 2.0 * 90 / 100)]
    assert near == pytest.approx(expected[0], rel=0.03)
    assert far == pytest.approx(expected[1], rel=0.03)


def test_mirror_flips_the_image_and_the_truth():
    spec = dataclasses.replace(SMALL, angle_deg=12.0, centre_u=140.7, centre_v=100.2)
    plain, truth = render_cross(spec, 3)
    mirrored, mirrored_truth = render_cross(dataclasses.replace(spec, mirror=True), 3)
    assert np.array_equal(mirrored, plain[:, ::-1])
    assert mirrored_truth.mirrored and not truth.mirrored
    assert mirrored_truth.u == pytest.approx(spec.width - 1 - 140.7)
    assert mirrored_truth.v == pytest.approx(100.2)
    assert mirrored_truth.angle_deg == pytest.approx(-12.0)


@pytest.mark.parametrize("given_deg, wrapped",
                         [(0.0, 0.0), (45.0, 45.0), (-45.0, 45.0), (100.0, 10.0), (-50.0, 40.0), (179.0, -1.0)])
def test_truth_angle_is_wrapped_into_minus45_45(given_deg, wrapped):
    _, truth = render_cross(dataclasses.replace(SMALL, angle_deg=given_deg), 0)
    assert truth.angle_deg == pytest.approx(wrapped)


@given(st.floats(-1e4, 1e4, allow_nan=False))
def test_wrap_cross_angle_is_in_range_and_congruent_mod_90(angle):
    wrapped = wrap_cross_angle_deg(angle)
    assert -45.0 < wrapped <= 45.0
    turns = (angle - wrapped) / 90.0
    assert turns == pytest.approx(round(turns), abs=1e-6)


def test_side_shapes_appear_beyond_the_horizontal_arm_only():
    spec = dataclasses.replace(CLEAN, side_shapes=True, side_gap_px=20.0, side_length_px=30.0, side_offset_px=0.0)
    with_shapes, truth = render_cross(spec, 0)
    without, _ = render_cross(dataclasses.replace(spec, side_shapes=False), 0)
    extra = with_shapes.astype(float) - without
    row = int(round(truth.v))
    beyond = int(round(truth.u + spec.arm_half_length_px + spec.side_gap_px + 15))
    assert extra[row - 3:row + 4, beyond].max() > 0.3 * with_shapes.max()
    # Nothing added around the vertical arm's ends.
    top = int(round(truth.v - spec.arm_half_length_px - spec.side_gap_px - 15))
    assert extra[max(top - 5, 0):top + 5, int(truth.u) - 5:int(truth.u) + 6].max() == 0


def test_dust_spots_add_light_or_shadow_near_the_arms():
    base = dataclasses.replace(CLEAN, dust_count=5, dust_sigma_px=2.0)
    bright, _ = render_cross(dataclasses.replace(base, dust_amplitude=0.4), 2)
    dark, _ = render_cross(dataclasses.replace(base, dust_amplitude=-0.8), 2)
    none, _ = render_cross(dataclasses.replace(base, dust_count=0), 2)
    assert bright.astype(float).sum() > none.astype(float).sum() * 1.01
    assert dark.astype(float).sum() < none.astype(float).sum() * 0.99


def test_noise_level_matches_the_sensor_model():
    """Read noise only, ambient zero: background rms = read noise in DN."""
    spec = dataclasses.replace(SMALL, bit_depth=16, read_noise_e=20.0, ambient_fraction=0.0,
                               ambient_gradient_fraction=0.0,
                               black_level_fraction=0.1)
    image, _ = render_cross(spec, 5)
    corner = image[:40, :40].astype(float)
    dn_per_e = spec.full_scale / spec.full_well_e
    assert corner.std() == pytest.approx(20.0 * dn_per_e, rel=0.1)
    assert corner.mean() == pytest.approx(0.1 * spec.full_scale, rel=0.01)


@pytest.mark.parametrize("light_fraction", [0.0, 0.01, 0.1, 0.4, 0.8])
def test_pixel_mean_and_variance_follow_the_photon_transfer_curve(light_fraction):
    """Flat light of e electrons: DN mean = offset + g e and variance = g^2 (e + read^2) + 1/12
    (rounding), g the DN per electron; neighbours, tiles of rows and frames are uncorrelated."""
    flat = CrossImageSpec(width=1280, height=256, peak_fraction=0.0, speckle_contrast=0.0,
                          ambient_fraction=light_fraction,
                          ambient_gradient_fraction=0.0, read_noise_e=12.0, bit_depth=16, black_level_fraction=0.05)
    image, truth = render_cross(flat, 11)
    other, _ = render_cross(flat, 12)
    dn = image.astype(float)
    g = flat.full_scale / flat.full_well_e
    e = light_fraction * flat.full_well_e
    variance = g * g * (e + flat.read_noise_e**2) + 1.0 / 12.0
    # to 4 standard errors of the mean and 3 % of the variance (its standard error is 0.25 %)
    assert dn.mean() == pytest.approx(flat.black_level_fraction * flat.full_scale + g * e,
                                      abs=4 * math.sqrt(variance / dn.size))
    assert dn.var() == pytest.approx(variance, rel=0.03)
    z = (dn - dn.mean()).ravel()
    assert abs(np.corrcoef(z[:-1], z[1:])[0, 1]) < 0.02  # along a row
    rows = (dn - dn.mean())
    assert abs(np.corrcoef(rows[:-1].ravel(), rows[1:].ravel())[0, 1]) < 0.02  # down a column
    assert abs(np.corrcoef(rows[:64].ravel(), rows[64:128].ravel())[0, 1]) < 0.02  # one block of rows to the next
    assert abs(np.corrcoef(z, other.astype(float).ravel())[0, 1]) < 0.02  # frame to frame
    assert truth.saturated_pixels == 0


def test_shot_noise_follows_the_light_across_a_frame_with_the_cross():
    """On the line the variance grows with the signal; the read noise is everywhere."""
    spec = dataclasses.replace(SMALL, bit_depth=16, speckle_contrast=0.0, read_noise_e=10.0,
                               ambient_gradient_fraction=0.0)
    # the mean image (+-0.5 DN)
    expected, _ = render_cross(dataclasses.replace(spec, shot_noise=False, read_noise_e=0.0), 0)
    g = spec.full_scale / spec.full_well_e
    offset = spec.black_level_fraction * spec.full_scale
    signal_e = (expected.astype(float) - offset) / g
    residual = np.stack([render_cross(spec, seed)[0].astype(float) for seed in range(6)]) - expected
    for low, high in ((150, 250), (2000, 3000), (3500, 4500)):  # electrons: the background, the line's flanks and core
        where = (signal_e > low) & (signal_e < high)
        assert where.sum() > 300
        model = g * g * (signal_e[where] + spec.read_noise_e**2)
        assert residual[:, where].var() == pytest.approx(model.mean() + 2.0 / 12.0, rel=0.08)
        assert abs(residual[:, where].mean()) < 0.05 * math.sqrt(model.mean())


def test_work_arrays_reused_between_frames_leave_nothing_behind():
    """A frame is the same whatever this thread rendered before (crosses, other exposures, dust)."""
    dusty = dataclasses.replace(SMALL, dust_count=6, dust_amplitude=-0.6, side_shapes=True, angle_deg=30.0)
    blank = dataclasses.replace(SMALL, peak_fraction=0.0, speckle_contrast=0.0, centre_u=-3000.0)
    sequence = [(dusty, 1), (blank, 2), (dataclasses.replace(SMALL, ambient_fraction=0.05), 3),
                (dataclasses.replace(SMALL, ambient_fraction=0.04, mirror=True), 4), (blank, 5), (dusty, 6),
                (dataclasses.replace(SMALL, width=200, height=100), 7), (blank, 8)]
    in_turn = [render_cross(spec, seed) for spec, seed in sequence]
    for (spec, seed), (image, truth) in zip(sequence, in_turn):
        fresh: list = []
        worker = threading.Thread(target=lambda out, s, n: out.append(render_cross(s, n)), args=(fresh, spec, seed))
        worker.start()  # a new thread: new work arrays
        worker.join()
        assert np.array_equal(image, fresh[0][0]) and truth == fresh[0][1]


def test_saturated_pixels_are_counted_over_the_whole_frame():
    spec = dataclasses.replace(SMALL, width=1280, height=300, peak_fraction=1.6, arm_half_length_px=400.0)
    image, truth = render_cross(spec, 3)
    assert truth.saturated_pixels == np.count_nonzero(image == spec.full_scale) > 1000


def test_speckle_makes_the_line_lumpy_and_blur_smooths_it():
    def along_line_variation(spec):
        image, truth = render_cross(spec, 4)
        row = int(round(truth.v))
        peaks = image[row - 4:row + 5, int(truth.u) + 20:int(truth.u) + 80].max(axis=0).astype(float)
        return peaks.std() / peaks.mean()

    smooth = along_line_variation(CLEAN)
    dotty = along_line_variation(dataclasses.replace(CLEAN, speckle_contrast=1.0, blur_sigma_px=0.5))
    defocused = along_line_variation(dataclasses.replace(CLEAN, speckle_contrast=1.0, blur_sigma_px=3.0))
    assert smooth < 0.02
    assert dotty > 0.2
    assert defocused < 0.6 * dotty


@pytest.mark.parametrize("change", [dict(width=4), dict(bit_depth=17), dict(line_sigma_px=0.0),
                                    dict(speckle_contrast=1.5),
                                    dict(ambient_fraction=0.01, ambient_gradient_fraction=0.02),
                                    dict(dust_amplitude=-2.0)])
def test_bad_specs_are_refused(change):
    with pytest.raises(ValueError):
        dataclasses.replace(SMALL, **change)


def test_full_frame_renders_quickly():
    """Regression guard only (bench/bench_cell.py records the real time; this frame ~25 ms CPU on 2 cores)."""
    spec = CrossImageSpec(dust_count=10, side_shapes=True)
    render_cross(spec, 0)
    times = []
    for seed in range(3):
        start = time.perf_counter()
        render_cross(spec, seed)
        times.append(time.perf_counter() - start)
    assert sorted(times)[1] < 0.3
