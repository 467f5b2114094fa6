"""Export of a result: corrected robot YAML round trip, held parameters, joint-zero corrections, result files."""

from __future__ import annotations

import json
import math
import xml.etree.ElementTree as ET

import numpy as np
import pytest
import yaml
from calibration_helpers import TYPICAL_ESTIMATES, TYPICAL_HELD, write_result
from conftest import random_joints

from linecal_env import ConfigError, KinematicErrors, load_robot
from linecal_env.calibration import (
    IdentifiedParameters,
    ResultFileError,
    build_export,
    correct_robot,
    joint_zero_corrections,
    load_result_json,
)
from linecal_env.identification import IdealDataSpec, LaserLine, generate, identify
from linecal_env.robot_config import load_robot_config
from linecal_env.shipped import shipped_config
from linecal_env.thesis_scenario import table_4_2_errors


def export_to(tmp_path, robot_name_or_path, result_path):
    config = load_robot_config(robot_name_or_path)
    bundle = build_export(config, load_result_json(result_path), tmp_path / "out")
    bundle.write()
    return bundle


def test_export_reloads_into_the_corrected_model(tmp_path, robot):
    result = write_result(tmp_path / "r.json", robot.name, TYPICAL_ESTIMATES, TYPICAL_HELD)
    bundle = export_to(tmp_path, robot.name, result)
    reloaded = load_robot(bundle.robot_yaml)
    expected = robot.with_errors(KinematicErrors.from_config({n: v for n, (v, _) in TYPICAL_ESTIMATES.items()}))
    q = random_joints(robot, 30, seed=4)
    np.testing.assert_allclose(reloaded.fk(q), expected.fk(q), atol=1e-9)
    np.testing.assert_allclose(reloaded.laser_pose(q), expected.laser_pose(q), atol=1e-9)
    # The controller's model is unchanged: same nominal table, limits, signs, coupling, tool.
    nominal = reloaded.nominal()
    for key in ("alpha", "a", "theta", "d", "joint_limits", "joint_signs", "tool"):
        np.testing.assert_allclose(getattr(nominal, key), getattr(robot, key), atol=1e-12, err_msg=key)
    assert nominal.coupling == robot.coupling
    record = load_robot_config(bundle.robot_yaml).calibration
    assert record.method == "constraint" and record.data == "test data: 3 lines x 4 rolls"
    assert record.result_file == str(result)
    for name, (value, std) in TYPICAL_ESTIMATES.items():
        entry = record.parameters[name]
        assert entry.status == "identified" and entry.value == pytest.approx(value) and entry.std == pytest.approx(std)
    for name in TYPICAL_HELD:
        entry = record.parameters[name]
        assert entry.status == "held" and entry.value == 0.0 and entry.std is None and "unchanged" in entry.note
    assert "dd1" in record.not_estimated and "dtheta2" not in record.not_estimated
    urdf = ET.fromstring(bundle.files[bundle.robot_yaml.with_suffix(".urdf")])
    assert len([j for j in urdf.iter("joint") if j.get("type") != "fixed"]) == 6


def test_held_parameters_keep_their_prior_values(tmp_path):
    data = yaml.safe_load(shipped_config("robots", "motoman_mh180").read_text())
    data["errors"] = {"dtheta1": 0.05, "dd4": 0.1, "dtheta2": 0.1}
    start = tmp_path / "prior.yaml"
    start.write_text(yaml.safe_dump(data))
    result = write_result(tmp_path / "r.json", "motoman_mh180", {"dtheta2": (0.2, 0.01)},
                          {"dtheta1": "base", "dd4": "scale"})
    bundle = export_to(tmp_path, start, result)
    errors = load_robot(bundle.robot_yaml).errors.to_config()
    assert errors["dtheta1"] == pytest.approx(0.05) and errors["dd4"] == pytest.approx(0.1)
    assert errors["dtheta2"] == pytest.approx(0.3)
    record = load_robot_config(bundle.robot_yaml).calibration
    assert record.parameters["dtheta2"].change == pytest.approx(0.2)
    assert record.parameters["dtheta1"].status == "held" and record.parameters["dtheta1"].value == pytest.approx(0.05)
    assert bundle.corrected.change("dd4").change == 0.0


