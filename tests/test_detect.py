"""Cross detection on rendered frames with known truth: accuracy, geometry, inputs, failures."""

from __future__ import annotations

import dataclasses
import math

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from linecal_env.optics.cross_image import CrossImageSpec, render_cross
from linecal_env.vision import (
    Ambiguous,
    CameraCalibration,
    CrossNearEdge,
    DetectionError,
    DetectSettings,
    LowContrast,
    NoCross,
    Saturated,
    UnreadableImage,
    detect_cross,
    detect_cross_in_file,
    load_image,
)

# Scaled-down camera frame: arms long enough for the accuracy targets, fast to render.
MEDIUM = CrossImageSpec(width=1024, height=768, arm_half_length_px=340.0, arm_end_softness_px=11.0)
# Small frame for geometry and failure cases.
SMALL = CrossImageSpec(width=400, height=300, arm_half_length_px=120.0, arm_end_softness_px=8.0,
                       line_sigma_px=2.0, line_sigma_end_px=2.5)
ROBUST = DetectSettings()
THESIS = DetectSettings(method="thesis", end_trim_samples=25)  # 50 at 2560 px ~ 20-25 at these sizes
THESIS_SMALL = DetectSettings(method="thesis", end_trim_samples=10)


def centred(spec: CrossImageSpec, rng: np.random.Generator, angle_range: float, offset: float) -> CrossImageSpec:
    """A copy of ``spec`` with a random sub-pixel centre near the middle and a random angle."""
    return dataclasses.replace(
        spec,
        angle_deg=rng.uniform(-angle_range, angle_range),
        centre_u=(spec.width - 1) / 2 + rng.uniform(-offset, offset),
        centre_v=(spec.height - 1) / 2 + rng.uniform(-offset, offset),
    )


def errors(spec_maker, params: DetectSettings, seeds: range) -> np.ndarray:
    """Rows of (du, dv, dangle, du/sigma_u, dv/sigma_v, dangle/sigma_angle) over seeds."""
    rows = []
    for seed in seeds:
        rng = np.random.default_rng(seed)
        image, truth = render_cross(spec_maker(rng), rng)
        d = detect_cross(image, params)
        delta = np.array([d.u - truth.u, d.v - truth.v, d.angle_deg - truth.angle_deg])
        rows.append(np.concatenate([delta, delta / [d.sigma_u, d.sigma_v, d.sigma_angle_deg]]))
    return np.array(rows)


def rms(values: np.ndarray) -> np.ndarray:
    return np.sqrt(np.mean(np.square(values), axis=0))


# --- accuracy -------------------------------------------------------------------------

def test_robust_meets_the_nominal_accuracy_targets():
    e = errors(lambda rng: centred(MEDIUM, rng, 3.0, 20.0), ROBUST, range(12))
    du, dv, dangle = rms(e[:, :3])
    assert du < 0.05 and dv < 0.05
    assert dangle < 0.01


def test_reported_sigmas_are_honest():
    """Errors divided by the reported 1-sigma have an rms near 1 (not 0.1, not 10)."""
    e = errors(lambda rng: centred(MEDIUM, rng, 3.0, 20.0), ROBUST, range(12))
    z = rms(e[:, 3:])
    assert np.all(z > 0.5) and np.all(z < 2.0)


def test_thesis_method_works_on_a_nearly_upright_cross():
    e = errors(lambda rng: centred(MEDIUM, rng, 3.0, 20.0), THESIS, range(8))
    du, dv, dangle = rms(e[:, :3])
    assert du < 0.15 and dv < 0.15
    assert dangle < 0.15


def test_robust_beats_the_thesis_on_a_tilted_cross():
    """The thesis's rectangles without background subtraction flatten tilted lines."""
    def tilted(rng):
        return dataclasses.replace(centred(MEDIUM, rng, 1.0, 20.0), angle_deg=10.0 + rng.uniform(-1, 1))

    robust = rms(errors(tilted, ROBUST, range(6))[:, :3])
    thesis = rms(errors(tilted, THESIS, range(6))[:, :3])
    assert robust[2] < 0.01
    assert thesis[2] > 5 * robust[2]


# --- geometry: shifted, rotated, mirrored ----------------------------------------------

