"""Exposure in the simulated cell (light, shot noise, timing) and auto-exposure: the controller
on the cell, and in a short rendered campaign whose events log every change."""

from __future__ import annotations

import numpy as np
import pytest
from test_campaign import campaign, write_config

from drivers.cameras import HttpPngCamera
from drivers.fanuc.driver import FanucRmiRobot
from drivers.real_backend import RealBackend
from drivers.sim.backend_camera import BackendCamera
from drivers.sim.pybullet_cell import PyBulletCell
from linecal_env import load_robot
from linecal_env.auto_exposure import AutoExposure, AutoExposureSettings, next_exposure
from linecal_env.backend import ExposureControl, capability
from linecal_env.robot_config import ConfigError
from linecal_env.vision import ExposureReading, detect_cross, meter_exposure
from scheduler.run_config import load_run_config
from scheduler.store import CampaignStore

SMALL = {"cameras": {"width": 320, "height": 240}}


def cell_with(peaks: tuple[float, float], **sections) -> PyBulletCell:
    """The default cell at 320x240 with the lasers' light ``peaks`` (of full well at the
    config's exposure), standing at its nominal pose."""
    cell = PyBulletCell("default", {**SMALL, "optics": {"peak_fraction": list(peaks), **sections.pop("optics", {})},
                                    **sections})
    cell.move_joints(cell.nominal_joints)
    return cell


def level(cell: PyBulletCell, camera: int) -> ExposureReading:
    reading = meter_exposure(cell.capture(camera).image)
    assert reading is not None
    return reading


# -- the simulated cell: exposure sets brightness, noise and time ------------------------------

def test_exposure_sets_the_light_the_shot_noise_and_the_frame_time():
    cell = cell_with((0.2, 0.2), optics={"bit_depth": 12, "peak_fraction": [0.2, 0.2], "dust_count": [0, 0]},
                     readings={"mode": "rendered"})
    try:
        assert isinstance(cell, ExposureControl) and cell.exposure_s(1) == cell.config.cameras.exposure_s
        short = cell.capture(1)
        t_short = cell.time
        cell.set_exposure_s(1, 4 * cell.exposure_s(1))
        long = cell.capture(1)
        cam = cell.config.cameras
        assert long.info["exposure_s"] == pytest.approx(4 * short.info["exposure_s"])
        assert cell.time - t_short == pytest.approx(cam.exposure_s * 4 + cam.transfer_s)  # settled: exposure + transfer

        def background_noise(image: np.ndarray) -> float:
            patch = image[:40, :60].astype(float)  # a corner: ambient light only
            return float(np.std(patch[:, :-2] - 2 * patch[:, 1:-1] + patch[:, 2:]) / np.sqrt(6))

        # Light (laser and ambient) in proportion to the exposure: all DN above the black level.
        o = cell.config.optics
        black = o.black_level_fraction * (2**o.bit_depth - 1)

        def light(image: np.ndarray) -> float:
            return float(np.sum(image.astype(float) - black))

        assert light(long.image) / light(short.image) == pytest.approx(4.0, rel=0.02)
        # Noise: ambient shot noise grows with the light, read noise does not:
        # sigma^2 = ambient_e * exposure ratio + read_e^2 (electrons).
        ambient_e, read_e = o.ambient_fraction * o.full_well_e, o.read_noise_e
        predicted = np.sqrt((4 * ambient_e + read_e**2) / (ambient_e + read_e**2))
        assert background_noise(long.image) / background_noise(short.image) == pytest.approx(predicted, rel=0.1)
    finally:
        cell.close()


def test_exposure_is_kept_within_the_cameras_limits_and_in_the_point_state():
    cell = cell_with((0.4, 0.4), cameras={**SMALL["cameras"], "exposure_limits_s": [0.001, 0.2]})
    try:
        assert cell.set_exposure_s(2, 5.0) == 0.2 and cell.set_exposure_s(2, 1e-6) == 0.001
        with pytest.raises(ValueError, match="positive and finite"):
            cell.set_exposure_s(1, float("nan"))
        cell.set_exposure_s(1, 0.03)
        state = cell.point_state()
        assert state["exposure_s"] == [0.03, 0.001]
        cell.set_exposure_s(1, 0.1)
        cell.restore_point_state(state)
        assert (cell.exposure_s(1), cell.exposure_s(2)) == (0.03, 0.001)
        cell.reset()
        assert cell.exposure_s(1) == cell.config.cameras.exposure_s  # a new night starts from the config
        camera = BackendCamera(cell, 2)  # the emulated real stack sees the cell's control
        assert camera.set_exposure_s(0.05) == 0.05 and cell.exposure_s(2) == 0.05
    finally:
        cell.close()


