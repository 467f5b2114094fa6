"""Collecting poses off the line: the env adjusts to a stated target, the campaign walks and
stores them marked, the night's CSV keeps them, and the night's fit reads them."""

from __future__ import annotations

import json
import sqlite3

import numpy as np
import pytest
import yaml

from drivers.sim.pybullet_cell import PyBulletCell
from drivers.sim.random_cell import write_random_cell
from linecal_env.env import EnvSettings, LineCalEnv
from linecal_env.identification import load_csv
from linecal_env.line_plan import LinePlan
from linecal_env.off_line import DEFAULT_FIELD, OffLinePoses, fit_offset
from linecal_env.readings import BoxReading
from linecal_env.shipped import shipped_config
from scheduler.campaign import Campaign
from scheduler.cli import main
from scheduler.run_config import load_run_config
from scheduler.store import CampaignStore, PoseRecord

ROLLS, POINTS = (0.0, 90.0), 3
OFF_LINE = {"offsets": "square:20x15", "at_points": [0, 2]}


def write_config(tmp_path, **line_changes) -> object:
    config = {
        "name": "off-line",
        "backend": {"kind": "sim", "cell": str(shipped_config("cells", "default")),
                    "cell_overrides": {"cameras": {"width": 320, "height": 240}}},
        "lines": [{"points": POINTS, "spacing_mm": -100, "rolls": list(ROLLS), "off_line": OFF_LINE, **line_changes}],
        "sets": 1,
        "readings": "analytic",
        "clock": "simulated",
        "identification": {"method": "constraint", "params": ["joints", "twists", "lengths"], "reading_scale_ppm": 10},
        "output": str(tmp_path / "out"),
    }
    path = tmp_path / "run.yaml"
    path.write_text(yaml.safe_dump(config))
    return path


def test_the_env_adjusts_to_a_stated_target():
    cell = PyBulletCell("default", overrides={"readings": {"mode": "analytic"}})
    plan = LinePlan(cell.nominal_joints, 2, -100.0, (0.0,), off_line=OffLinePoses.parse("cross:12", [1]))
    env = LineCalEnv(cell, plan, EnvSettings(readings="analytic"))
    try:
        obs, info = env.reset(options={"point": 0, "roll": 0.0})
        assert np.all(info["target"] == 0)
        obs, info = env.reset(options={"point": plan.points + 2, "roll": 0.0})  # (0, 12) at point 1
        np.testing.assert_array_equal(info["target"], [0, 12, 0, 12])
        relative = env.session.relative(BoxReading.from_array(info["reading"]), 0.0)
        # The observation is the reading less the target: near zero, as on the line.
        np.testing.assert_allclose(obs, (relative - BoxReading.from_target([0, 12, 0, 12])).observation(), atol=1e-5)
        assert abs(relative.z1_mm - 12) < 0.5 and np.max(np.abs(obs[[0, 1, 3, 4]])) < 0.5
        obs, info = env.reset(options={"point": 1, "roll": 0.0, "target": [5.0, -3.0, 5.0, -3.0]})  # any target
        np.testing.assert_array_equal(info["target"], [5, -3, 5, -3])
        with pytest.raises(ValueError, match="4 finite readings"):
            env.reset(options={"point": 1, "roll": 0.0, "target": [1.0, 2.0]})
    finally:
        env.close()


def test_a_night_collects_stores_and_identifies_the_off_line_poses(tmp_path):
    path = write_config(tmp_path)
    config, _ = load_run_config(path)
    assert config.lines[0].poses_per_roll == POINTS + 8
    assert main(["run", str(path), "--no-progress", "--no-report"]) == 0
    out = tmp_path / "out"
    with CampaignStore(out / "campaign.sqlite", readonly=True) as store:
        poses = store.poses()
        off = [p for p in poses if p["target"] is not None]
        assert len(poses) == len(ROLLS) * (POINTS + 8) and len(off) == len(ROLLS) * 8
        for p in off:  # stored relative to the nominal reading: the target, within the threshold
            assert p["point"] >= POINTS
            assert np.hypot(p["x1"] - p["target"][0], p["z1"] - p["target"][1]) <= 3 * 50 / 320  # 3 px
    night = load_csv(out / "poses.csv")
    assert night.off_line.sum() == len(ROLLS) * 8
    with CampaignStore(out / "campaign.sqlite", readonly=True) as store:  # each roll's absolute nominal reading
        stored = np.array([store.nominal(k[0], k[1], float(k[2]))[[0, 1, 3, 4]] for k in night.group_keys])
    np.testing.assert_allclose(night.group_nominal_readings(), stored, atol=1e-9)
    assert "target_x1" in (out / "poses.csv").read_text()
    result = json.loads((out / "result.json").read_text())
    assert result["reading_scale"]["off_line_poses"] == len(ROLLS) * 8
    assert result["reading_scale"]["prior_ppm"]["target"] == pytest.approx(10)
    assert "dd4" in result["estimates"]  # the length scale is seen
    assert "reading_scale_ppm=10" in result["identify"]["command"]