@pytest.mark.parametrize("angle", [-44.0, -30.0, -12.5, 0.0, 7.0, 25.0, 44.9])
def test_any_angle_in_range(angle):
    image, truth = render_cross(dataclasses.replace(SMALL, angle_deg=angle, centre_u=203.3, centre_v=147.8), 11)
    d = detect_cross(image)
    assert d.u == pytest.approx(truth.u, abs=0.15)
    assert d.v == pytest.approx(truth.v, abs=0.15)
    assert abs((d.angle_deg - truth.angle_deg + 45) % 90 - 45) < 0.08


@pytest.mark.parametrize("du, dv", [(-50.0, -40.0), (45.3, 30.7), (60.0, -55.0), (0.25, 0.75)])
def test_shifted_cross(du, dv):
    spec = dataclasses.replace(SMALL, angle_deg=4.0, centre_u=199.5 + du, centre_v=149.5 + dv)
    image, truth = render_cross(spec, 5)
    d = detect_cross(image)
    assert (d.u, d.v) == (pytest.approx(truth.u, abs=0.15), pytest.approx(truth.v, abs=0.15))


@settings(max_examples=12, deadline=None)
@given(angle=st.floats(-40.0, 40.0), du=st.floats(-30.0, 30.0), dv=st.floats(-30.0, 30.0), seed=st.integers(0, 1000))
def test_property_robust_finds_the_truth(angle, du, dv, seed):
    spec = dataclasses.replace(SMALL, angle_deg=angle, centre_u=199.5 + du, centre_v=149.5 + dv)
    image, truth = render_cross(spec, seed)
    d = detect_cross(image)
    assert math.hypot(d.u - truth.u, d.v - truth.v) < 0.3
    assert abs(d.angle_deg - truth.angle_deg) < 0.15


def test_mirrored_camera2_image_reports_the_mirrored_pose():
    spec = dataclasses.replace(SMALL, angle_deg=6.0, centre_u=180.2, centre_v=160.9, mirror=True)
    image, truth = render_cross(spec, 2)
    d = detect_cross(image)
    assert truth.u == pytest.approx(400 - 1 - 180.2) and truth.angle_deg == pytest.approx(-6.0)
    assert d.u == pytest.approx(truth.u, abs=0.15)
    assert d.angle_deg == pytest.approx(-6.0, abs=0.08)
    # ... and the camera model undoes the mirror: back to the screen's un-mirrored frame.
    camera = CameraCalibration(mm_per_px=0.1, u0=199.5, v0=149.5, mirror=True)
    x, z, gamma = camera.to_screen_mm(d.u, d.v, d.angle_deg)
    assert x == pytest.approx((180.2 - 199.5) * 0.1, abs=0.02)
    assert z == pytest.approx(-(160.9 - 149.5) * 0.1, abs=0.02)
    assert gamma == pytest.approx(6.0, abs=0.08)


# --- nuisances: dust, side shapes, ambient light, saturation ----------------------------

def test_bright_dust_on_the_arms_is_rejected():
    spec = dataclasses.replace(MEDIUM, dust_count=12, dust_amplitude=0.6, dust_sigma_px=2.5)
    e = errors(lambda rng: centred(spec, rng, 3.0, 20.0), ROBUST, range(4))
    assert np.all(np.abs(e[:, :2]) < 0.12)
    assert np.all(np.abs(e[:, 2]) < 0.03)
    image, _ = render_cross(centred(spec, np.random.default_rng(0), 3.0, 20.0), 0)
    d = detect_cross(image)
    assert d.horizontal.samples_rejected + d.vertical.samples_rejected > 0


def test_dark_dust_shadows_do_not_break_the_arms():
    spec = dataclasses.replace(MEDIUM, dust_count=10, dust_amplitude=-0.9, dust_sigma_px=3.0)
    e = errors(lambda rng: centred(spec, rng, 3.0, 20.0), ROBUST, range(4))
    assert np.all(np.abs(e[:, :2]) < 0.12)


@pytest.mark.parametrize("params", [ROBUST, THESIS], ids=["robust", "thesis"])
def test_camera1_side_shapes_are_left_out(params):
    spec = dataclasses.replace(MEDIUM, side_shapes=True, side_gap_px=50.0, side_length_px=120.0, side_offset_px=6.0)
    image, truth = render_cross(centred(spec, np.random.default_rng(3), 1.0, 10.0), 3)
    d = detect_cross(image, params)
    assert d.v == pytest.approx(truth.v, abs=0.15)
    assert d.angle_deg == pytest.approx(truth.angle_deg, abs=0.1)
    # The arms end where the cross ends, not at the side shapes.
    assert d.horizontal.arm_samples[0] < spec.arm_half_length_px


