"""Cameras: replay of real PNG/TIFF files, OpenCV capture of an image sequence, GenICam
through a stand-in for the Harvesters API (the real package is an optional extra)."""

from __future__ import annotations

import sys
import types
from pathlib import Path

import cv2
import numpy as np
import pytest

from drivers.cameras import (
    CameraUnavailableError,
    FrameUnreadableError,
    GenICamCamera,
    HttpPngCamera,
    OpenCVCamera,
    ReplayCamera,
    ReplayExhausted,
    exposure_from_property,
    exposure_property,
)
from linecal_env.backend import CameraFrame, CameraTimeoutError, ExposureUnsupported


def write_frames(folder, count=3, dtype=np.uint8, suffix=".png"):
    folder.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(0)
    top = 255 if dtype == np.uint8 else 4095
    images = []
    for k in range(count):
        image = rng.integers(0, top, (24, 32)).astype(dtype)
        image[0, 0] = k  # tells the frames apart
        assert cv2.imwrite(str(folder / f"frame_{k:03d}{suffix}"), image)
        images.append(image)
    return images


# -- replay -------------------------------------------------------------------------------
def test_replay_returns_the_files_in_sorted_order(tmp_path):
    images = write_frames(tmp_path / "cam1")
    (tmp_path / "cam1" / "notes.txt").write_text("not a frame")
    camera = ReplayCamera(1, tmp_path / "cam1")
    frames = [camera.grab() for _ in range(3)]
    for frame, image in zip(frames, images):
        assert isinstance(frame, CameraFrame) and frame.camera == 1
        np.testing.assert_array_equal(frame.image, image)
    assert [f.info["index"] for f in frames] == [0, 1, 2]
    assert frames[0].time <= frames[1].time <= frames[2].time
    with pytest.raises(ReplayExhausted, match="all 3 frames"):
        camera.grab()


def test_replay_keeps_16_bit_tiff_data(tmp_path):
    images = write_frames(tmp_path / "cam2", count=2, dtype=np.uint16, suffix=".tif")
    camera = ReplayCamera(2, tmp_path / "cam2", loop=True)
    grabbed = [camera.grab() for _ in range(3)]
    assert grabbed[0].image.dtype == np.uint16
    np.testing.assert_array_equal(grabbed[2].image, images[0])  # looped back to the first


def test_replay_pattern_selects_files(tmp_path):
    write_frames(tmp_path / "night")
    camera = ReplayCamera(1, tmp_path / "night", pattern="frame_001*")
    assert [p.name for p in camera.files] == ["frame_001.png"]


def test_replay_of_a_missing_or_empty_folder(tmp_path):
    with pytest.raises(CameraUnavailableError, match="does not exist"):
        ReplayCamera(1, tmp_path / "nowhere").grab()
    (tmp_path / "empty").mkdir()
    with pytest.raises(CameraUnavailableError, match="no PNG/TIFF"):
        ReplayCamera(1, tmp_path / "empty").grab()


def test_replay_of_a_corrupt_file(tmp_path):
    (tmp_path / "bad").mkdir()
    (tmp_path / "bad" / "a.png").write_bytes(b"\x89PNG\r\n\x1a\n truncated")
    with pytest.raises(FrameUnreadableError, match="a.png"):
        ReplayCamera(1, tmp_path / "bad").grab()


def test_camera_slot_must_be_1_or_2(tmp_path):
    with pytest.raises(ValueError, match="slot"):
        ReplayCamera(3, tmp_path)


# -- OpenCV -------------------------------------------------------------------------------
def test_opencv_capture_of_an_image_sequence_is_mono(tmp_path):
    folder = tmp_path / "seq"
    folder.mkdir()
    for k in range(2):
        colour = np.zeros((20, 30, 3), np.uint8)
        colour[..., 1] = 100 + k  # green
        cv2.imwrite(str(folder / f"img_{k:02d}.png"), colour)
    with OpenCVCamera(2, str(folder / "img_%02d.png")) as camera:
        frame = camera.grab()
    assert frame.camera == 2 and frame.image.ndim == 2 and frame.image.dtype == np.uint8
    assert abs(int(frame.image[5, 5]) - round(0.587 * 100)) <= 1  # luma of pure green


