"""Overnight campaigns end to end: resume after kill -9, faults, bad configs, the time window."""

from __future__ import annotations

import datetime as dt
import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from linecal_env.calibration import load_result_json
from linecal_env.shipped import shipped_config
from scheduler.campaign import Campaign
from scheduler.cli import main
from scheduler.factories import backend_factory, identify_set, policy_factory
from scheduler.run_config import load_run_config
from scheduler.store import CampaignStore
from scheduler.time_window import CellClock, Clock

SETS, ROLLS, POINTS = 2, (0.0, 90.0), 4


def write_config(tmp_path: Path, **changes) -> Path:
    config = {
        "name": "test-campaign",
        "backend": {
            "kind": "sim",
            "cell": str(shipped_config("cells", "default")),
            "cell_overrides": {"cameras": {"width": 320, "height": 240}},
        },
        "lines": [{"points": POINTS, "spacing_mm": -100, "rolls": list(ROLLS)}],
        "sets": SETS,
        "policy": "jacobian",
        "readings": "analytic",
        "clock": "simulated",
        "start_time": "2026-12-14T20:00",
        "suspenders": {"pause_s": 30},
        "identification": {"method": "constraint", "params": ["dtheta2", "dtheta3", "dtheta4", "dtheta5"]},
        "output": str(tmp_path / "out"),
    }
    for key, value in changes.items():
        if isinstance(value, dict) and isinstance(config.get(key), dict):
            config[key] = {**config[key], **value}
        else:
            config[key] = value
    path = tmp_path / "run.yaml"
    path.write_text(yaml.safe_dump(config))
    return path


def campaign(path: Path, store: CampaignStore, clock: Clock | None = None) -> Campaign:
    config, base = load_run_config(path)
    store.bind_config(config.model_dump_json(), config.digest(base))
    return Campaign(config, store, backend_factory(config, base), policy_factory(config, base),
                    identify_set(config, base), clock=clock, progress=False)


def test_campaign_completes_identifies_and_reports(tmp_path, capsys):
    path = write_config(tmp_path)
    assert main(["run", str(path), "--no-progress"]) == 0
    db = tmp_path / "out" / "campaign.sqlite"
    with CampaignStore(db) as store:
        assert store.count_sets("done") == SETS
        assert len(store.poses()) == SETS * len(ROLLS) * POINTS
        results = store.results()
        assert set(results) == {1, 2} and all("estimates" in r for r in results.values())
    assert (tmp_path / "out" / "report.html").read_text().count("<img") >= 2
    assert main(["status", str(db)]) == 0
    assert "2 sets" not in capsys.readouterr().err


def test_resume_after_kill_9_loses_and_duplicates_nothing(tmp_path):
    path = write_config(tmp_path)
    db = tmp_path / "out" / "campaign.sqlite"
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    cmd = [sys.executable, "-m", "scheduler.cli", "run", str(path), "--no-progress", "--no-report"]
    rng = np.random.default_rng(0)
    stored_before = []
    for _ in range(3):
        proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        time.sleep(float(rng.uniform(2.0, 4.5)))
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        if db.exists():
            with CampaignStore(db) as store:
                stored = {(p["set_id"], p["line"], p["roll"], p["point"]): p["q1"] for p in store.poses()}
            # Everything stored before a kill is still there, unchanged.
            for before in stored_before:
                assert all(stored[k] == v for k, v in before.items())
            stored_before.append(stored)
    assert subprocess.run(cmd, env=env, capture_output=True, timeout=300).returncode == 0
    with CampaignStore(db) as store:
        keys = [(p["set_id"], p["line"], p["roll"], p["point"]) for p in store.poses()]
        assert len(keys) == len(set(keys)) == store.count_sets("done") * len(ROLLS) * POINTS
        assert store.count_sets("done") == SETS
        # (a loaded machine may kill every run before its first pose: nothing to resume then)
        assert any(e["kind"] == "resume" for e in store.events()) or not any(stored_before)


