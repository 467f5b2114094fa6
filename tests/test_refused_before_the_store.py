"""Issue 30: a bad run config that passed validation created the campaign database and failed
later (after which the fixed config was refused as "a different config"). Everything is checked
before the store exists: bad input is exit 2 naming the key, and no output is written."""

from __future__ import annotations

import re
import socket
from pathlib import Path

import pytest
import yaml

from scheduler.cli import main

ROOT = Path(__file__).resolve().parent.parent


def smoke(tmp_path: Path, **changes) -> dict:
    config = yaml.safe_load((ROOT / "configs" / "runs" / "smoke-sim.yaml").read_text())
    config["backend"]["cell"] = str(ROOT / "configs" / "cells" / "default.yaml")
    config["output"] = str(tmp_path / "out")
    config.update(changes)
    return config


def hardware_with_margin(tmp_path: Path, margin: float) -> Path:
    text = (ROOT / "configs" / "hardware" / "emulated_motoman.yaml").read_text()
    text = re.sub(r"(?m)^(\s*joint_margin_deg:).*$", rf"\g<1> {margin}", text)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:  # a port nothing answers on (HSES is UDP)
        s.bind(("127.0.0.1", 0))
        text = re.sub(r"(?m)^  port: \d+", f"  port: {s.getsockname()[1]}", text)
    text = re.sub(r"model: (\S+\.yaml)", lambda m: f"model: {ROOT / 'configs' / 'hardware' / m.group(1)}", text)
    path = tmp_path / "hw.yaml"
    path.write_text(text)
    return path


CASES = {
    "fusion frames": (dict(fusion={"min_frames": 10, "max_frames": 2}), "fusion: min_frames (10) must not exceed"),
    "nominal frames": (dict(fusion={"min_frames": 3, "max_frames": 8, "nominal_max_frames": 4}),
                       "nominal_max_frames (4) must be at least 5"),
    "parameter typo": (dict(identification={"method": "constraint", "params": ["dtheta2", "dtheta33"]}),
                       "identification.params: unknown parameter 'dtheta33'"),
    "missing model": (dict(policy="learned", policy_model="no-such-model.zip"), "policy_model: no file at"),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_a_run_config_the_night_cannot_run_is_refused_before_any_output(tmp_path, capsys, case):
    changes, message = CASES[case]
    path = tmp_path / "run.yaml"
    path.write_text(yaml.safe_dump(smoke(tmp_path, **changes)))
    assert main(["run", str(path), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert message in err and str(path) in err and "Traceback" not in err
    assert not (tmp_path / "out").exists()


def test_a_joint_margin_wider_than_a_joint_is_refused_by_run_and_doctor(tmp_path, capsys):
    hw = hardware_with_margin(tmp_path, 400)
    config = yaml.safe_load((ROOT / "configs" / "runs" / "emulated-motoman.yaml").read_text())
    config["backend"]["hardware"] = str(hw)
    config["output"] = str(tmp_path / "out")
    path = tmp_path / "run.yaml"
    path.write_text(yaml.safe_dump(config))
    assert main(["run", str(path), "--no-progress"]) == 2
    assert "safety.joint_margin_deg: joint_margin_deg = 400 leaves no room on joint 1" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()
    # doctor names it too (no controller listens: that is its other problem, exit 1)
    assert main(["doctor", str(hw), "--skip-cameras"]) == 1
    assert "safety.joint_margin_deg" in capsys.readouterr().out