def test_a_record_that_disagrees_with_the_errors_is_rejected(tmp_path):
    result = write_result(tmp_path / "r.json", "motoman_mh180", TYPICAL_ESTIMATES, TYPICAL_HELD)
    bundle = export_to(tmp_path, "motoman_mh180", result)
    data = yaml.safe_load(bundle.robot_yaml.read_text())
    data["errors"]["dtheta2"] = 0.5
    bundle.robot_yaml.write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError, match=r"calibration\.parameters\.dtheta2\.value"):
        load_robot(bundle.robot_yaml)


def test_a_result_for_another_robot_is_refused(tmp_path):
    result = write_result(tmp_path / "r.json", "fanuc_s420if", TYPICAL_ESTIMATES)
    with pytest.raises(ValueError, match="fanuc_s420if.*not 'motoman_mh180'"):
        correct_robot(load_robot("motoman_mh180"), load_result_json(result))


def test_joint_zero_corrections_let_the_nominal_controller_see_the_true_angles(tmp_path, robot):
    rng = np.random.default_rng(3)
    dtheta = {f"dtheta{i}": float(v) for i, v in zip(range(1, 7), rng.uniform(-0.5, 0.5, 6))}
    result = write_result(tmp_path / "r.json", robot.name, {n: (v, 0.001) for n, v in dtheta.items()})
    corrected = correct_robot(robot, load_result_json(result))
    delta = np.radians(joint_zero_corrections(corrected).degrees())
    q = random_joints(robot, 20, seed=5, margin=0.1)
    # Reporting q + delta makes the nominal model put the tool where the true arm is.
    np.testing.assert_allclose(robot.fk(q + delta), corrected.model.fk(q), atol=1e-9)
    if robot.coupling == "fanuc_j2j3":
        s = robot.joint_signs
        assert math.degrees(delta[2]) == pytest.approx(dtheta["dtheta3"] / s[2] - dtheta["dtheta2"] / s[1])
        assert abs(math.degrees(delta[2]) - dtheta["dtheta3"] / s[2]) > 0.01  # the coupling matters


def test_joint_zero_std_follows_the_coupling_and_correlation(tmp_path):
    fanuc = load_robot("fanuc_s420if")
    result = write_result(
        tmp_path / "r.json", fanuc.name, {"dtheta2": (0.3, 0.01), "dtheta3": (0.8, 0.02)}, {"dtheta1": "base"},
        correlation={("dtheta2", "dtheta3"): -0.5},
    )
    zeros = joint_zero_corrections(correct_robot(fanuc, load_result_json(result)))
    j2, j3 = zeros.axes[1], zeros.axes[2]
    # J3 = -(dtheta3) - dtheta2 for this robot's signs: var = 0.02² + 0.01² + 2(-0.5)(0.01)(0.02).
    assert j3.std_deg == pytest.approx(math.sqrt(0.02**2 + 0.01**2 - 0.5 * 2 * 0.01 * 0.02))
    assert j2.std_deg == pytest.approx(0.01) and j2.status == "identified"
    assert zeros.axes[0].status == "held" and zeros.axes[0].degrees == 0.0 and math.isnan(zeros.axes[0].std_deg)
    assert zeros.axes[3].status == "not estimated"


def test_pulses_come_from_pulses_per_degree_or_the_output_says_how_to_add_them(tmp_path):
    result = write_result(tmp_path / "r.json", "motoman_mh180", {"dtheta2": (0.25, 0.01)})
    without = joint_zero_corrections(correct_robot(load_robot("motoman_mh180"), load_result_json(result)))
    assert all(a.pulses is None for a in without.axes)
    assert "pulses_per_degree" in without.pulses_note and "pulses_per_degree" in without.to_csv()
    data = yaml.safe_load(shipped_config("robots", "motoman_mh180").read_text())
    data["pulses_per_degree"] = [1000.0, 1200.0, 1100.0, 800.0, 800.0, 500.0]
    path = tmp_path / "mh180_pulses.yaml"
    path.write_text(yaml.safe_dump(data))
    bundle = export_to(tmp_path, path, result)
    axis2 = bundle.joint_zero.axes[1]
    assert axis2.pulses == pytest.approx(0.25 * 1200.0) and axis2.std_pulses == pytest.approx(0.01 * 1200.0)
    assert bundle.joint_zero.pulses_note == ""
    assert load_robot(bundle.robot_yaml).pulses_per_degree.tolist() == data["pulses_per_degree"]


