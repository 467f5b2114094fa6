"""A rehearsal of poses off the line on the real path, every step a ``linecal`` subprocess.

``linecal emulate motoman-hses --port 0`` in front of the default cell (640x480 cameras) → the
shipped emulated hardware config pointed at it → ``linecal cameras calibrate`` on its chessboard
frames (the pixel → mm map the off-line readings are measured in) → ``linecal run`` of a short
night with poses off the line (rendered frames through the frame server, wall clock) → the
stored targets, the night's CSV and the fit that reads them. The same journey as
``tests/test_journey_real_cell.py`` (whose helpers it uses), with ``lines.off_line``.
"""

from __future__ import annotations

import json
import re
import sqlite3
import subprocess
import sys

import yaml
from test_journey_real_cell import ROOT, Emulator, calibrate, hardware_copy, small_cell

from linecal_env.identification import load_csv

POINTS, ROLLS = 2, [0, 90]
# Four corners at the far point. At 640x480 a cross needs ~3 mm (30 px of arm) inside the image,
# and the nominal reading sits ~1 mm off the centre: 18 x 12 mm stays readable (the shipped
# 2560x1920 cameras read 20 x 15).
OFFSETS, AT_POINTS = "square:18x12", [1]
SCALE_PPM = 200  # the 640x480 calibration on the rendered chessboard agrees with the true scale to 0.02 %


def test_a_night_off_the_line_on_the_real_path(tmp_path):
    emu = Emulator("motoman-hses", small_cell(tmp_path, "default"), ["--port", "0"])
    try:
        hw = hardware_copy(tmp_path, "emulated_motoman.yaml", "robot_motoman_mh180_laser", emu)
        calibrate(tmp_path, hw, emu)
        config = yaml.safe_load((ROOT / "configs" / "runs" / "emulated-motoman-offline.yaml").read_text())
        config["backend"]["hardware"] = str(hw)
        config["lines"] = [{"points": POINTS, "spacing_mm": -150, "rolls": ROLLS,
                            "off_line": {"offsets": OFFSETS, "at_points": AT_POINTS}}]
        config["fusion"] = {"min_frames": 3, "max_frames": 4, "nominal_max_frames": 6}
        config["suspenders"]["pause_s"] = 0.5
        config["identification"] = {"method": "constraint", "params": ["joints", "twists", "lengths"],
                                    "reading_scale_ppm": SCALE_PPM}
        config["output"] = str(tmp_path / "night")
        path = tmp_path / "run.yaml"
        path.write_text(yaml.safe_dump(config))
        night = subprocess.run([sys.executable, "-m", "scheduler.cli", "run", str(path), "--no-progress",
                                "--no-report"],
                               capture_output=True, text=True, timeout=150, cwd=ROOT)
    finally:
        assert emu.stop() == 0
    off = len(ROLLS) * len(AT_POINTS) * 4
    assert night.returncode == 0, night.stdout + night.stderr
    assert f"1 sets done, 0 aborted, {len(ROLLS) * POINTS + off} poses stored (done)" in night.stdout
    db = sqlite3.connect(tmp_path / "night" / "campaign.sqlite")
    targets = db.execute("SELECT x1, z1, x2, z2 FROM pose_targets").fetchall()
    assert len(targets) == off and {abs(t[0]) for t in targets} == {18.0} and {abs(t[1]) for t in targets} == {12.0}
    data = load_csv(tmp_path / "night" / "poses.csv")  # marked in the night's CSV
    assert data.off_line.sum() == off
    readings, targets_csv = data.readings[data.off_line], data.targets[data.off_line]
    assert abs(readings[:, :4] - targets_csv).max() < 3 * 50 / 640  # accepted within 3 px of the target
    result = json.loads((tmp_path / "night" / "result.json").read_text())
    assert result["reading_scale"]["off_line_poses"] == off
    assert result["reading_scale"]["prior_ppm"]["target"] == SCALE_PPM
    # The length scale is seen: no length is held for want of it (on the line, dd4 is).
    assert not any("a line has no scale" in reason for reason in result["fixed_reasons"].values())
    for name, estimate in result["estimates"].items():  # the cell's arm has no length errors
        if re.fullmatch(r"d[ad]\d", name):
            assert abs(estimate["value"]) < 4 * max(estimate["std"], estimate["crb_std"]), (name, estimate)
