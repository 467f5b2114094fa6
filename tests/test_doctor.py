"""``linecal doctor`` against the emulated controllers and replayed camera frames."""

from __future__ import annotations

import dataclasses
import gc
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml

from drivers.fanuc.emulator import RmiEmulator
from drivers.hardware_config import build_backend, load_hardware_config
from drivers.motoman.emulator import HsesEmulator
from drivers.safety import SafeBackend
from drivers.sim.kinematic_backend import KinematicBackend
from linecal_env import load_robot
from linecal_env.optics.cross_image import CrossImageSpec, render_cross
from linecal_env.robot_config import ConfigError
from linecal_env.shipped import shipped_config, shipped_dir
from scheduler import cli

pytestmark = pytest.mark.filterwarnings(
    "error::ResourceWarning", "error::pytest.PytestUnraisableExceptionWarning"
)

Q0 = np.radians([5.0, 15.0, -5.0, 10.0, -30.0, 20.0])
PPD = [1434.3, 1434.3, 1434.3, 910.2, 910.2, 568.9]
SMALL = CrossImageSpec(width=400, height=300, arm_half_length_px=120.0, arm_end_softness_px=8.0,
                       line_sigma_px=2.0, line_sigma_end_px=2.5)


@pytest.fixture(autouse=True)
def collect_garbage():
    yield
    gc.collect()


@pytest.fixture
def linecal():
    """Run ``linecal ARGS`` in-process."""
    return cli.main


@pytest.fixture(scope="module")
def frames(tmp_path_factory) -> Path:
    """Two folders with one rendered cross each (camera 2 mirrored), and one without a cross."""
    root = tmp_path_factory.mktemp("frames")
    for slot, spec in ((1, SMALL), (2, dataclasses.replace(SMALL, mirror=True, angle_deg=3.0))):
        image, _ = render_cross(spec, rng=slot)
        (root / f"cam{slot}").mkdir()
        cv2.imwrite(str(root / f"cam{slot}" / "frame_000.png"), image)
    (root / "dark").mkdir()
    cv2.imwrite(str(root / "dark" / "frame_000.png"), np.full((300, 400), 5, np.uint8))
    return root


CALIBRATION = {"mm_per_px": 0.1, "centre_px": [199.5, 149.5]}
BOX = {"screen1_distance_mm": 500, "screen2_distance_mm": 650}


def write_config(path: Path, robot: dict, cameras: list[dict], safety: dict | None = None) -> Path:
    """A hardware config with the cell's data (box, both calibrations) filled in."""
    cameras = [{**c, "calibration": {**CALIBRATION, "mirror": slot == 2}} for slot, c in enumerate(cameras, start=1)]
    data = {"robot": robot, "cameras": cameras, "box": BOX}
    if safety is not None:
        data["safety"] = safety
    path.write_text(yaml.safe_dump(data))
    return path


def replay(frames: Path, *names: str) -> list[dict]:
    return [{"kind": "replay", "folder": str(frames / n)} for n in names]


@pytest.fixture
def rmi():
    backend = KinematicBackend(load_robot("fanuc_s420if"), Q0)
    with RmiEmulator(backend) as emu:
        yield emu


def fanuc_robot(port: int, **extra) -> dict:
    return {"driver": "fanuc_rmi", "host": "127.0.0.1", "port": port, "model": "fanuc_s420if",
            "timeout_s": 2.0, "keepalive_s": 60, **extra}


def test_doctor_fanuc_all_good(linecal, rmi, frames, tmp_path, capsys):
    config = write_config(tmp_path / "hw.yaml", fanuc_robot(rmi.connect_port), replay(frames, "cam1", "cam2"))
    assert linecal(["doctor", str(config)]) == 0
    out = capsys.readouterr().out
    assert "FANUC Remote Motion Interface (R912), RMI 1.0" in out
    assert "J1     5.000" in out and "differs from the robot config's FK by 0.000 mm" in out
    assert out.count("cross: u ") == 2 and "all checks passed" in out
    assert out.count("exposure: not adjustable from LineCal (camera ") == 2  # replayed frames: said, not a problem
    assert [p for p in rmi.received if "Instruction" in p] == []  # doctor never moves
    assert "FRC_Disconnect" in [p.get("Communication") for p in rmi.received]


def test_doctor_measures_the_rendered_cross(linecal, rmi, frames, tmp_path, capsys):
    config = write_config(tmp_path / "hw.yaml", fanuc_robot(rmi.connect_port), replay(frames, "cam1", "cam2"))
    linecal(["doctor", str(config)])
    line = next(out for out in capsys.readouterr().out.splitlines() if out.strip().startswith("cross:"))
    u = float(line.split("u ")[1].split(" px")[0])
    assert abs(u - (SMALL.width - 1) / 2) < 0.5


def test_doctor_motoman(linecal, frames, tmp_path, capsys):
    text = shipped_config("robots", "motoman_mh180").read_text()
    (tmp_path / "mh180.yaml").write_text(text + f"\npulses_per_degree: {PPD}\n")
    robot = dataclasses.replace(load_robot("motoman_mh180"), pulses_per_degree=np.array(PPD))
    with HsesEmulator(KinematicBackend(robot, Q0)) as hses:
        config = write_config(
            tmp_path / "hw.yaml",
            {"driver": "motoman_hses", "host": "127.0.0.1", "port": hses.port, "model": "mh180.yaml",
             "timeout_s": 0.2},
            replay(frames, "cam1", "cam2"),
        )
        assert linecal(["doctor", str(config)]) == 0
        assert hses.moves_started == 0
    out = capsys.readouterr().out
    assert "Yaskawa High-Speed Ethernet Server" in out and "ready for motion" in out


