"""`linecal identify` and `linecal plan` end to end, with real files; no partial JSON on failure."""

from __future__ import annotations

import json

import numpy as np
import pytest

import scheduler.cli as cli
from linecal_env.identification import DataSet, IdealDataSpec, NoiseModel, generate, save_csv
from linecal_env.identification.scenarios import thesis_section_4_1
from linecal_env.shipped import shipped_config


@pytest.fixture(scope="module")
def data_csv(tmp_path_factory):
    sc = thesis_section_4_1(points=30)
    rng = np.random.default_rng(0)
    noise = NoiseModel().reading_sigmas()
    parts = [generate(sc.true_robot, IdealDataSpec(sc.line, sc.points, reading_noise=noise, set_id=k), rng)
             for k in range(2)]
    path = tmp_path_factory.mktemp("data") / "poses.csv"
    save_csv(DataSet.concatenate(parts), path)
    return path, sc


def _one_line_error(capsys) -> str:
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "Traceback" not in err
    return err


def test_identify_prints_the_table_and_writes_json(data_csv, tmp_path, capsys):
    path, sc = data_csv
    out = tmp_path / "result.json"
    code = cli.main(["identify", str(path), "--robot", "fanuc_s420if", "--params", "thesis,laser_rx",
                     "--per-set", "--json", str(out)])
    assert code == 0
    text = capsys.readouterr().out
    assert "name" in text and "status" in text and "dtheta2" in text
    result = json.loads(out.read_text())
    for key in ("method", "estimates", "fixed", "condition_number", "rms_residual", "sets"):
        assert key in result
    assert result["method"] == "constraint"
    entry = result["estimates"]["dtheta3"]
    assert set(entry) >= {"value", "std", "unit"} and entry["unit"] == "deg"
    assert entry["value"] == pytest.approx(0.8, abs=10 * entry["std"] + 1e-3)  # degrees, Table 4.2
    assert [s["set"] for s in result["sets"]] == [0, 1]
    assert result["multi_set"]["accepted"] == [0, 1]
    assert list(tmp_path.iterdir()) == [out]  # no temp file left


def test_identify_all_parameters_lists_the_held_ones(data_csv, tmp_path, capsys):
    path, _ = data_csv
    out = tmp_path / "all.json"
    assert cli.main(["identify", str(path), "--robot", "fanuc_s420if", "--json", str(out)]) == 0
    result = json.loads(out.read_text())
    assert "dtheta1" in result["fixed"] and "dtheta1" not in result["estimates"]
    assert "dtheta1" in result["fixed_reasons"]
    assert "held" in capsys.readouterr().out


def test_identify_takes_a_robot_yaml_path(data_csv, capsys):
    path, _ = data_csv
    robot = str(shipped_config("robots", "fanuc_s420if"))
    assert cli.main(["identify", str(path), "--robot", robot, "--params", "thesis"]) == 0
    assert "fanuc_s420if" in capsys.readouterr().out


def test_identify_thesis_method(data_csv, capsys):
    path, _ = data_csv
    assert cli.main(["identify", str(path), "--robot", "fanuc_s420if", "--method", "thesis"]) == 0
    assert "psi, unweighted" in capsys.readouterr().out


@pytest.mark.parametrize(
    "content, expected",
    [
        ("q1,q2,q3,q4,q5\n1,2,3,4,5\n", "row 1, column 'q6': missing"),
        ("q1,q2,q3,q4,q5,q6\n1,2,3,4,5,6\n1,2,x,4,5,6\n", "row 3, column 'q3': 'x' is not a number"),
        ("q1,q2,q3,q4,q5,q6\n1,20,3,4,5,6\n1,20,3,4,5,6\n", "too few"),
    ],
)
def test_identify_bad_data_fails_cleanly_without_json(tmp_path, capsys, content, expected):
    bad = tmp_path / "bad.csv"
    bad.write_text(content)
    out = tmp_path / "out.json"
    code = cli.main(["identify", str(bad), "--robot", "fanuc_s420if", "--json", str(out)])
    assert code != 0
    message = _one_line_error(capsys)
    assert message.startswith("linecal identify: error:") and expected in message
    assert not out.exists()


def test_identify_bad_options_fail_cleanly(data_csv, capsys):
    path, _ = data_csv
    for args, expected in (
        (["--robot", "no_such_robot"], "unknown robot"),
        (["--robot", "fanuc_s420if", "--params", "dtheta9"], "'dtheta9'"),
        (["--robot", "fanuc_s420if", "--noise", "screen_mm=-1"], "screen_mm"),
        (["--robot", "fanuc_s420if", "--method", "thesis", "--params", "thesis"], "--params applies"),
    ):
        assert cli.main(["identify", str(path), *args]) != 0
        assert expected in _one_line_error(capsys)


def test_a_failed_json_write_leaves_no_partial_file(data_csv, tmp_path, capsys, monkeypatch):
    path, _ = data_csv
    out = tmp_path / "result.json"
    out.write_text('{"old": "complete"}\n')

    def broken_replace(src, dst):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr("linecal_env.atomic_files.os.replace", broken_replace)
    code = cli.main(["identify", str(path), "--robot", "fanuc_s420if", "--params", "thesis", "--json", str(out)])
    assert code != 0
    assert "No space left" in _one_line_error(capsys)
    assert out.read_text() == '{"old": "complete"}\n'  # the previous complete file, untouched
    assert list(tmp_path.iterdir()) == [out]  # and no temp file


def test_plan_single_and_four_rolls(tmp_path, capsys):
    line = "1849.5,1354.3,-187.5,112.2,-49.9,15.4,300"
    q = "42,58.3,-43.4,73.5,-86.9,-96.1"
    outs = {}
    for label, rolls in (("one", "0"), ("four", "0,90,180,270")):
        out = tmp_path / f"{label}.json"
        code = cli.main(["plan", "--robot", "fanuc_s420if", "--line", line, "--q-start", q, "--points", "15",
                         "--rolls", rolls, "--params", "thesis", "--noise", "screen_mm=0.01,cross_angle_deg=0.01",
                         "--json", str(out)])
        assert code == 0
        outs[label] = json.loads(out.read_text())
    assert "predicted std" in capsys.readouterr().out
    one = max(v["std"] for v in outs["one"]["predicted"].values())
    four = max(v["std"] for v in outs["four"]["predicted"].values())
    assert one > 10 * four


def test_plan_thesis_scenario_and_bad_lines(capsys):
    assert cli.main(["plan", "--robot", "fanuc_s420if", "--scenario", "thesis", "--params", "thesis"]) == 0
    assert "joint limits switched off" in capsys.readouterr().out
    for args, expected in (
        (["--line", "1,2,3"], "7"),
        (["--line", "6000,0,0,0,0,0,100"], "out of reach"),
        (["--line", "1849.5,1354.3,-187.5,112.2,-49.9,15.4,300", "--rolls", "a"], "--rolls"),
        (["--line", "1849.5,1354.3,-187.5,112.2,-49.9,15.4,300", "--box-distance", "100"], "--box-distance"),
    ):
        assert cli.main(["plan", "--robot", "fanuc_s420if", *args]) != 0
        assert expected in _one_line_error(capsys)