def test_strong_ambient_gradient():
    spec = dataclasses.replace(MEDIUM, ambient_fraction=0.15, ambient_gradient_fraction=0.12)
    e = errors(lambda rng: centred(spec, rng, 3.0, 20.0), ROBUST, range(4))
    assert np.all(np.abs(e[:, :2]) < 0.12) and np.all(np.abs(e[:, 2]) < 0.03)


def test_saturated_centre_is_fine_and_reported():
    """The two lines add up at the centre; a clipped centre is outside the arms anyway."""
    spec = dataclasses.replace(SMALL, peak_fraction=0.8, centre_u=201.1, centre_v=148.4)
    image, truth = render_cross(spec, 1)
    assert truth.saturated_pixels > 0
    d = detect_cross(image)
    assert d.u == pytest.approx(truth.u, abs=0.15)
    assert 0.0 <= d.saturated_fraction < 0.5


def glare_beside_the_arms(image: np.ndarray, spec: CrossImageSpec, share: float) -> np.ndarray:
    """A copy of ``image`` with a full-scale band (a reflection) touching the lower side of the
    near-horizontal line, over ``share`` of each arm from 15 px out: those cross-sections'
    plateaus lose their lower flank."""
    out = image.copy()
    row = int(round(spec.v0)) + 4
    length = int(share * spec.arm_half_length_px)
    for sign in (1, -1):
        lo, hi = sorted((int(spec.u0 + sign * 15), int(spec.u0 + sign * (15 + length))))
        out[row:row + 16, lo:hi] = spec.full_scale
    return out


def clipped_errors(peak: float, seeds: range, glare: float = 0.0) -> tuple[np.ndarray, float]:
    """Rows of (du, dv, dangle, stated sigma u, v, angle) on SMALL frames at ``peak`` (of full
    well), and the mean reported clipped share."""
    rows, shares = [], []
    for seed in seeds:
        rng = np.random.default_rng(seed)
        spec = dataclasses.replace(centred(SMALL, rng, 1.0, 5.0), peak_fraction=peak)
        image, truth = render_cross(spec, rng)
        d = detect_cross(glare_beside_the_arms(image, spec, glare) if glare else image)
        rows.append([d.u - truth.u, d.v - truth.v, d.angle_deg - truth.angle_deg, d.sigma_u, d.sigma_v,
                     d.sigma_angle_deg])
        shares.append(d.saturated_fraction)
    return np.array(rows), float(np.mean(shares))


@pytest.mark.parametrize("peak, share",
                         [(0.42, (0.0, 0.02)), (1.0, (0.1, 0.5)), (1.5, (0.6, 0.95)), (4.0, (0.95, 1.0))])
def test_clipped_cores_are_measured_within_their_stated_sigma(peak, share):
    """From unclipped to every cross-section clipped: the error divided by the stated sigma
    scatters with a std near 1 over many noisy frames, so the sigmas follow the real error."""
    e, clipped = clipped_errors(peak, range(40))
    assert share[0] <= clipped <= share[1]
    z = e[:, :3] / e[:, 3:]
    assert np.all(z.std(axis=0) > 0.7) and np.all(z.std(axis=0) < 1.5), z.std(axis=0)
    assert np.all(np.abs(z.mean(axis=0)) < 0.5)  # no bias hidden by the sigmas
    assert np.all(np.sqrt(np.mean(e[:, :2] ** 2, axis=0)) < 0.06)


def test_stated_sigma_grows_with_the_error_when_flanks_are_lost():
    """Glare beside a third of the arms takes those clipped cores' flanks: they are left out,
    the centre gets less certain, and the stated sigma grows with the real scatter."""
    clean, _ = clipped_errors(2.0, range(30))
    glared, _ = clipped_errors(2.0, range(30), glare=0.3)
    for e in (clean, glared):
        z = e[:, :3] / e[:, 3:]
        assert np.all(z.std(axis=0) > 0.7) and np.all(z.std(axis=0) < 1.5), z.std(axis=0)
    assert np.median(glared[:, 4]) > 1.1 * np.median(clean[:, 4])  # sigma_v grows ...
    assert np.std(glared[:, 1]) > np.std(clean[:, 1])  # ... as the scatter of v does


