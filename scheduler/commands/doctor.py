"""``linecal doctor CONFIG``: check the robot link and both cameras before a night; moves nothing.

For the hardware file CONFIG (see :mod:`drivers.hardware_config`) it connects to the
controller and prints its protocol and version, its status, the joint angles and how far
the controller's own tool pose is from the robot config's FK of those angles; then it
takes one frame from each camera and measures the laser cross in it (when
:func:`linecal_env.vision.detect.detect_cross` is available), and checks the cell's own
data a night needs (box distances, camera calibrations, nominal pose). Every problem found
is listed with what to check — all of them, also when the file is malformed (the sections
that do validate are still checked); the exit code is 0 when there is none, 1 otherwise, 2
for an invalid config. Nothing is ever commanded to move.
"""

from __future__ import annotations

import argparse
import importlib
from dataclasses import dataclass, field

import numpy as np

from drivers.hardware_config import (
    LoadedHardware,
    build_camera,
    build_robot_driver,
    cell_data_problems,
    inspect_hardware_config,
)
from drivers.tool_jog import pose_difference
from linecal_env.backend import BackendError, ExposureUnsupported, RobotFaultError
from linecal_env.config_base import ConfigError
from scheduler.errors import CliError

# Beyond this the robot config does not describe the controller's kinematics/tool/frame.
FK_MISMATCH_MM = 1.0
FK_MISMATCH_DEG = 0.1


@dataclass
class Findings:
    problems: list[str] = field(default_factory=list)

    def problem(self, text: str) -> None:
        self.problems.append(text)
        print(f"  PROBLEM: {text}")


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "doctor", help="check the robot controller and cameras of a hardware config (no motion)"
    )
    parser.add_argument("config", help="hardware YAML file (see configs/hardware/), or a run config driving one")
    parser.add_argument("--skip-cameras", action="store_true", help="check the robot only")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    config = _hardware_of_run_config(args.config)
    try:
        hw, invalid = inspect_hardware_config(config)
    except ConfigError as exc:
        raise CliError(str(exc), code=2) from None
    findings = Findings()
    print(f"hardware config: {hw.path}")
    for problem in invalid:
        findings.problem(problem)
    _print_safety(hw)
    if hw.config.robot is not None:
        _check_robot(hw, findings)
    _check_cell_data(hw, findings)
    if not args.skip_cameras:
        detect = _cross_detector()
        for slot in (1, 2):
            if hw.config.cameras[slot - 1] is not None:
                _check_camera(hw, slot, detect, findings)
    if invalid:
        print(f"{len(findings.problems)} problem(s) found:")
        for p in findings.problems:
            print(f"  - {p}")
        raise CliError("; ".join(invalid), code=2)
    if findings.problems:
        print(f"{len(findings.problems)} problem(s) found:")
        for p in findings.problems:
            print(f"  - {p}")
        return 1
    print("all checks passed")
    return 0


def _hardware_of_run_config(path: str) -> str:
    """``path``, or the hardware config a run config at ``path`` drives (printed); a run config of
    the simulator is refused with what checks it instead."""
    from pathlib import Path

    from linecal_env.config_base import read_yaml
    from scheduler.run_config import load_run_config, resolve

    try:
        data = read_yaml(Path(path))
    except (ConfigError, OSError):
        return path  # inspect_hardware_config says what is wrong with it
    if not (isinstance(data, dict) and "lines" in data and "backend" in data):
        return path
    try:
        config, base = load_run_config(path)
    except ConfigError as exc:
        raise CliError(str(exc), code=2) from None
    if config.backend.kind == "sim":
        raise CliError(f"{path}: a run config of the simulated cell: linecal doctor checks a real cell's hardware "
                       f"config (configs/hardware/*.yaml); `linecal plan --run-config {path}` checks the night's "
                       "design", code=2)
    hardware = str(resolve(base, config.backend.hardware_path))
    print(f"run config {Path(path)}: checking its hardware config (backend.hardware)")
    return hardware