def test_opencv_device_that_does_not_open(tmp_path):
    with pytest.raises(CameraUnavailableError, match="cannot open"):
        OpenCVCamera(1, str(tmp_path / "missing_%02d.png")).grab()


# -- GenICam through a stand-in Harvesters ------------------------------------------------
class _Node:
    """One GenICam feature of a fake device: ``value`` (recorded in the device's events when
    set), ``symbolics`` where the device states an enumeration's entries, ``execute()`` for a
    command (TriggerSoftware exposes one frame while triggered and acquiring)."""

    def __init__(self, node_map, name):
        self._map, self._name = node_map, name

    @property
    def value(self):
        return self._map.values.get(self._name)

    @value.setter
    def value(self, v):
        self._map.values[self._name] = v
        self._map.fake.events.append((self._map.serial, self._name, v))

    @property
    def symbolics(self):
        if self._name not in self._map.symbolics:
            raise AttributeError(f"{self._name} lists no entries")
        return self._map.symbolics[self._name]

    def execute(self):
        self._map.fake.events.append((self._map.serial, self._name, "execute"))
        if self._name == "TriggerSoftware":
            if (self._map.values.get("TriggerMode"), self._map.values.get("TriggerSource")) != ("On", "Software"):
                raise RuntimeError("AccessException: TriggerSoftware is not writable (no software trigger)")
            self._map.acquirer.expose()


class _NodeMap:
    """A fake device's features (kept across opens, as a camera keeps its settings)."""

    def __init__(self, fake, serial, symbolics=None):
        self.fake, self.serial = fake, serial
        self.values, self.order = {}, []
        self.symbolics = symbolics or {}
        self.acquirer = None

    def __getattr__(self, name):
        self.order.append(name)
        return _Node(self, name)


class _Buffer:
    """A fetched buffer; ``image[0, 0]`` is the number of the exposure (0: a free-run frame)."""

    def __init__(self, number, w=8, h=6):
        data = (np.arange(w * h) * 70).astype(np.uint16)  # 12-bit values in 16-bit words
        data[0] = number
        self.number = number
        component = types.SimpleNamespace(data=data, width=w, height=h)
        self.payload = types.SimpleNamespace(components=[component])
        self.queued = False

    def queue(self):
        self.queued = True

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.queue()
        return False


class TimeoutException(Exception):
    pass


class _Acquirer:
    """A fake ImageAcquirer: free-running it always has a frame; triggered (TriggerMode On)
    it has a buffer only for a TriggerSoftware executed while started, so a grab that forgot
    the trigger times out."""

    def __init__(self, fake, node_map):
        self.fake, self.node_map = fake, node_map
        node_map.acquirer = self
        self.remote_device = types.SimpleNamespace(node_map=node_map)
        self.started = self.destroyed = False
        self.delivered = []  # exposure numbers whose buffers wait in the queue

    def _log(self, what):
        self.fake.events.append((self.node_map.serial, what))

    def start(self):
        self._log("start")
        self.started = True
        self.delivered.clear()

    def stop(self):
        self._log("stop")
        self.started = False

    def destroy(self):
        self.destroyed = True

    def expose(self):
        if self.started:  # a trigger while not acquiring is ignored, as by a real camera
            self.fake.exposures += 1
            self.delivered.append(self.fake.exposures)

    def fetch(self, timeout):
        self._log("fetch")
        serial = self.node_map.serial
        if self.fake.timeout or serial in self.fake.late:
            raise TimeoutException("no buffer")  # a late buffer stays queued
        if self.node_map.values.get("TriggerMode") == "On":
            if not self.delivered:
                raise TimeoutException("no buffer: no exposure was triggered")
            return _Buffer(self.delivered.pop(0))
        return _Buffer(0)

    def try_fetch(self, *, timeout=0.0):
        self._log("try_fetch")
        return _Buffer(self.delivered.pop(0)) if self.delivered else None