@pytest.mark.parametrize("params", [ROBUST, THESIS_SMALL], ids=["robust", "thesis"])
def test_clipped_cores_without_flanks_are_refused(params):
    spec = dataclasses.replace(SMALL, peak_fraction=2.0, centre_u=200.3, centre_v=150.6)
    image, _ = render_cross(spec, 0)
    with pytest.raises(Saturated, match=r"no unclipped flank on \d+ .*centre cannot be located; shorten the exposure"):
        detect_cross(glare_beside_the_arms(image, spec, 0.8), params)


def test_clipping_flags_a_plateau_by_its_flanks():
    from linecal_env.vision.profiles import clipping

    profile = np.array([10, 12, 60, 200, 255, 255, 255, 210, 70, 11, 10], np.float32)
    no_left_flank = np.array([10, 255, 255, 255, 255, 255, 255, 210, 70, 11, 10], np.float32)
    at_the_edge = np.array([255, 255, 255, 210, 70, 11, 10, 10, 10, 10, 10], np.float32)
    unclipped = profile * 0.5
    clip = clipping(np.stack([profile, no_left_flank, at_the_edge, unclipped]), 255.0, 20.0)
    assert clip.saturated.tolist() == [True, True, True, False]
    assert clip.measurable.tolist() == [True, False, False, True]
    assert clipping(np.stack([profile]), None, 20.0).measurable.all()  # full scale unknown


def test_quality_figures_describe_the_line():
    spec = dataclasses.replace(SMALL, line_sigma_end_px=SMALL.line_sigma_px, centre_u=200.4, centre_v=150.2)
    image, truth = render_cross(spec, 0)
    d = detect_cross(image)
    fwhm = 2 * math.sqrt(2 * math.log(2)) * truth.line_sigma_px
    assert d.horizontal.arm_width_px == pytest.approx(fwhm, rel=0.15)
    assert d.vertical.arm_width_px == pytest.approx(fwhm, rel=0.15)
    assert d.samples_used == d.horizontal.samples_used + d.vertical.samples_used > 300
    assert d.pixels_used > 10 * d.samples_used
    assert 0 < d.horizontal.residual_rms_px < 1.0
    assert d.peak_snr > 20
    assert abs(d.skew_deg) < 0.2
    assert d.to_dict()["samples_used"] == d.samples_used


# --- inputs: bit depths, float, files --------------------------------------------------

@pytest.mark.parametrize("bits", [12, 16])
def test_16bit_containers(bits):
    spec = dataclasses.replace(SMALL, bit_depth=bits, centre_u=190.7, centre_v=155.2, angle_deg=-3.0)
    image, truth = render_cross(spec, 4)
    assert image.dtype == np.uint16
    d = detect_cross(image)
    assert (d.u, d.v) == (pytest.approx(truth.u, abs=0.15), pytest.approx(truth.v, abs=0.15))
    assert d.angle_deg == pytest.approx(truth.angle_deg, abs=0.08)


def test_float_image_gives_the_same_answer_as_its_integers():
    image, _ = render_cross(dataclasses.replace(SMALL, centre_u=195.3), 6)
    as_int = detect_cross(image)
    as_float = detect_cross(image.astype(np.float64) / 255.0)
    assert as_float.u == pytest.approx(as_int.u, abs=1e-3)
    assert as_float.angle_deg == pytest.approx(as_int.angle_deg, abs=1e-3)


@pytest.mark.parametrize("suffix, bits", [(".png", 8), (".png", 16), (".tif", 12), (".tiff", 16)])
def test_png_and_tiff_files_load_unchanged(tmp_path, suffix, bits):
    image, truth = render_cross(dataclasses.replace(SMALL, bit_depth=bits, centre_u=205.6), 3)
    path = tmp_path / f"frame{suffix}"
    assert cv2.imwrite(str(path), image)
    loaded = load_image(path)
    assert loaded.dtype == image.dtype and np.array_equal(loaded, image)
    assert detect_cross_in_file(path).u == pytest.approx(truth.u, abs=0.15)