def _check_cell_data(hw: LoadedHardware, findings: Findings) -> None:
    """The box, the calibrations and the nominal pose: present, and plausible."""
    for problem in cell_data_problems(hw):
        findings.problem(problem)
    box = hw.config.box
    if box is not None:
        print(f"box: screens at {box.screen1_distance_mm:g} and {box.screen2_distance_mm:g} mm along the beam"
              + (f", splitter at {box.splitter_distance_mm:g} mm" if box.splitter_distance_mm is not None else ""))
        if box.nominal_joints_deg is None:
            print("  nominal pose: not given (teach it: see drivers/hardware_config.py; every run-config line "
                  "must then give nominal_joints_deg)")
        elif hw.config.robot is not None:
            try:
                robot = build_robot_driver(hw).robot
            except ConfigError:
                robot = None  # reported by the robot check
            if robot is not None:
                q = np.radians(box.nominal_joints_deg)
                lo, hi = robot.joint_limits.T
                for j in np.flatnonzero((q < lo) | (q > hi)):
                    findings.problem(f"{hw.path}: box.nominal_joints_deg: J{j + 1} = "
                                     f"{box.nominal_joints_deg[j]:g} deg is "
                                     f"outside the robot's limits [{np.degrees(lo[j]):.1f}, {np.degrees(hi[j]):.1f}]")
    for slot, camera in enumerate(hw.config.cameras, start=1):
        if camera is None or camera.calibration is None:
            continue
        cal = camera.calibration.calibration()
        res = "" if cal.residual_px is None else f", fit residual {cal.residual_px:.3f} px"
        print(f"camera {slot} calibration: {cal.mm_per_px:.6f} mm/px, origin at ({cal.u0:.1f}, {cal.v0:.1f}) px, "
              f"{'mirrored' if cal.mirror else 'not mirrored'}{res}")
        if cal.mirror != (slot == 2):
            findings.problem(
                f"{hw.path}: cameras.{slot - 1}.calibration: camera {slot} is "
                f"{'mirrored' if cal.mirror else 'not mirrored'} but the box's camera {slot} "
                f"{'sees its screen via the splitter (mirrored)' if slot == 2 else 'sees its screen directly'}"
                "; recalibrate with the right --camera")


def _print_safety(hw: LoadedHardware) -> None:
    s = hw.config.safety
    motion = "ALLOWED" if s.allow_motion else "off (safety.allow_motion: false)"
    print(f"safety: motion {motion}; max jog {s.max_jog_mm:g} mm / {s.max_jog_deg:g} deg, joint margin "
          f"{s.joint_margin_deg:g} deg, override cap {s.max_speed_override_percent} %")


def _hint(exc: BackendError, hw: LoadedHardware) -> str:
    """What to check for this failure, as the driver's registry entry says (may be empty)."""
    from drivers.registry import driver

    hint = driver(hw.config.robot.driver).doctor_hint
    return "" if hint is None else hint(exc, hw.config.robot)


def _check_robot(hw: LoadedHardware, findings: Findings) -> None:
    r = hw.config.robot
    print(f"robot: {r.driver} at {r.host}:{r.resolved_port}, model {r.model}")
    try:
        driver = build_robot_driver(hw)
    except ConfigError as exc:
        findings.problem(str(exc))
        return
    try:
        try:
            info = driver.connect()
        except RobotFaultError as exc:
            # linked, but the controller refuses remote motion (servo off, HOLD, mode...):
            # report it and go on reading what can be read
            findings.problem(f"controller refuses remote motion: {exc}")
            info = driver.controller_info()
        print(f"  controller: {info.vendor} {info.protocol}, {info.version}")
        status = driver.status()
        print(f"  status: {'ready for motion' if status.ready else 'NOT ready'}; speed override "
              f"{status.speed_override if status.speed_override is not None else '?'} %")
        for p in status.problems:
            findings.problem(f"controller: {p}")
        q = driver.read_joints()
        print("  joints [deg]: " + "  ".join(f"J{i + 1} {a:9.3f}" for i, a in enumerate(np.degrees(q))))
        print("  (as the box's nominal pose: nominal_joints_deg: [" + ", ".join(f"{a:.3f}" for a in np.degrees(q))
              + "])")
        _check_limits(driver.robot, q, findings)
        controller = driver.read_tool_pose()
        model = driver.robot.fk(q)
        mm, rad = pose_difference(controller, model)
        xyz = controller[:3, 3]
        print(f"  controller tool pose: ({xyz[0]:.3f}, {xyz[1]:.3f}, {xyz[2]:.3f}) mm; differs from the "
              f"robot config's FK by {mm:.3f} mm / {np.degrees(rad):.4f} deg")
        if mm > FK_MISMATCH_MM or np.degrees(rad) > FK_MISMATCH_DEG:
            findings.problem(
                f"the controller's tool pose is {mm:.2f} mm / {np.degrees(rad):.3f} deg from the model's FK: "
                f"the robot config ({r.model}) does not match the controller's kinematics, or the UTool/UFrame "
                "(tool number) differ from the config's tool and base frame"
            )
    except BackendError as exc:
        findings.problem(f"robot: {exc}{_hint(exc, hw)}")
    finally:
        try:
            driver.close()
        except BackendError as exc:
            print(f"  (closing the link failed: {exc})")