class FakeHarvesters:
    """Just the Harvesters >= 1.4 surface GenICamCamera uses; one node map per device
    (``node_maps``, by serial number), ``node_map``/``acquirer``: the last opened device's;
    ``events``: (serial, feature, value) sets, (serial, command, "execute") and (serial,
    acquirer call) in the order they happened."""

    def __init__(self, serials):
        self.serials = serials
        self.node_maps = {}
        self.node_map = None
        self.acquirer = None
        self.files, self.created, self.timeout, self.reset_called = [], [], False, False
        self.late = set()  # serials whose buffers come only after the fetch timed out
        self.events, self.exposures = [], 0
        fake = self

        class Harvester:
            def add_file(self, path):
                fake.files.append(path)

            def update(self):
                pass

            @property
            def device_info_list(self):
                return [types.SimpleNamespace(serial_number=s) for s in fake.serials]

            def create(self, key):
                fake.created.append(key)
                serial = fake.serials[0] if key == 0 else key["serial_number"]
                fake.node_map = fake.node_maps.setdefault(serial, _NodeMap(fake, serial))
                fake.acquirer = _Acquirer(fake, fake.node_map)
                return fake.acquirer

            def reset(self):
                fake.reset_called = True

        self.module = types.ModuleType("harvesters.core")
        self.module.Harvester = Harvester

    def of(self, serial, *kinds):
        """The events of one device, only those whose second item is in ``kinds`` if given."""
        return [e[1:] for e in self.events if e[0] == serial and (not kinds or e[1] in kinds)]


@pytest.fixture
def fake_harvesters(monkeypatch):
    fake = FakeHarvesters(["4104000001", "4104000002"])
    monkeypatch.setitem(sys.modules, "harvesters", types.ModuleType("harvesters"))
    monkeypatch.setitem(sys.modules, "harvesters.core", fake.module)
    return fake


@pytest.fixture
def cti(tmp_path):
    path = tmp_path / "producer.cti"
    path.write_bytes(b"")
    return path


def test_genicam_without_harvesters_says_how_to_install(monkeypatch, cti):
    monkeypatch.setitem(sys.modules, "harvesters.core", None)  # import fails
    with pytest.raises(CameraUnavailableError, match=r"pip install 'linecal\[genicam\]'"):
        GenICamCamera(1, cti).grab()


def test_genicam_selects_by_serial_and_sets_manual_exposure_and_gain(fake_harvesters, cti):
    camera = GenICamCamera(2, cti, serial_number="4104000002", exposure_us=20000, gain_db=3.0,
                           pixel_format="Mono12")
    frame = camera.grab()
    assert fake_harvesters.files == [str(cti)]
    assert fake_harvesters.created == [{"serial_number": "4104000002"}]
    values, order = fake_harvesters.node_map.values, fake_harvesters.node_map.order
    assert values == {"ExposureAuto": "Off", "ExposureTime": 20000.0, "GainAuto": "Off", "Gain": 3.0,
                      "PixelFormat": "Mono12"}
    assert order.index("ExposureAuto") < order.index("ExposureTime")  # auto off before the manual value
    assert frame.camera == 2 and frame.image.shape == (6, 8) and frame.image.dtype == np.uint16
    assert frame.image.max() == 47 * 70
    camera.close()
    assert fake_harvesters.acquirer.destroyed and fake_harvesters.reset_called
    camera.close()  # twice is safe


def test_genicam_unknown_serial_lists_the_cameras_found(fake_harvesters, cti):
    with pytest.raises(CameraUnavailableError, match=r"4104009999.*'4104000001', '4104000002'"):
        GenICamCamera(1, cti, serial_number="4104009999").grab()
    assert fake_harvesters.reset_called


def test_genicam_timeout(fake_harvesters, cti):
    camera = GenICamCamera(1, cti, timeout_s=0.1)
    camera.open()
    fake_harvesters.timeout = True
    with pytest.raises(CameraTimeoutError, match="no frame in 0.1 s"):
        camera.grab()
    camera.close()


def test_genicam_missing_producer_file(fake_harvesters, tmp_path):
    with pytest.raises(CameraUnavailableError, match="GenTL producer"):
        GenICamCamera(1, tmp_path / "absent.cti").grab()


def test_genicam_rejects_other_pixel_formats(cti):
    with pytest.raises(ValueError, match="Mono8 or Mono12"):
        GenICamCamera(1, cti, pixel_format="BayerRG8")


# -- GenICam software trigger and pairs ----------------------------------------------------
SN1, SN2 = "4104000001", "4104000002"
SETTINGS = ("ExposureAuto", "ExposureTime", "GainAuto", "Gain", "PixelFormat")
TRIGGER_NODES = ("TriggerSelector", "TriggerMode", "TriggerSource")


