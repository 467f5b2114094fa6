"""``linecal detect``: real PNG/TIFF files, text and JSON output, failures and exit codes."""

from __future__ import annotations

import argparse
import dataclasses
import json
import re

import cv2
import pytest

from linecal_env.optics.cross_image import CrossImageSpec, render_cross
from scheduler.commands import detect as detect_command
from scheduler.errors import CliError

SPEC = CrossImageSpec(width=400, height=300, arm_half_length_px=120.0, arm_end_softness_px=8.0,
                      line_sigma_px=2.0, line_sigma_end_px=2.5, angle_deg=4.0, centre_u=210.3, centre_v=140.6)


def run_detect(argv: list[str]) -> int:
    """Run the command through a parser of our own, as ``linecal`` would."""
    parser = argparse.ArgumentParser(prog="linecal")
    sub = parser.add_subparsers(dest="command")
    detect_command.register(sub)
    args = parser.parse_args(["detect", *argv])
    return args.func(args)


@pytest.fixture()
def frames(tmp_path):
    """A good 8-bit PNG, a good 12-bit TIFF, a blank frame and a corrupt file."""
    good, truth = render_cross(SPEC, 0)
    deep, _ = render_cross(dataclasses.replace(SPEC, bit_depth=12), 1)
    blank, _ = render_cross(dataclasses.replace(SPEC, peak_fraction=0.0), 2)
    paths = {"png": tmp_path / "cam1.png", "tif": tmp_path / "cam1.tif", "blank": tmp_path / "blank.png",
             "corrupt": tmp_path / "corrupt.png"}
    cv2.imwrite(str(paths["png"]), good)
    cv2.imwrite(str(paths["tif"]), deep)
    cv2.imwrite(str(paths["blank"]), blank)
    paths["corrupt"].write_bytes(b"\x89PNG broken")
    return {k: str(v) for k, v in paths.items()}, truth