def _check_limits(robot, q: np.ndarray, findings: Findings) -> None:
    lo, hi = robot.joint_limits.T
    for j in np.flatnonzero((q < lo) | (q > hi)):
        findings.problem(f"joint {j + 1} reads {np.degrees(q[j]):.3f} deg, outside the robot config's limits "
                         f"[{np.degrees(lo[j]):.1f}, {np.degrees(hi[j]):.1f}] deg (wrong model or joint signs?)")


def _cross_detector():
    """linecal_env.vision.detect.detect_cross, or None when the vision package lacks it."""
    try:
        module = importlib.import_module("linecal_env.vision.detect")
    except ImportError:
        return None
    return getattr(module, "detect_cross", None)


def _check_camera(hw: LoadedHardware, slot: int, detect, findings: Findings) -> None:
    camera = build_camera(hw, slot)
    print(f"camera {slot}: {camera.description}")
    try:
        try:
            frame = camera.grab()
        except BackendError as exc:
            findings.problem(f"camera {slot}: {exc}")
            return
        image = frame.image
        if image is None:
            findings.problem(f"camera {slot}: the frame has no image")
            return
        print(f"  frame: {image.shape[1]}x{image.shape[0]} px, {image.dtype}, DN "
              f"{int(image.min())}..{int(image.max())}")
        try:
            print(f"  exposure: {1e3 * camera.exposure_s():.4g} ms (auto-exposure adjusts it)")
        except ExposureUnsupported as exc:  # a fact about the camera, not a problem
            print(f"  exposure: not adjustable from LineCal ({exc})")
        calibration = hw.config.cameras[slot - 1].calibration
        if calibration is not None:
            cal = calibration.calibration()
            if not (0 <= cal.u0 <= image.shape[1] - 1 and 0 <= cal.v0 <= image.shape[0] - 1):
                findings.problem(
                    f"{hw.path}: cameras.{slot - 1}.calibration: its screen origin ({cal.u0:.1f}, "
                    f"{cal.v0:.1f}) px lies "
                    f"outside the camera's {image.shape[1]}x{image.shape[0]} frames: calibrated at another resolution? "
                    "recalibrate with linecal cameras calibrate")
        if detect is None:
            print("  cross detection: unavailable (linecal_env.vision has no detect_cross)")
            return
        try:
            cross = detect(image)
        except ValueError as exc:  # DetectionError and its reasons are ValueErrors
            findings.problem(f"camera {slot}: no cross measured: {type(exc).__name__}: {exc}")
            return
        print(f"  cross: u {cross.u:.2f} px, v {cross.v:.2f} px, angle {cross.angle_deg:.3f} deg "
              f"(sigma {cross.sigma_u:.3f} / {cross.sigma_v:.3f} px, {cross.sigma_angle_deg:.4f} deg, "
              f"SNR {cross.peak_snr:.0f})" + (f", cores clipped on {100 * cross.saturated_fraction:.0f} % of the "
                                             "cross-sections" if getattr(cross, "saturated", False) else ""))
    finally:
        camera.close()