def test_genicam_free_run_sets_no_trigger_node_and_does_not_pair(fake_harvesters, cti):
    one, two = GenICamCamera(1, cti, serial_number=SN1), GenICamCamera(2, cti, serial_number=SN2)
    assert one.grab().image[0, 0] == 0 and two.grab().image[0, 0] == 0
    one.close()
    two.close()
    for serial in (SN1, SN2):
        assert [e[0] for e in fake_harvesters.of(serial)] == [*SETTINGS, "start", "fetch", "stop"]
        assert not any(name.startswith("Trigger") for name in fake_harvesters.node_maps[serial].order)
    assert one.pair_grabber(two) is None  # no common start: read one after the other
    software = GenICamCamera(2, cti, serial_number=SN2, trigger="software")
    assert one.pair_grabber(software) is None and software.pair_grabber(one) is None
    assert software.pair_grabber(ReplayCamera(1, cti.parent)) is None
    assert "software trigger" in software.description and "trigger" not in one.description
    with pytest.raises(ValueError, match="free_run or software"):
        GenICamCamera(1, cti, trigger="hardware")  # type: ignore[arg-type]


def test_genicam_software_trigger_is_set_up_after_the_settings_and_before_start(fake_harvesters, cti):
    camera = GenICamCamera(1, cti, serial_number=SN1, exposure_us=20000, trigger="software")
    camera.open()
    assert fake_harvesters.of(SN1) == [
        ("ExposureAuto", "Off"), ("ExposureTime", 20000.0), ("GainAuto", "Off"), ("Gain", 0.0),
        ("PixelFormat", "Mono8"),
        ("TriggerSelector", "FrameStart"), ("TriggerMode", "On"), ("TriggerSource", "Software"),
        ("start",)]
    camera.close()
    # the camera keeps its settings: left waiting for triggers, the next free-run open would get no frame
    assert fake_harvesters.of(SN1)[-2:] == [("stop",), ("TriggerMode", "Off")]


def test_genicam_software_grab_triggers_then_fetches(fake_harvesters, cti):
    camera = GenICamCamera(1, cti, serial_number=SN1, trigger="software", timeout_s=0.1)
    frames = [camera.grab() for _ in range(2)]
    assert [int(f.image[0, 0]) for f in frames] == [1, 2]  # each the exposure of its own trigger
    assert fake_harvesters.of(SN1, "TriggerSoftware", "fetch") == [
        ("TriggerSoftware", "execute"), ("fetch",), ("TriggerSoftware", "execute"), ("fetch",)]
    camera._execute_trigger = lambda: None  # type: ignore[method-assign]  # a grab without its trigger
    with pytest.raises(CameraTimeoutError, match="camera 1: no frame in 0.1 s"):
        camera.grab()
    camera.close()


def test_genicam_trigger_selector_is_exposure_start_on_a_camera_without_frame_start(fake_harvesters, cti):
    """IDS peak cameras (the EO-5012's uEye) list ExposureStart, not SFNC's FrameStart."""
    fake_harvesters.node_maps[SN1] = _NodeMap(fake_harvesters, SN1,
                                              {"TriggerSelector": ("ExposureStart", "ExposureEnd")})
    camera = GenICamCamera(1, cti, serial_number=SN1, trigger="software")
    assert camera.grab().image[0, 0] == 1
    assert fake_harvesters.node_maps[SN1].values["TriggerSelector"] == "ExposureStart"
    camera.close()


def test_genicam_refused_trigger_is_camera_unavailable(fake_harvesters, cti):
    camera = GenICamCamera(2, cti, serial_number=SN2, trigger="software")
    camera.open()
    fake_harvesters.node_maps[SN2].values["TriggerMode"] = "Off"  # reset behind LineCal's back
    with pytest.raises(CameraUnavailableError, match="camera 2: TriggerSoftware failed: AccessException"):
        camera.grab()
    camera.close()


@pytest.fixture
def software_pair(fake_harvesters, cti):
    one = GenICamCamera(1, cti, serial_number=SN1, trigger="software", timeout_s=0.1)
    two = GenICamCamera(2, cti, serial_number=SN2, trigger="software", timeout_s=0.1)
    yield one, two
    one.close()
    two.close()