def test_faults_are_survived_and_logged(tmp_path):
    path = write_config(
        tmp_path,
        sets=1,
        backend={"kind": "sim", "cell": str(shipped_config("cells", "default")),
                 "cell_overrides": {"faults": {"camera_timeout_probability": 0.05, "connection_loss_probability": 0.03},
                                    "vibration": {"bursts_per_hour": 120, "amplitude_mm": 0.5}}},
    )
    cells: list = []

    class ObstructionClearsWhileWaiting(CellClock):
        """The campaign's own clock: the obstruction goes away while the campaign waits."""

        cleared_at: dt.datetime | None = None

        def sleep(self, seconds, wake=None):
            if cells and self.cleared_at is None:
                cells[-1].block_laser(False)
                self.cleared_at = self.now()
            return super().sleep(seconds, wake)

    clock = ObstructionClearsWhileWaiting(dt.datetime(2026, 12, 14, 20, 0), lambda: cells[-1] if cells else None)
    with CampaignStore(tmp_path / "c.sqlite") as store:
        run = campaign(path, store, clock=clock)
        real_factory = run.backend_factory

        def factory():
            cell = real_factory()
            cell.block_laser(True)  # something stands in the beam when the night starts
            cells.append(cell)
            return cell

        run.backend_factory = factory
        summary = run.run()
        kinds = {e["kind"] for e in store.events()}
        assert summary.sets_done == 1
        assert len(store.poses()) == len(ROLLS) * POINTS
        assert {"nominal_retry", "reconnect"} <= kinds or {"suspend", "reconnect"} <= kinds
        assert "reconnected" in kinds
        # The campaign's waits went through the injected clock, on the cell's timebase.
        assert clock.cleared_at is not None and clock.now() > clock.cleared_at
        assert store.meta("elapsed_s") == clock.elapsed_s > 0


def test_bad_config_gives_a_clear_message_without_traceback(tmp_path, capsys):
    path = write_config(tmp_path, policy="magic", threshold_px=-1)
    assert main(["run", str(path)]) == 2
    err = capsys.readouterr().err
    assert re.search(r"run\.yaml:\d+: policy:", err) and "threshold_px" in err and "Traceback" not in err
    assert main(["status", str(tmp_path / "missing.sqlite")]) == 2


def test_time_window_stops_cleanly_at_its_end(tmp_path):
    path = write_config(tmp_path, sets="until_window_closes", window={"start": "19:00", "end": "06:30"},
                        start_time="2026-12-15T06:27")
    with CampaignStore(tmp_path / "c.sqlite") as store:
        summary = campaign(path, store).run()
        assert summary.stopped_reason == "window closed"
        # No point starts after the close; the one under way may finish (a few sim seconds).
        assert all(p["accepted_at"] < "2026-12-15T06:31" for p in store.poses())
        assert len(store.poses()) > 0


def test_waits_for_the_window_to_open(tmp_path):
    path = write_config(tmp_path, sets=1, window={"start": "19:00", "end": "06:30"}, start_time="2026-12-14T12:00")
    with CampaignStore(tmp_path / "c.sqlite") as store:
        summary = campaign(path, store).run()
        assert summary.sets_done == 1
        assert store.events()[1]["kind"] == "wait"
        assert min(p["accepted_at"] for p in store.poses()) >= "2026-12-14T19:00"