def test_an_older_campaign_file_without_targets_reads_and_gets_the_table(tmp_path):
    db = tmp_path / "c.sqlite"
    with CampaignStore(db) as store:
        store.bind_config("{}", "abc")
        set_id = store.open_set("t")
        store.record_pose(PoseRecord(set_id, 0, 0.0, 0, np.zeros(6), np.zeros(6), 1, 1, 0.0), [], "t")
        store.record_pose(PoseRecord(set_id, 0, 0.0, 3, np.zeros(6), np.ones(6), 1, 1, 0.0, np.array([1, 2, 1, 2])),
                          [], "t")
        assert [p["target"] for p in store.poses()] == [None, [1, 2, 1, 2]]
    old = sqlite3.connect(db)
    old.execute("DROP TABLE pose_targets")  # as LineCal before poses off the line wrote it
    old.commit()
    old.close()
    with CampaignStore(db, readonly=True) as store:
        assert [p["target"] for p in store.poses()] == [None, None]
    with CampaignStore(db) as store:
        store.record_pose(PoseRecord(set_id, 0, 0.0, 4, np.zeros(6), np.ones(6), 1, 1, 0.0, np.array([3, 0, 3, 0])),
                          [], "t")
        assert [p["target"] for p in store.poses()] == [None, None, [3, 0, 3, 0]]


@pytest.mark.parametrize("off_line, expected", [
    ({"offsets": "square:20x15", "at_points": [0, 7]}, "points 0..2"),
    ({"offsets": "zigzag"}, "off_line"),
    ({"offsets": "cross:5", "at_points": 9}, "1..3"),
])
def test_bad_off_line_designs_are_refused_with_the_config(tmp_path, off_line, expected, capsys):
    path = write_config(tmp_path, off_line=off_line)
    assert main(["run", str(path), "--no-progress"]) != 0
    err = capsys.readouterr().err
    assert expected in err and "lines" in err and "Traceback" not in err
    assert not (tmp_path / "out").exists()


def test_a_night_fits_the_pattern_around_an_off_centre_nominal_reading_and_resumes_to_the_same_targets(
        tmp_path, monkeypatch):
    """A random cell (joint zeros ~0.3°): at roll 180 the beam lands ~9 mm off screen 2's centre.
    The square is fitted around it, the 60 mm offset cannot fit and is dropped unattempted, and
    a night stopped after its first off-line pose resumes to the targets the stored nominal
    reading gives; every target used is stored, inside the field, and nothing left the screens."""
    cell = write_random_cell("motoman_mh180", 0, tmp_path / "cell.yaml")
    design = "18,12;-18,12;-18,-12;18,-12;60,0"
    path = write_config(tmp_path, points=2, rolls=[180], off_line={"offsets": design, "at_points": [1]})
    config = yaml.safe_load(path.read_text())
    config["backend"] = {"kind": "sim", "cell": str(cell)}
    config["identification"] = {"method": "constraint", "params": ["dtheta2", "dtheta3"]}
    path.write_text(yaml.safe_dump(config))
    end_stage = Campaign._end_stage

    def stop_after_the_first_off_line_pose(self, key, policy):
        end_stage(self, key, policy)
        if key.point == 2:
            self.request_stop()

    monkeypatch.setattr(Campaign, "_end_stage", stop_after_the_first_off_line_pose)
    assert main(["run", str(path), "--no-progress", "--no-report"]) == 3  # stopped: resume
    monkeypatch.setattr(Campaign, "_end_stage", end_stage)
    assert main(["run", str(path), "--no-progress", "--no-report"]) == 0
    with CampaignStore(tmp_path / "out" / "campaign.sqlite", readonly=True) as store:
        nominal = store.nominal(1, 0, 180.0)
        poses, rejected = store.poses(), store.rejected_points()
        events = store.events()
    assert np.max(np.abs(nominal[[0, 1, 3, 4]])) > 8  # the beam really lands off the centres
    absolute = nominal[[0, 1, 3, 4]]
    off = {p["point"]: np.array(p["target"]) for p in poses if p["target"] is not None}
    assert sorted(off) == [2, 3, 4, 5] and len(poses) == 2 + 4
    designs = OffLinePoses.parse(design, [1]).offsets_mm
    for point, target in off.items():
        fit = fit_offset(designs[point - 2], nominal, DEFAULT_FIELD)
        assert target.tolist() == fit.target.tolist()  # exactly what the stored nominal reading gives
        assert DEFAULT_FIELD.contains(absolute + target)
    # Without the fit (18, 12) would have left the usable field: it is the one shrunk.
    assert not DEFAULT_FIELD.contains(absolute + np.tile(designs[0], 2)) and 0.25 < off[2][0] / 18 < 1
    # The 60 mm offset: dropped, counted as a rejected point with its reason, never moved to.
    assert [(r["point"], r["reason"], r["moves"]) for r in rejected] == [(6, "outside-field", 0)]
    assert [e["point"] for e in events if e["kind"] == "off_line_dropped"] == [6]
    assert any(e["kind"] == "off_line_fit" and "roll 180" in e["message"] for e in events)