def test_text_output_gives_u_v_angle(frames, capsys):
    paths, truth = frames
    assert run_detect([paths["png"], paths["tif"]]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert len(lines) == 2
    for line in lines:
        match = re.search(r"u=([-\d.]+) v=([-\d.]+) px angle=([-\d.]+) deg", line)
        assert match, line
        u, v, angle = map(float, match.groups())
        assert u == pytest.approx(truth.u, abs=0.2) and v == pytest.approx(truth.v, abs=0.2)
        assert angle == pytest.approx(4.0, abs=0.1)


@pytest.mark.parametrize("method", ["robust", "thesis"])
def test_json_output_is_a_list_with_quality_figures(tmp_path, capsys, method):
    # The thesis drops 50 samples at each arm end: it needs a camera-sized cross.
    spec = dataclasses.replace(SPEC, width=1024, height=768, arm_half_length_px=340.0, centre_u=500.2, centre_v=390.7)
    image, truth = render_cross(spec, 0)
    path = tmp_path / "cam.png"
    cv2.imwrite(str(path), image)
    assert run_detect([str(path), "--json", "--method", method]) == 0
    (result,) = json.loads(capsys.readouterr().out)
    assert result["ok"] and result["method"] == method and result["camera"] == 1
    assert result["u"] == pytest.approx(truth.u, abs=0.3)
    assert {"sigma_u", "saturated_fraction", "pixels_used", "samples_used", "horizontal", "vertical"} <= result.keys()
    assert result["horizontal"]["samples_used"] > 0


def test_scale_gives_screen_mm_and_camera2_flips_x(frames, capsys):
    paths, truth = frames
    assert run_detect([paths["png"], "--json", "--mm-per-px", "0.05", "--centre", "199.5,149.5"]) == 0
    (cam1,) = json.loads(capsys.readouterr().out)
    assert cam1["x_mm"] == pytest.approx((truth.u - 199.5) * 0.05, abs=0.01)
    assert cam1["z_mm"] == pytest.approx(-(truth.v - 149.5) * 0.05, abs=0.01)
    assert cam1["gamma_deg"] == pytest.approx(cam1["angle_deg"])
    assert run_detect([paths["png"], "--json", "--mm-per-px", "0.05", "--centre", "199.5,149.5", "--camera", "2"]) == 0
    (cam2,) = json.loads(capsys.readouterr().out)
    assert cam2["x_mm"] == pytest.approx(-cam1["x_mm"])
    assert cam2["gamma_deg"] == pytest.approx(-cam1["gamma_deg"])
    assert run_detect([paths["png"], "--mm-per-px", "0.05"]) == 0  # centre defaults to the image centre
    assert "x=" in capsys.readouterr().out


def test_failures_give_one_line_each_and_exit_2_after_all_images(frames, capsys):
    paths, _ = frames
    missing = paths["png"].replace("cam1.png", "missing.png")
    assert run_detect([paths["blank"], paths["png"], paths["corrupt"], missing]) == 2
    captured = capsys.readouterr()
    assert len(captured.out.strip().splitlines()) == 1  # the good image is still measured
    errors = captured.err.strip().splitlines()
    assert errors[0].startswith(f"{paths['blank']}: no-cross: ")
    assert errors[1].startswith(f"{paths['corrupt']}: unreadable: ")
    assert errors[2] == f"{missing}: unreadable: no such file"


def test_json_failures_carry_the_reason(frames, capsys):
    paths, _ = frames
    assert run_detect([paths["blank"], "--json"]) == 2
    (result,) = json.loads(capsys.readouterr().out)
    assert result == {"image": paths["blank"], "ok": False, "reason": "no-cross", "message": result["message"]}


def test_user_errors_are_cli_errors(frames):
    paths, _ = frames
    with pytest.raises(CliError):
        run_detect([paths["png"], "--centre", "1,2"])
    with pytest.raises(CliError):
        run_detect([paths["png"], "--mm-per-px", "-1"])
    with pytest.raises(SystemExit):
        run_detect([paths["png"], "--centre", "1;2"])


def test_linecal_main_runs_detect(frames, capsys):
    """Through the real entry point (needs "scheduler.commands.detect" in COMMAND_MODULES)."""
    from scheduler.cli import main

    paths, _ = frames
    assert main(["detect", paths["png"]]) == 0
    assert "angle=" in capsys.readouterr().out
    assert main(["detect", paths["png"], "--centre", "1,2"]) == 2
    assert "--centre needs --mm-per-px" in capsys.readouterr().err
    assert main(["detect", paths["blank"]]) == 2


def test_an_overexposed_frame_is_measured_and_says_its_cores_clip(tmp_path, capsys):
    image, truth = render_cross(dataclasses.replace(SPEC, peak_fraction=3.0), 3)
    path = tmp_path / "bright.png"
    cv2.imwrite(str(path), image)
    assert run_detect([str(path)]) == 0
    line = capsys.readouterr().out.strip()
    match = re.search(r"u=([-\d.]+) v=([-\d.]+) px .*\[cores clipped on (\d+) % of the cross-sections\]", line)
    assert match, line
    assert float(match.group(1)) == pytest.approx(truth.u, abs=0.2) and int(match.group(3)) > 90


def test_detect_help_imports_no_detector_and_the_gymnasium_ids_still_register():
    """``linecal detect --help`` builds its parser without numpy, OpenCV, scipy or gymnasium; the
    Gymnasium ids are there as soon as gymnasium's registry is imported, in either order."""
    import subprocess
    import sys

    heavy = "('numpy', 'cv2', 'scipy', 'gymnasium', 'pydantic', 'pybullet')"
    code = ("import sys; from scheduler.cli import build_parser; build_parser('detect'); "
            f"print(sorted(m for m in {heavy} if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"
    for code in ("import linecal_env, gymnasium; print('LineCal-Sim-v0' in gymnasium.registry)",
                 "import gymnasium, linecal_env; print('LineCal-Real-v0' in gymnasium.registry)"):
        out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
        assert out.strip() == "True"


def test_a_few_images_are_measured_without_numba(frames):
    """numba's import and the compiled kernels' load (~0.7 s) would cost more than they save on a
    few frames: the command measures them on the numpy path (the same numbers)."""
    import subprocess
    import sys

    paths, _ = frames
    code = ("import sys; from scheduler.cli import main; "
            f"code = main(['detect', {paths['png']!r}, {paths['tif']!r}]); print(code, 'numba' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip().splitlines()[-1] == "0 False"