def test_colour_file_is_reduced_to_mono(tmp_path):
    image, truth = render_cross(dataclasses.replace(SMALL, centre_v=140.3), 3)
    path = tmp_path / "colour.png"
    cv2.imwrite(str(path), cv2.merge([image, image, image]))
    loaded = load_image(path)
    assert loaded.ndim == 2
    assert detect_cross(loaded).v == pytest.approx(truth.v, abs=0.15)


# --- failures are answers too ------------------------------------------------------------

def test_every_failure_is_a_detection_error_and_a_value_error():
    for cls in (NoCross, CrossNearEdge, Saturated, Ambiguous, LowContrast, UnreadableImage):
        assert issubclass(cls, DetectionError) and issubclass(cls, ValueError)
    reasons = {cls.reason for cls in (NoCross, CrossNearEdge, Saturated, Ambiguous, LowContrast, UnreadableImage)}
    assert len(reasons) == 6


@pytest.mark.parametrize("params", [ROBUST, THESIS_SMALL], ids=["robust", "thesis"])
def test_blank_frame_is_no_cross(params):
    image, _ = render_cross(dataclasses.replace(SMALL, peak_fraction=0.0), 0)
    with pytest.raises(NoCross) as info:
        detect_cross(image, params)
    assert info.value.reason == "no-cross"


def test_a_single_line_is_no_cross():
    image, _ = render_cross(SMALL, 0)
    ambient = int(np.median(image))
    image[:, 150:260] = ambient  # hide the vertical line; the horizontal one stays
    image[:, :150] = ambient
    with pytest.raises(NoCross):
        detect_cross(image)


@pytest.mark.parametrize("params", [ROBUST, THESIS_SMALL], ids=["robust", "thesis"])
@pytest.mark.parametrize("u, v", [(15.0, 150.0), (200.0, 290.0), (385.0, 10.0)])
def test_cross_near_the_edge(params, u, v):
    image, _ = render_cross(dataclasses.replace(SMALL, centre_u=u, centre_v=v), 0)
    with pytest.raises(CrossNearEdge):
        detect_cross(image, params)


@pytest.mark.parametrize("params", [ROBUST, THESIS_SMALL], ids=["robust", "thesis"])
def test_overexposed_arms_are_measured_and_flagged(params):
    """Lines 4x brighter than full scale: every core clips, the flanks still place them."""
    spec = dataclasses.replace(SMALL, peak_fraction=4.0, centre_u=200.4, centre_v=149.7, angle_deg=0.7)
    image, truth = render_cross(spec, 0)
    d = detect_cross(image, params)
    assert d.saturated and d.saturated_fraction > 0.9 and d.to_dict()["saturated"] is True
    assert abs(d.u - truth.u) < max(4 * d.sigma_u, 0.1) and abs(d.v - truth.v) < max(4 * d.sigma_v, 0.1)


def test_overexposed_frame_is_saturated():
    image, _ = render_cross(dataclasses.replace(SMALL, ambient_fraction=1.2), 0)
    with pytest.raises(Saturated):
        detect_cross(image)


def test_12bit_saturation_is_recognised_in_a_16bit_container():
    image, truth = render_cross(dataclasses.replace(SMALL, bit_depth=12, peak_fraction=4.0), 0)
    assert image.max() == 4095
    d = detect_cross(image)
    assert d.saturated_fraction > 0.9  # full scale taken as 4095, not 65535
    assert abs(d.u - truth.u) < 0.1 and abs(d.v - truth.v) < 0.1


def test_two_crosses_are_ambiguous():
    first, _ = render_cross(dataclasses.replace(SMALL, centre_u=130.0, centre_v=120.0, arm_half_length_px=80.0), 0)
    second, _ = render_cross(dataclasses.replace(SMALL, centre_u=280.0, centre_v=170.0, arm_half_length_px=80.0), 1)
    with pytest.raises(Ambiguous):
        detect_cross(np.maximum(first, second))


def test_two_overlapping_copies_are_ambiguous():
    """A double reflection: the same cross twice, shifted by a few line widths."""
    first, _ = render_cross(dataclasses.replace(SMALL, centre_u=190.0, centre_v=140.0), 0)
    second, _ = render_cross(dataclasses.replace(SMALL, centre_u=212.0, centre_v=158.0), 1)
    with pytest.raises(Ambiguous):
        detect_cross(np.maximum(first, second))


