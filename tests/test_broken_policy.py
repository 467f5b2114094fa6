"""A policy whose own code raises (a plugin's bug) stops the night for a person — one line
naming the policy and the error, exit 4, the data kept — and ends a bench with one line, never
a traceback (issue 30)."""

from __future__ import annotations

from pathlib import Path

import yaml

from scheduler.cli import main
from scheduler.store import CampaignStore

ROOT = Path(__file__).resolve().parent.parent
BROKEN = '''
from linecal_env.policies.base import AdjustmentPolicy


class Broken(AdjustmentPolicy):
    name = "broken"

    def act(self, obs):
        raise ZeroDivisionError("the plugin divided by zero")
'''


def test_a_policy_that_raises_stops_the_night_and_the_bench_with_one_line(tmp_path, monkeypatch, capsys):
    (tmp_path / "broken_policy_plugin.py").write_text(BROKEN)
    monkeypatch.syspath_prepend(str(tmp_path))
    config = yaml.safe_load((ROOT / "configs" / "runs" / "smoke-sim.yaml").read_text())
    config["backend"]["cell"] = str(ROOT / "configs" / "cells" / "default.yaml")
    config.update(policy="broken_policy_plugin:Broken", output=str(tmp_path / "out"))
    path = tmp_path / "run.yaml"
    path.write_text(yaml.safe_dump(config))
    assert main(["run", str(path), "--no-progress", "--no-report"]) == 4
    out = capsys.readouterr()
    assert "Traceback" not in out.err + out.out
    said = "policy 'broken' (broken_policy_plugin.Broken) raised ZeroDivisionError: the plugin divided by zero"
    assert said in out.out
    with CampaignStore(tmp_path / "out" / "campaign.sqlite") as store:
        assert [e["kind"] for e in store.events()][-2:] == ["stop", "end"]
        assert len(store.poses()) == 1  # the nominal pose, which needs no policy, is kept
    assert main(["bench", "--policies", "broken_policy_plugin:Broken", "--episodes", "1", "--workers", "1",
                 "--no-progress"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1] == ("linecal bench: error: policy 'broken' (broken_policy_plugin.Broken) raised ZeroDivisionError: "
                       "the plugin divided by zero; fix the policy and run the bench again")
