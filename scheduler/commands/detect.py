"""``linecal detect IMAGE...``: centre and angle of the laser cross in camera frames.

Prints one line per image: u, v (px), angle (deg) with their 1-sigma, and screen x, z (mm)
and gamma (deg) when a scale is given. ``--json`` prints a JSON list instead (failed images
included, with their reason). An image that can't be measured gets one line
``IMAGE: <reason>: <message>`` on stderr; after all images the exit code is 2 if any failed.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import sys
from typing import TYPE_CHECKING

from linecal_env.vision.errors import DetectionError, UnreadableImage
from linecal_env.vision.params import METHODS, DetectSettings
from scheduler.commands.options import check_number
from scheduler.errors import CliError

if TYPE_CHECKING:  # OpenCV and numpy are imported when an image is measured, not for --help
    from linecal_env.vision.camera_model import CameraCalibration

EXIT_DETECTION_FAILED = 2
#: Largest frame measured (pixels; the EO-5012 has 4.9 Mpx): detection holds several float
#: copies of the frame, so the size is checked from the file's header before decoding.
MAX_IMAGE_PIXELS = 40_000_000
#: From this many images on, the detector's compiled kernels (numba) are worth their start-up.
COMPILED_FROM_IMAGES = 200


def check_image_header(path: str) -> None:
    """Refuse a frame larger than :data:`MAX_IMAGE_PIXELS` from its header, before decoding it.

    Files PIL cannot identify are left to :func:`load_image`, which reports them.
    """
    try:
        from PIL import Image

        Image.MAX_IMAGE_PIXELS = None  # the limit below is ours; PIL only reads the header
        with Image.open(path) as img:
            width, height = img.size
    except Exception:  # not a format PIL knows, missing, ...: load_image says what is wrong
        return
    if width * height > MAX_IMAGE_PIXELS:
        raise UnreadableImage(
            f"{width}x{height} px is more than the {MAX_IMAGE_PIXELS / 1e6:g} Mpx limit of one frame; "
            "crop or bin it to the camera's resolution",
            path=path,
        )


def _centre(text: str) -> tuple[float, float]:
    """``U0,V0`` (px) for argparse."""
    try:
        u0, v0 = (float(part) for part in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected U0,V0 in pixels (e.g. 1279.5,959.5), got {text!r}") from None
    return u0, v0


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "detect",
        help="measure the laser cross (centre, angle) in camera images",
        description="Sub-pixel centre (u = column, v = row, px from the centre of the top-left pixel) and "
        "angle (deg, counter-clockwise from an upright '+', in (-45, 45]) of the laser cross in 8/16-bit "
        "mono PNG/TIFF frames.",
    )
    parser.add_argument("images", nargs="+", metavar="IMAGE", help="PNG/TIFF camera frame(s)")
    parser.add_argument("--camera", type=int, choices=(1, 2), default=1,
                        help="camera 2 sees a mirrored image: screen x and gamma change sign (default 1)")
    parser.add_argument("--json", action="store_true", help="print a JSON list, one object per image")
    parser.add_argument("--method", choices=METHODS, default="robust",
                        help="robust (default) or the thesis's procedure, for comparison")
    parser.add_argument("--mm-per-px", type=float, metavar="S", help="screen scale: also print x, z (mm) and gamma")
    parser.add_argument("--centre", type=_centre, metavar="U0,V0",
                        help="pixel of the screen origin (default: the image centre); needs --mm-per-px")
    parser.set_defaults(func=run)


def _calibration(args: argparse.Namespace, shape: tuple[int, int]) -> CameraCalibration | None:
    if args.mm_per_px is None:
        return None
    from linecal_env.vision.camera_model import CameraCalibration

    u0, v0 = args.centre if args.centre is not None else ((shape[1] - 1) / 2.0, (shape[0] - 1) / 2.0)
    return CameraCalibration(args.mm_per_px, u0, v0, mirror=args.camera == 2)


def _text_line(image: str, result: dict) -> str:
    line = (
        f"{image}: u={result['u']:.3f} v={result['v']:.3f} px angle={result['angle_deg']:.4f} deg "
        f"(sigma {result['sigma_u']:.3f}, {result['sigma_v']:.3f} px, {result['sigma_angle_deg']:.4f} deg)"
    )
    if "x_mm" in result:
        line += f"  x={result['x_mm']:.4f} z={result['z_mm']:.4f} mm gamma={result['gamma_deg']:.4f} deg"
    if result["saturated"]:
        line += f"  [cores clipped on {100 * result['saturated_fraction']:.0f} % of the cross-sections]"
    return line


def run(args: argparse.Namespace) -> int:
    if args.centre is not None and args.mm_per_px is None:
        raise CliError("--centre needs --mm-per-px (the scale that turns pixels into mm)")
    check_number(args.mm_per_px, "--mm-per-px", 0, 100, low_open=True, unit="mm/px")
    if args.centre is not None and not all(math.isfinite(c) and abs(c) <= 1e6 for c in args.centre):
        raise CliError(f"--centre: expected finite pixels U0,V0 within ±1e6, got {args.centre}")
    from linecal_env.kinematics import jit as kinematics_jit

    params = DetectSettings(method=args.method)
    # For a few images numba's import and the kernels' load (~0.7 s) cost more than they save
    # (~4 ms a 1280x960 frame): the numpy path then, which gives the same numbers.
    few = len(args.images) < COMPILED_FROM_IMAGES
    with kinematics_jit.numpy_path() if few else contextlib.nullcontext():
        results, failed = _measure(args, params)
    if args.json:
        print(json.dumps(results, indent=2))
    return EXIT_DETECTION_FAILED if failed else 0


def _measure(args: argparse.Namespace, params: DetectSettings) -> tuple[list[dict], int]:
    """Every image of ``args`` measured (text lines printed as they come): the results, and how
    many failed."""
    from linecal_env.vision.detect import detect_cross
    from linecal_env.vision.image_io import load_image

    results: list[dict] = []
    failed = 0
    for image_path in args.images:
        try:
            check_image_header(image_path)
            image = load_image(image_path)
            detection = detect_cross(image, params)
        except DetectionError as error:
            failed += 1
            print(f"{image_path}: {error.reason}: {error.detail}", file=sys.stderr)
            results.append({"image": image_path, "ok": False, "reason": error.reason, "message": error.detail})
            continue
        result = {"image": image_path, "ok": True, "camera": args.camera, **detection.to_dict()}
        calibration = _calibration(args, image.shape)
        if calibration is not None:
            screen = calibration.screen_cross(detection)
            result.update(x_mm=screen.x_mm, z_mm=screen.z_mm, gamma_deg=screen.gamma_deg,
                          sigma_x_mm=screen.sigma_x_mm, sigma_z_mm=screen.sigma_z_mm)
        results.append(result)
        if not args.json:
            print(_text_line(image_path, result))
    return results, failed