@pytest.mark.parametrize("params", [ROBUST, THESIS_SMALL], ids=["robust", "thesis"])
def test_faint_cross_is_low_contrast(params):
    spec = dataclasses.replace(SMALL, peak_fraction=0.006, read_noise_e=15.0, bit_depth=12)
    image, _ = render_cross(spec, 0)
    with pytest.raises(LowContrast):
        detect_cross(image, params)


@pytest.mark.parametrize("size", [(2560, 1920), (1280, 960), (640, 480)])
def test_an_empty_8_bit_frame_with_an_ambient_gradient_is_no_cross(size):
    """The laser blocked: ambient light with a gradient and sub-DN noise, 8-bit. Quantized into
    steps that block averaging does not divide, its residue once passed for two cross-like
    shapes (Ambiguous: a retry) at 1280 px and up, where the night must pause (NoCross)."""
    w, h = size
    spec = CrossImageSpec(width=w, height=h, centre_u=-10.0 * w, centre_v=-10.0 * h, peak_fraction=0.0,
                          speckle_contrast=0.0, ambient_fraction=0.02, ambient_gradient_fraction=0.01)
    image, _ = render_cross(spec, 0)
    assert image.dtype == np.uint8
    with pytest.raises(NoCross):
        detect_cross(image)


@pytest.mark.parametrize("bad", [np.zeros(100), np.zeros((4, 4)), np.full((50, 60), np.nan), np.zeros((50, 60), bool),
                                 "image"])
def test_unusable_arrays_are_unreadable(bad):
    with pytest.raises(UnreadableImage):
        detect_cross(bad)


def test_missing_and_corrupt_files_are_unreadable_and_name_the_path(tmp_path):
    with pytest.raises(UnreadableImage) as missing:
        load_image(tmp_path / "none.png")
    assert "none.png" in str(missing.value) and missing.value.detail == "no such file"
    corrupt = tmp_path / "corrupt.tif"
    corrupt.write_bytes(b"II*\x00 not really a tiff")
    with pytest.raises(UnreadableImage) as info:
        load_image(corrupt)
    assert str(corrupt) in str(info.value)


def test_params_are_validated():
    with pytest.raises(ValueError):
        DetectSettings(method="magic")
    with pytest.raises(ValueError):
        DetectSettings(threshold_fraction=1.5)


# --- pixels to screen millimetres -------------------------------------------------------

def test_camera1_pixels_to_screen_mm():
    camera = CameraCalibration(mm_per_px=0.02, u0=1279.5, v0=959.5)
    x, z, gamma = camera.to_screen_mm(1289.5, 949.5, 3.0)  # 10 px right, 10 px up
    assert (x, z, gamma) == (pytest.approx(0.2), pytest.approx(0.2), pytest.approx(3.0))


def test_camera2_mirror_flips_x_and_angle():
    camera = CameraCalibration(mm_per_px=0.02, u0=1279.5, v0=959.5, mirror=True)
    x, z, gamma = camera.to_screen_mm(1289.5, 949.5, 3.0)
    assert (x, z, gamma) == (pytest.approx(-0.2), pytest.approx(0.2), pytest.approx(-3.0))


@given(u=st.floats(0, 2560), v=st.floats(0, 1920), angle=st.floats(-44.9, 45.0), mirror=st.booleans(),
       scale=st.floats(1e-3, 1.0))
def test_screen_mapping_round_trips(u, v, angle, mirror, scale):
    camera = CameraCalibration(mm_per_px=scale, u0=1279.5, v0=959.5, mirror=mirror)
    back = camera.to_pixels(*camera.to_screen_mm(u, v, angle))
    assert back[0] == pytest.approx(u, abs=1e-6) and back[1] == pytest.approx(v, abs=1e-6)
    assert back[2] == pytest.approx(angle, abs=1e-9)


def test_camera_config_mapping_and_screen_sigmas():
    camera = CameraCalibration.from_mapping({"mm_per_px": 0.05, "centre_px": [199.5, 149.5], "mirror": True})
    assert camera.mirror and camera.u0 == 199.5
    image, _ = render_cross(SMALL, 0)
    d = detect_cross(image)
    screen = camera.screen_cross(d)
    assert screen.sigma_x_mm == pytest.approx(d.sigma_u * 0.05)
    with pytest.raises(ValueError):
        CameraCalibration.from_mapping({"mm_per_px": 0.05})
    with pytest.raises(ValueError):
        CameraCalibration(mm_per_px=0.0, u0=0.0, v0=0.0)