def test_two_software_triggered_genicam_cameras_trigger_both_before_fetching_either(fake_harvesters, software_pair):
    one, two = software_pair
    grab = one.pair_grabber(two)
    assert grab is not None
    first, second = grab()
    calls = [e for e in fake_harvesters.events if e[1] in ("TriggerSoftware", "fetch")]
    assert calls == [(SN1, "TriggerSoftware", "execute"), (SN2, "TriggerSoftware", "execute"),
                     (SN1, "fetch"), (SN2, "fetch")]
    assert (first.camera, second.camera) == (1, 2) and first.time == second.time
    assert first.info["paired"] and second.info["paired"] and first.info["serial_number"] == SN1
    assert (int(first.image[0, 0]), int(second.image[0, 0])) == (1, 2)


@pytest.mark.parametrize("late, slot", [(SN1, 1), (SN2, 2)])
def test_a_timeout_in_the_genicam_pair_names_its_camera_and_its_late_frame_is_dropped(
        fake_harvesters, software_pair, late, slot):
    one, two = software_pair
    grab = one.pair_grabber(two)
    assert grab is not None
    fake_harvesters.late = {late}
    with pytest.raises(CameraTimeoutError, match=rf"camera {slot}: no frame in 0.1 s \(both cameras triggered"):
        grab()
    fake_harvesters.late = set()
    before = len(fake_harvesters.events)
    first, second = grab()  # exposures 3 and 4: the late buffers of 1 and 2 are not taken for them
    assert (int(first.image[0, 0]), int(second.image[0, 0])) == (3, 4)
    calls = [e[:2] for e in fake_harvesters.events[before:]]
    assert calls.index((SN2, "TriggerSoftware")) == calls.index((SN1, "TriggerSoftware")) + 1  # back to back
    assert calls.index((late, "try_fetch")) < calls.index((SN1, "TriggerSoftware"))


def _genicam_hardware(tmp_path, trigger_lines):
    (tmp_path / "producer.cti").write_bytes(b"")
    path = tmp_path / "hw.yaml"
    path.write_text("robot:\n  driver: fanuc_rmi\n  host: 127.0.0.1\n  model: fanuc_s420if\ncameras:\n"
                    f"  - kind: genicam\n    cti: producer.cti\n    serial_number: '{SN1}'\n{trigger_lines[0]}"
                    f"  - kind: genicam\n    cti: producer.cti\n    serial_number: '{SN2}'\n{trigger_lines[1]}")
    return path


def test_a_hardware_config_of_two_software_triggered_genicam_cameras_pairs_them(tmp_path):
    from drivers.hardware_config import build_backend, build_camera, load_hardware_config
    from drivers.real_backend import RealBackend
    from linecal_env.backend import paired_capture

    hw = load_hardware_config(_genicam_hardware(tmp_path, ["    trigger: software\n"] * 2))
    camera = build_camera(hw, 2)
    assert isinstance(camera, GenICamCamera) and camera.trigger == "software" and camera.serial_number == SN2
    backend = build_backend(hw)  # not connected: pairing is known from the config
    try:
        assert isinstance(backend.inner, RealBackend) and backend.inner.pairs_cameras()
        assert paired_capture(backend) is not None
    finally:
        backend.close()
    hw = load_hardware_config(_genicam_hardware(tmp_path, ["    trigger: software\n", ""]))
    assert hw.config.cameras[1].trigger == "free_run"  # the default: today's free-running camera
    backend = build_backend(hw)
    try:
        assert not backend.inner.pairs_cameras() and paired_capture(backend) is None
    finally:
        backend.close()


def test_a_bad_genicam_trigger_is_one_line_naming_file_line_and_key(tmp_path):
    from drivers.hardware_config import load_hardware_config
    from linecal_env.config_base import ConfigError

    path = _genicam_hardware(tmp_path, ["", "    trigger: hardware   # a trigger line\n"])
    with pytest.raises(ConfigError) as info:
        load_hardware_config(path)
    message = str(info.value)
    assert "\n" not in message
    assert message == (f"{path}:12: cameras.1.trigger: Input should be 'free_run' or 'software', "
                       "got 'hardware'")


# -- exposure control -------------------------------------------------------------------------

def write_video(path, frames=3):
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 5.0, (32, 24))
    assert writer.isOpened(), "OpenCV cannot write an MJPG AVI here"
    for k in range(frames):
        writer.write(np.full((24, 32, 3), 40 * k, np.uint8))
    writer.release()
    return path