def test_doctor_motoman_without_pulses_per_degree(linecal, frames, tmp_path, capsys):
    config = write_config(
        tmp_path / "hw.yaml",
        {"driver": "motoman_hses", "host": "127.0.0.1", "port": 10040, "model": "motoman_mh180"},
        replay(frames, "cam1", "cam2"),
    )
    assert linecal(["doctor", str(config), "--skip-cameras"]) == 1
    out = capsys.readouterr().out
    assert "robot.model" in out and "pulses_per_degree" in out


def test_doctor_reports_an_unreachable_controller_without_a_traceback(linecal, frames, tmp_path, capsys):
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    config = write_config(tmp_path / "hw.yaml", fanuc_robot(port), replay(frames, "cam1", "cam2"))
    assert linecal(["doctor", str(config)]) == 1
    captured = capsys.readouterr()
    assert "cannot connect" in captured.out and "option R912" in captured.out
    assert "Traceback" not in captured.out + captured.err
    assert captured.out.count("cross: u ") == 2  # the cameras are still checked


def test_doctor_lists_controller_and_camera_problems(linecal, rmi, frames, tmp_path, capsys):
    rmi.faults.servo_off = True
    config = write_config(tmp_path / "hw.yaml", fanuc_robot(rmi.connect_port),
                          replay(frames, "dark") + [{"kind": "replay", "folder": str(tmp_path / "absent")}])
    assert linecal(["doctor", str(config)]) == 1
    out = capsys.readouterr().out
    assert "controller refuses remote motion: FRC_Initialize: RMIT-007" in out
    assert "controller: servo not ready" in out and "joints [deg]: J1" in out  # reads still work
    assert "camera 1: no cross measured" in out
    assert "camera 2: " in out and "does not exist" in out
    assert "4 problem(s) found" in out


def test_doctor_flags_a_model_that_does_not_match_the_controller(linecal, frames, tmp_path, capsys):
    # the controller runs an MH180; the config claims an S-420iF
    backend = KinematicBackend(load_robot("motoman_mh180"), Q0)
    with RmiEmulator(backend) as emu:
        config = write_config(tmp_path / "hw.yaml", fanuc_robot(emu.connect_port), replay(frames, "cam1", "cam2"))
        assert linecal(["doctor", str(config), "--skip-cameras"]) == 1
    assert "does not match the controller's kinematics" in capsys.readouterr().out


@pytest.mark.parametrize(
    "mutate, where",
    [
        (lambda d: d["robot"].update(driver="kuka"), "robot.driver"),
        (lambda d: d["robot"].update(port=70000), "robot.port"),
        (lambda d: d["robot"].update(retries=3), "retries do not apply to driver fanuc_rmi"),
        (lambda d: d["cameras"].pop(), "cameras"),
        (lambda d: d["cameras"][0].update(kind="webcam"), "cameras.0"),
        (lambda d: d.update(safety={"max_jog_mm": -1}), "safety.max_jog_mm"),
    ],
)
def test_invalid_configs_name_file_and_key(linecal, tmp_path, capsys, mutate, where):
    data = {"robot": fanuc_robot(16001), "cameras": replay(tmp_path, "a", "b")}
    mutate(data)
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(data))
    assert linecal(["doctor", str(path)]) == 2
    err = capsys.readouterr().err
    assert str(path) in err and where in err and "Traceback" not in err


def test_missing_config_file(linecal, tmp_path, capsys):
    assert linecal(["doctor", str(tmp_path / "none.yaml")]) == 2
    assert "cannot read file" in capsys.readouterr().err


@pytest.mark.parametrize("name", ["fanuc_rmi_example.yaml", "motoman_hses_example.yaml", "kuka_kvp_example.yaml",
                                  "abb_rws_example.yaml"])
def test_shipped_examples_are_valid(name):
    hw = load_hardware_config(shipped_dir("hardware") / name)
    assert hw.config.safety.allow_motion is False
    if hw.config.robot.driver != "motoman_hses":
        backend = build_backend(hw)
        assert isinstance(backend, SafeBackend) and backend.envelope.max_jog_mm == 5
        backend.close()
    else:  # the shipped MH180 has no pulses_per_degree: building says what to add
        with pytest.raises(ConfigError, match="pulses_per_degree"):
            build_backend(hw)


def test_a_run_config_is_checked_through_its_hardware_config(linecal, rmi, frames, tmp_path, capsys):
    hardware = write_config(tmp_path / "hw.yaml", fanuc_robot(rmi.connect_port), replay(frames, "cam1", "cam2"))
    run = tmp_path / "night.yaml"
    run.write_text(yaml.safe_dump({"name": "night", "backend": {"kind": "real", "hardware": "hw.yaml"},
                                   "lines": [{"points": 4, "nominal_joints_deg": [5, 15, -5, 10, -30, 20]}],
                                   "clock": "wall", "output": "out"}))
    assert linecal(["doctor", str(run)]) == 0
    out = capsys.readouterr().out
    assert f"run config {run}: checking its hardware config" in out and f"hardware config: {hardware}" in out
    assert "all checks passed" in out
    # the simulator's run config has no hardware to check: one line saying what does
    assert linecal(["doctor", str(shipped_config("runs", "complete-sim"))]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "a run config of the simulated cell" in err[0] and "linecal plan --run-config" in err[0]