def test_order_statistics_are_numpys():
    from linecal_env.vision.order_stats import median, percentile

    rng = np.random.default_rng(5)
    for n in (1, 2, 3, 10, 331, 700):
        for dtype in (np.float64, np.float32):
            x = rng.normal(size=n).astype(dtype)
            assert median(x) == float(np.median(x))
            for q in (0.5, 25, 75, 90, 99.5):
                assert percentile(x, q) == float(np.percentile(x, q))


def test_integer_median_is_numpys():
    from linecal_env.vision.order_stats import integer_median

    rng = np.random.default_rng(6)
    for n in (1, 2, 3, 4, 11, 1000, 51001):
        for top in (1, 2, 7, 1021):
            x = rng.integers(0, top, n)
            assert integer_median(x) == float(np.median(x))
            assert integer_median(x.astype(np.float32).astype(np.intp)) == float(np.median(x.astype(np.float32)))


def test_hough_lines_of_a_mask_cut_after_its_last_lit_pixel_are_the_same():
    """hough_pair hands OpenCV the mask only up to its last lit row and column: each pixel votes
    for rho from its own coordinates, the accumulator is only narrower, so lines and votes stay."""
    rng = np.random.default_rng(8)
    for _ in range(40):
        h, w = (int(n) for n in rng.integers(60, 400, 2))
        mask = np.zeros((h, w), np.uint8)
        for _ in range(int(rng.integers(1, 4))):
            ends = [tuple(int(c) for c in rng.integers(0, (w, h))) for _ in range(2)]
            cv2.line(mask, ends[0], ends[1], 255, int(rng.integers(1, 6)))
        mask[rng.random((h, w)) < 0.002] = 255
        ys, xs = np.nonzero(mask)
        cut = mask[: ys.max() + 1, : xs.max() + 1]
        for step_deg, window in ((2.0, {}), (0.5, {"min_theta": 0.3, "max_theta": 0.4}),
                                 (0.5, {"min_theta": 3.1, "max_theta": math.pi})):
            full = cv2.HoughLinesWithAccumulator(mask, 1, math.radians(step_deg), 15, **window)
            part = cv2.HoughLinesWithAccumulator(cut, 1, math.radians(step_deg), 15, **window)
            assert (full is None and part is None) or np.array_equal(full, part)


def test_work_arrays_reused_across_sizes_and_threads_give_the_same_results():
    """The coarse stage keeps its work arrays per thread and frame size: frames of another size in
    between, or detections in other threads at the same time, don't change a result."""
    from concurrent.futures import ThreadPoolExecutor

    images = [render_cross(centred(spec, np.random.default_rng(seed), 3.0, 20.0), seed)[0]
              for seed, spec in enumerate((MEDIUM, SMALL, MEDIUM, SMALL))]
    first = [detect_cross(image) for image in images]
    again = [detect_cross(image) for image in reversed(images)][::-1]
    with ThreadPoolExecutor(4) as pool:
        threaded = list(pool.map(detect_cross, images * 3))
    for k, d in enumerate(again):
        assert (d.u, d.v, d.angle_deg, d.sigma_u) == (first[k].u, first[k].v, first[k].angle_deg, first[k].sigma_u)
    for k, d in enumerate(threaded):
        ref = first[k % len(images)]
        assert (d.u, d.v, d.angle_deg, d.sigma_u) == (ref.u, ref.v, ref.angle_deg, ref.sigma_u)


def test_both_arms_smoothed_in_one_call_are_each_arm_smoothed_alone():
    from linecal_env.vision.profiles import smooth_along, smooth_arms

    rng = np.random.default_rng(7)
    for n0, n1 in ((40, 35), (300, 331), (10, 200), (31, 31)):
        values = rng.normal(size=n0 + n1)
        arm = np.r_[np.zeros(n0, int), np.ones(n1, int)]
        expected = np.concatenate([smooth_along(values[:n0]), smooth_along(values[n0:])])
        assert np.array_equal(smooth_arms(values, arm), expected)