def test_opencv_exposure_units_convert_seconds_both_ways():
    assert exposure_property(0.01, "v4l2") == pytest.approx(100.0)  # 100 us steps
    assert exposure_property(1 / 32, "dshow") == pytest.approx(-5.0)  # log2 seconds
    for units in ("v4l2", "dshow"):
        assert exposure_from_property(exposure_property(0.0123, units), units) == pytest.approx(0.0123)
    with pytest.raises(ValueError, match="positive and finite"):
        exposure_property(0.0, "v4l2")


def test_opencv_exposure_is_requested_on_the_capture_and_a_refusal_is_reported(tmp_path):
    """A video file is a real VideoCapture whose backend has no exposure: the request for
    CAP_PROP_EXPOSURE (10 ms = 100 V4L2 steps) reaches it and its refusal comes back as
    ExposureUnsupported, never as a silently ignored setting."""
    video = write_video(tmp_path / "night.avi")
    with OpenCVCamera(1, str(video), exposure_units="v4l2") as camera:
        assert camera.grab().image.shape == (24, 32)
        with pytest.raises(ExposureUnsupported, match=r"refused CAP_PROP_EXPOSURE = 100 \(10 ms, v4l2 units\)"):
            camera.set_exposure_s(0.01)
        with pytest.raises(ExposureUnsupported, match="reports no CAP_PROP_EXPOSURE"):
            camera.exposure_s()
    with OpenCVCamera(1, str(video)) as camera, pytest.raises(ExposureUnsupported, match="give exposure_units"):
        camera.set_exposure_s(0.01)
    with pytest.raises(ValueError, match="v4l2 or dshow"):
        OpenCVCamera(1, str(video), exposure_units="seconds")  # type: ignore[arg-type]


@pytest.mark.skipif(not Path("/dev/video0").exists(), reason="no V4L2 camera (/dev/video0) on this machine")
def test_opencv_sets_and_reads_back_a_v4l2_cameras_exposure():
    with OpenCVCamera(1, 0, exposure_units="v4l2") as camera:
        try:
            applied = camera.set_exposure_s(0.01)
        except ExposureUnsupported as exc:
            pytest.skip(f"this V4L2 device has no settable exposure: {exc}")
        assert applied == pytest.approx(0.01, rel=0.2)
        assert camera.exposure_s() == pytest.approx(applied)


def test_genicam_sets_exposure_time_in_microseconds_and_keeps_it_when_reopened(fake_harvesters, cti):
    camera = GenICamCamera(1, cti, exposure_us=20000)
    assert camera.exposure_s() == pytest.approx(0.02)
    assert camera.set_exposure_s(0.004) == pytest.approx(0.004)
    assert fake_harvesters.node_map.values["ExposureTime"] == pytest.approx(4000.0)
    assert fake_harvesters.node_map.values["ExposureAuto"] == "Off"
    camera.close()
    fake_harvesters.node_map.values.clear()
    camera.grab()  # reopened: configured with the exposure it was last given
    assert fake_harvesters.node_map.values["ExposureTime"] == pytest.approx(4000.0)
    camera.close()


def test_replay_and_http_cameras_say_where_exposure_is_set(tmp_path):
    write_frames(tmp_path / "cam1", count=1)
    with pytest.raises(ExposureUnsupported, match="exposed when they were recorded"):
        ReplayCamera(1, tmp_path / "cam1").set_exposure_s(0.01)
    with pytest.raises(ExposureUnsupported, match="HTTP PNG snapshots .* set the exposure at the frame server"):
        HttpPngCamera(2, "http://127.0.0.1:9/camera/2.png").exposure_s()