@pytest.mark.parametrize(
    "text, message",
    [
        ("{not json", "not valid JSON"),
        ("[]", "JSON object"),
        ('{"method": "constraint"}', "estimates: missing"),
        ('{"estimates": {"dtheta9": {"value": 1, "std": 0, "unit": "deg"}}}', "estimates.dtheta9: unknown parameter"),
        ('{"estimates": {"dtheta2": {"value": 1, "std": 0, "unit": "mm"}}}', "estimates.dtheta2.unit"),
        ('{"estimates": {"dtheta2": {"value": null, "std": 0, "unit": "deg"}}}', "estimates.dtheta2.value"),
        ('{"estimates": {"dtheta2": {"value": 1, "std": 0, "unit": "deg"}}, "fixed": ["dtheta2"]}',
         "both estimated and fixed"),
    ],
)
def test_bad_result_files_name_the_file_and_key(tmp_path, text, message):
    path = tmp_path / "bad.json"
    path.write_text(text)
    with pytest.raises(ResultFileError, match=message) as info:
        load_result_json(path)
    assert str(path) in str(info.value)


def test_a_real_identification_result_exports(tmp_path):
    """The writer's schema (IdentificationResult.write_json) and the reader's agree."""
    robot = load_robot("motoman_mh180")
    true = robot.with_errors(table_4_2_errors())
    q0 = np.radians([10, 25, -5, 20, -35, 0])
    data = generate(true, IdealDataSpec(LaserLine(true.laser_pose(q0), 600.0), points=12, q_start=q0))
    result = identify(robot, data)
    result.write_json(tmp_path / "r.json")
    loaded = load_result_json(tmp_path / "r.json")
    direct = IdentifiedParameters.from_result(result)
    assert loaded.names == result.names and loaded.held == result.fixed == direct.held
    np.testing.assert_allclose(loaded.values, result.values, rtol=1e-12)
    bundle = export_to(tmp_path, "motoman_mh180", tmp_path / "r.json")
    record = load_robot_config(bundle.robot_yaml).calibration
    assert {n for n, e in record.parameters.items() if e.status == "held"} == set(result.fixed)
    assert "includes" in record.parameters["dtheta6"].note  # dtheta6 absorbs laser_rz on this design
    doc = json.loads((tmp_path / "r.json").read_text())
    assert record.data == doc["data"]
    # ... so J6's correction is the combination, never J6's zero alone, and its std holds laser_rz's prior
    j6 = joint_zero_corrections(correct_robot(robot, loaded)).axes[5]
    assert j6.status == "combination" and "laser_rz" in j6.note and "not J6's zero alone" in j6.note
    assert j6.std_deg > 0.29  # the 0.3 deg prior of the laser's angle about J6
    assert result.noise_std[result.names.index("dtheta6")] < 1e-3 * result.std_of("dtheta6")  # noise-free data


def test_output_files_are_all_or_nothing(tmp_path):
    from linecal_env.atomic_files import write_files_atomically

    (tmp_path / "a_file").write_text("x")
    with pytest.raises(NotADirectoryError):
        write_files_atomically({tmp_path / "new" / "ok.txt": "1", tmp_path / "a_file" / "inner.txt": "2"})
    assert not (tmp_path / "new").exists()
    with pytest.raises(TypeError):
        write_files_atomically({tmp_path / "one.txt": "1", tmp_path / "two.txt": 2})  # not text or bytes
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a_file"]
    write_files_atomically({tmp_path / "one.txt": "1", tmp_path / "two.bin": b"2"})
    assert (tmp_path / "one.txt").read_text() == "1" and (tmp_path / "two.bin").read_bytes() == b"2"


def test_written_files_get_a_plain_files_permissions_and_replaced_ones_keep_theirs(tmp_path):
    """Not the temp file's private 0600: a report served by a web server, a calibrated URDF on a
    shared folder must stay readable as a plain ``open()`` would have left them."""
    import os
    import stat

    from linecal_env.atomic_files import write_json_document, write_text_atomically

    umask = os.umask(0o027)
    try:
        write_json_document({"a": 1}, tmp_path / "new.json")
        (tmp_path / "kept.txt").write_text("old")
        os.chmod(tmp_path / "kept.txt", 0o604)
        write_text_atomically(tmp_path / "kept.txt", "new")
    finally:
        os.umask(umask)
    assert stat.S_IMODE((tmp_path / "new.json").stat().st_mode) == 0o640
    assert stat.S_IMODE((tmp_path / "kept.txt").stat().st_mode) == 0o604
    assert (tmp_path / "kept.txt").read_text() == "new"