# -- the controller --------------------------------------------------------------------------

def test_steps_are_bounded_and_the_band_is_left_alone():
    s = AutoExposureSettings(target=(0.7, 0.9), max_step=4.0, range_s=(1e-3, 0.5))
    assert next_exposure(0.05, ExposureReading(0.8, 0.0), s) is None
    assert next_exposure(0.05, ExposureReading(0.4, 0.0), s) == (pytest.approx(0.1), "dim")
    assert next_exposure(0.05, ExposureReading(0.01, 0.0), s) == (pytest.approx(0.2), "dim")  # at most 4x
    assert next_exposure(0.05, ExposureReading(1.0, 0.6), s) == (pytest.approx(0.0125), "clipped")
    assert next_exposure(0.05, ExposureReading(0.95, 0.05), s) == (pytest.approx(0.05 * 0.8 / 0.95), "bright")
    assert next_exposure(0.4, ExposureReading(0.1, 0.0), s) == (0.5, "dim")  # the range bounds it
    with pytest.raises(ValueError, match="target"):
        AutoExposureSettings(target=(0.9, 0.7))


def test_over_and_under_exposed_cameras_come_into_range_within_a_few_frames():
    cell = cell_with((3.0, 0.08))  # camera 1 clips everywhere, camera 2 barely shows the cross
    try:
        assert level(cell, 1).clipped and level(cell, 2).level < 0.15
        control = AutoExposure()
        done = control.run(cell)
        for camera in (1, 2):
            steps = [a for a in done if a.camera == camera]
            assert 1 <= len(steps) <= 4 and all(a.changed for a in steps), [a.describe() for a in done]
            assert control.frames <= 10
            reading = level(cell, camera)
            assert 0.65 <= reading.level <= 0.93, (camera, reading, [a.describe() for a in done])
            detect_cross(cell.capture(camera).image)  # and the cross is measured
        assert done[0].why == "clipped" and "clipped" in done[0].describe() and " -> " in done[0].describe()
        assert next(a for a in done if a.camera == 2).why == "dim"
        again = control.run(cell)
        assert not [a for a in again if a.changed]  # in range: nothing more to do
    finally:
        cell.close()


def test_no_cross_changes_nothing_and_a_range_limit_is_reported():
    cell = cell_with((0.4, 0.4))
    try:
        cell.block_laser(True)
        assert AutoExposure().run(cell) == [] and cell.exposure_s(1) == cell.config.cameras.exposure_s
        cell.block_laser(False)
        narrow = AutoExposure(AutoExposureSettings(range_s=(0.01, 0.05)))  # dim, but may not lengthen
        done = narrow.run(cell)
        assert [a.why for a in done] == ["at-limit", "at-limit"], [a.describe() for a in done]
        assert "its limit" in done[0].describe() and cell.exposure_s(1) == 0.05
    finally:
        cell.close()


def test_a_real_backend_adjusts_what_it_can_and_says_once_what_it_cannot(fanuc_driver):
    """RealBackend over two cameras: one with control (the cell's, through BackendCamera), one
    HTTP snapshot camera without; the second is reported once, not at every reading."""
    cell = cell_with((2.0, 0.4))
    try:
        real = RealBackend(fanuc_driver, (BackendCamera(cell, 1), HttpPngCamera(2, "http://127.0.0.1:9/camera/2.png")))
        assert capability(real, ExposureControl) is real
        control = AutoExposure()
        done = control.run(real)
        assert {a.camera for a in done if a.changed} == {1} and cell.exposure_s(1) < cell.config.cameras.exposure_s
        unsupported = [a for a in done if a.why == "unsupported"]
        assert len(unsupported) == 1 and unsupported[0].camera == 2
        assert "HTTP PNG snapshots" in unsupported[0].describe() and "set the exposure at" in unsupported[0].describe()
        assert not [a for a in control.run(real) if a.camera == 2]
    finally:
        cell.close()


@pytest.fixture
def fanuc_driver():
    """An RMI driver that is never connected: exposure and captures do not need the robot."""
    return FanucRmiRobot(load_robot("fanuc_s420if"), "127.0.0.1", 9, keepalive_s=None)


# -- a night: exposure set at the nominal reading, and again when frames fade ------------------