def test_sigterm_stops_at_a_safe_point_and_the_campaign_resumes(tmp_path):
    path = write_config(tmp_path, sets=3)
    db = tmp_path / "out" / "campaign.sqlite"
    cmd = [sys.executable, "-m", "scheduler.cli", "run", str(path), "--no-progress", "--no-report"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    deadline = time.time() + 120
    while time.time() < deadline:  # wait until a pose is committed, then ask it to stop
        time.sleep(0.5)
        if db.exists():
            with CampaignStore(db) as store:
                if store.poses():
                    break
    proc.send_signal(signal.SIGTERM)
    out, _ = proc.communicate(timeout=120)
    assert proc.returncode == 3, out  # interrupted: resumable
    assert "stopped on request" in out and "run the same command again to resume" in out
    with CampaignStore(db) as store:
        assert store.events()[-1]["kind"] == "end" and "stopped on request" in store.events()[-1]["message"]
        partial = len(store.poses())
    assert 0 < partial < 3 * len(ROLLS) * POINTS
    assert subprocess.run(cmd, capture_output=True, timeout=300).returncode == 0
    with CampaignStore(db) as store:
        assert store.count_sets("done") == 3 and len(store.poses()) == 3 * len(ROLLS) * POINTS


# Each fault of the cell, how it clears, and the failure token the night's suspend event names.
# The dimmed laser's night has auto-exposure off: with it, a laser at 3 % is re-exposed and
# needs no pause (tests/test_auto_exposure.py).
CELL_FAULTS = {
    "blocked-laser": (lambda cell: cell.block_laser(True), lambda cell: cell.block_laser(False), "no-cross"),
    "dimmed-laser": (lambda cell: cell.dim_laser(0.03), lambda cell: cell.dim_laser(1.0), "low-contrast"),
    "shaking-floor": (lambda cell: cell.shake(True, 0.5, 0.5), lambda cell: cell.shake(False), "vibration"),
}


@pytest.mark.parametrize("fault", list(CELL_FAULTS))
def test_rendered_night_pauses_while_a_fault_lasts_and_resumes(tmp_path, fault):
    """Rendered frames (PyBullet DIRECT + the real detector): a beam blocked, a cross faded or
    the floor shaking before point 1 is a ``no-cross``, ``low-contrast`` or ``vibration``
    failure, which suspends the night; once it clears the point is accepted."""
    start, clear, token = CELL_FAULTS[fault]
    path = write_config(tmp_path, sets=1, readings="rendered", lines=[{"points": 3, "spacing_mm": -60, "rolls": [0.0]}],
                        identification={"method": "constraint", "params": ["dtheta2", "dtheta3"]},
                        exposure={"auto": fault != "dimmed-laser"})
    with CampaignStore(tmp_path / "c.sqlite") as store:
        run = campaign(path, store)
        state = {"blocked_at": None, "cleared_at": None}
        run_point, record_event = run._point_with_suspenders, run.event

        def block_then_run(env, policy, set_id, point, roll):
            if point == 1 and state["blocked_at"] is None:
                start(run.backend)  # something walks into the beam ...
                state["blocked_at"] = run.backend.time
            return run_point(env, policy, set_id, point, roll)

        def event(kind, message, set_id=None, point=None):
            record_event(kind, message, set_id, point)
            if kind == "suspend" and state["cleared_at"] is None:
                clear(run.backend)  # ... and walks away while the night waits
                state["cleared_at"] = run.backend.time

        run._point_with_suspenders, run.event = block_then_run, event
        summary = run.run()
        events = store.events()
        suspends = [e for e in events if e["kind"] == "suspend"]
        assert suspends and token in suspends[0]["message"], [(e["kind"], e["message"]) for e in events]
        assert suspends[0]["point"] == 1, suspends
        kinds = [e["kind"] for e in events]
        assert kinds.index("resume", kinds.index("suspend")) > kinds.index("suspend")
        assert "rejected" not in kinds and "retry" not in kinds
        assert state["cleared_at"] > state["blocked_at"]
        assert summary.sets_done == 1
        assert sorted(p["point"] for p in store.poses()) == [0, 1, 2]


def test_a_goal_ends_the_night_once_its_prediction_is_met_and_a_stricter_one_resumes_it(tmp_path, capsys):
    path = write_config(tmp_path, sets=3, goal={"relative_distance_mm": 50.0, "min_sets": 2})
    assert main(["run", str(path), "--no-progress", "--no-report"]) == 0
    out = tmp_path / "out"
    result = json.loads((out / "result.json").read_text())
    campaign_block = result["campaign"]
    predicted = result["predicted_accuracy"]["relative_distance_mm_rms_same_side"]
    assert campaign_block["sets"] == [1, 2] and campaign_block["sets_planned"] == 3
    assert campaign_block["goal_reached"] == (f"goal reached: predicted relative distance {predicted:.3f} mm RMS "
                                              "(poses approached from below) <= 50 mm after 2 sets")
    assert load_result_json(out / "result.json").campaign.complete  # export takes it as a finished night
    assert "goal reached" in capsys.readouterr().out
    # a stricter goal (not part of the data: the same campaign resumes) runs the planned third set
    write_config(tmp_path, sets=3, goal={"relative_distance_mm": 1e-6, "min_sets": 2})
    assert main(["run", str(path), "--no-progress", "--no-report"]) == 0
    result = json.loads((out / "result.json").read_text())
    assert result["campaign"]["sets"] == [1, 2, 3] and result["campaign"]["goal_reached"] is None
    with CampaignStore(out / "campaign.sqlite") as store:
        assert store.count_sets("done") == 3
        events = store.events()
        assert [e["kind"] for e in events].count("goal") == 1
        logged = [e["message"] for e in events if e["kind"] == "night_result"]
        assert "meets the goal of 50 mm; the night takes 2 sets at least (goal.min_sets)" in logged[0]
        assert "goal 1e-06 mm not reached after 3 set(s): predicted relative distance" in logged[-1]