# -- both cameras at once (PairedCapture) -------------------------------------------------------
def test_two_opencv_cameras_grab_together_then_retrieve(tmp_path):
    for slot in (1, 2):
        folder = tmp_path / f"seq{slot}"
        folder.mkdir()
        for k in range(3):
            cv2.imwrite(str(folder / f"img_{k:02d}.png"), np.full((12, 16, 3), 40 * slot + k, np.uint8))
    one = OpenCVCamera(1, str(tmp_path / "seq1" / "img_%02d.png"), timeout_s=0.2)
    two = OpenCVCamera(2, str(tmp_path / "seq2" / "img_%02d.png"), timeout_s=0.2)
    grab = one.pair_grabber(two)
    assert grab is not None and one.pair_grabber(ReplayCamera(2, tmp_path)) is None
    try:
        for k in range(3):
            first, second = grab()
            assert (first.camera, second.camera) == (1, 2) and first.time == second.time
            assert abs(int(first.image[0, 0]) - (40 + k)) <= 1 and abs(int(second.image[0, 0]) - (80 + k)) <= 1
        with pytest.raises(CameraTimeoutError, match="grabbed together"):
            grab()  # the sequences are over
    finally:
        one.close()
        two.close()


@pytest.fixture
def paired_frame_server():
    """The simulated cell (cameras triggered together, rendered frames) behind a frame server on 127.0.0.1."""
    from drivers.frame_server import FrameServer
    from drivers.sim.pybullet_cell import PyBulletCell

    cell = PyBulletCell("default", {"cameras": {"width": 160, "height": 120, "simultaneous": True}})
    server = FrameServer(cell).start()
    try:
        yield cell, server
    finally:
        server.stop()
        cell.close()


def test_the_frame_servers_pair_request_exposes_both_cameras_at_once(paired_frame_server):
    import http.client

    cell, server = paired_frame_server
    one, two = HttpPngCamera(1, server.url(1)), HttpPngCamera(2, server.url(2))
    grab = one.pair_grabber(two)
    assert grab is not None
    assert grab.available()  # type: ignore[attr-defined]
    first, second = grab()  # settles, then one exposure of both
    t = cell.time
    first, second = grab()
    frame_s = cell.config.cameras.exposure_s + cell.config.cameras.transfer_s
    assert cell.time == pytest.approx(t + frame_s) and cell.frames == 4 and server.frames_served == 4
    assert (first.camera, second.camera) == (1, 2) and first.info["paired"] and second.info["paired"]
    assert first.info["frame_time"] == second.info["frame_time"]  # one instant's exposure
    assert (first.info["frame_index"], second.info["frame_index"]) == ("3", "4")
    assert first.image.shape == second.image.shape == (120, 160)
    conn = http.client.HTTPConnection("127.0.0.1", server.port, timeout=5)
    try:
        conn.request("GET", "/cameras/pair")
        reply = conn.getresponse()
        body = reply.read()
    finally:
        conn.close()
    n1, n2 = (int(v) for v in reply.getheader("X-Frame-Lengths").split(","))
    assert reply.status == 200 and n1 + n2 == len(body) and body[1:4] == body[n1 + 1:n1 + 4] == b"PNG"
    cell.drop_camera(1)
    with pytest.raises(CameraTimeoutError):
        grab()  # 503: the pair's camera 1 gave no frame


def test_http_cameras_of_two_servers_are_read_at_once(paired_frame_server):
    """HTTP cameras that are not one frame server's two (here: two servers of the cell) are
    read in two threads: both frames come, each from its own request."""
    from drivers.frame_server import FrameServer

    cell, server = paired_frame_server
    with FrameServer(cell) as other:
        grab = HttpPngCamera(1, server.url(1)).pair_grabber(HttpPngCamera(2, other.url(2)))
        assert grab is not None
        first, second = grab()
    assert (first.camera, second.camera, first.info["camera"], second.info["camera"]) == (1, 2, "1", "2")
    assert first.info["paired"] and cell.frames == 2 and server.frames_served == other.frames_served == 1


def test_a_frame_server_whose_cell_reads_the_cameras_in_turn_serves_no_pair():
    import http.client

    from drivers.frame_server import FrameServer
    from drivers.sim.pybullet_cell import PyBulletCell

    cell = PyBulletCell("default", {"cameras": {"width": 160, "height": 120}})
    try:
        with FrameServer(cell) as server:
            grab = HttpPngCamera(1, server.url(1)).pair_grabber(HttpPngCamera(2, server.url(2)))
            assert grab is not None and not grab.available()  # type: ignore[attr-defined]
            conn = http.client.HTTPConnection("127.0.0.1", server.port, timeout=5)
            try:
                conn.request("GET", "/cameras/pair")
                assert conn.getresponse().status == 404
            finally:
                conn.close()
            assert cell.frames == 0
    finally:
        cell.close()