def rendered_night(tmp_path, peaks: tuple[float, float], points: int = 3):
    path = write_config(tmp_path, sets=1, readings="rendered",
                        lines=[{"points": points, "spacing_mm": -60, "rolls": [0.0]}],
                        identification={"method": "constraint", "params": ["dtheta2", "dtheta3"]},
                        backend={"cell_overrides": {**SMALL, "optics": {"peak_fraction": list(peaks)}}})
    return path


def test_a_night_sets_the_exposure_at_its_nominal_reading_and_logs_it(tmp_path):
    path = rendered_night(tmp_path, (2.5, 0.1))
    with CampaignStore(tmp_path / "c.sqlite") as store:
        run = campaign(path, store)
        summary = run.run()
        events = store.events()
        exposure = [e for e in events if e["kind"] == "exposure"]
        assert summary.sets_done == 1 and len(store.poses()) == 3
        assert exposure and all(e["point"] is None for e in exposure)  # at the nominal reading
        messages = [e["message"] for e in exposure]
        assert any(m.startswith("camera 1: exposure 50 -> ") and "clipped" in m for m in messages), messages
        assert any(m.startswith("camera 2: exposure 50 -> ") and "dim" in m for m in messages), messages
        assert len(exposure) <= 6  # a few frames per camera


def test_frames_that_fade_mid_night_are_re_exposed_and_the_point_retried(tmp_path):
    """The laser dims 40x before point 1 (frames go ``low-contrast``): the night adjusts the
    exposure where the arm stands, retries the point at once and accepts it."""
    path = rendered_night(tmp_path, (0.5, 0.5))
    with CampaignStore(tmp_path / "c.sqlite") as store:
        run = campaign(path, store)
        inner = run._point_with_suspenders

        def dimmed_at_point_1(env, policy, set_id, point, roll):
            if point == 1:
                for camera in (1, 2):
                    run.backend.set_exposure_s(camera, run.backend.exposure_s(camera) / 40)
            return inner(env, policy, set_id, point, roll)

        run._point_with_suspenders = dimmed_at_point_1
        summary = run.run()
        events = store.events()
        kinds = [(e["kind"], e["point"]) for e in events]
        retry = next(e for e in events if e["kind"] == "retry")
        assert retry["point"] == 1 and "low-contrast" in retry["message"] and "exposure adjusted" in retry["message"]
        lengthened = [e for e in events if e["kind"] == "exposure" and e["point"] == 1]
        assert lengthened and all("dim" in e["message"] for e in lengthened), kinds
        # The exposure was the cure for the fading; any pause at point 1 comes after the re-exposed retry
        # and is the vibration gate's: here the re-exposed cross's frames of camera 1 flip between two
        # fits 14 µm (z) and 1 mrad apart, at 320 x 240 and 640 x 480 alike and without floor vibration
        # (cause not found), which the gate refuses; the point is accepted after the pause.
        after_retry = events[events.index(retry):]  # events are in order
        suspends = [e for e in events if e["kind"] == "suspend" and e["point"] == 1]
        assert all(e in after_retry and "vibration gate" in e["message"] for e in suspends), suspends
        assert summary.sets_done == 1 and sorted(p["point"] for p in store.poses()) == [0, 1, 2]


@pytest.mark.parametrize("section, says", [
    ({"target": [0.9, 0.7]}, "target must be [low, high]"),
    ({"target": [0.7, 1.0]}, "high < 0.98"),
    ({"range_s": [0.5, -1.0]}, "range_s must be [shortest, longest]"),
    ({"range_s": [0.0, 0.1]}, "0 < shortest"),
    ({"max_step": 1.0}, "greater than 1"),
    ({"max_frames": 0}, "greater than or equal to 1"),
])
def test_a_bad_exposure_section_is_one_line_naming_it(tmp_path, section, says):
    path = write_config(tmp_path, exposure=section)
    with pytest.raises(ConfigError) as info:
        load_run_config(path)
    message = str(info.value)
    assert "\n" not in message and "run.yaml" in message and "exposure" in message and says in message, message


def test_the_default_exposure_section_keeps_a_campaigns_digest(tmp_path):
    """Campaigns begun before the section existed resume: the default one is not in the digest."""
    (tmp_path / "a").mkdir(), (tmp_path / "b").mkdir(), (tmp_path / "c").mkdir()
    plain, base = load_run_config(write_config(tmp_path / "a"))
    explicit, _ = load_run_config(write_config(tmp_path / "b", exposure={"auto": True, "target": [0.7, 0.9]}))
    other, _ = load_run_config(write_config(tmp_path / "c", exposure={"target": [0.5, 0.8]}))
    assert plain.digest(base) == explicit.digest(base) != other.digest(base)
