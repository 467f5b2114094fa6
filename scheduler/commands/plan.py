"""``linecal plan``: predicted std of every parameter for a planned run, before any data.

    linecal plan --robot fanuc_s420if --line 1849.5,1354.3,-187.5,112.2,-49.9,15.4,300 \\
                 --points 20 --rolls 0,90,180,270 --noise screen_mm=0.01,cross_angle_deg=0.01
    linecal plan --robot fanuc_s420if --scenario thesis

    linecal plan --robot configs/hardware/robot_motoman_mh180_laser.yaml \
                 --nominal-joints -131.6,-25.6,-31.1,-62.7,-44.3,0 --points 12 --spacing -100 \
                 --rolls 0,90,180,270 --offsets ring:22x16:16 --offset-points all \
                 --noise screen_mm=0.002,cross_angle_deg=0.003,joint_deg=0.0005,reading_scale_ppm=10

``--line X,Y,Z,W,P,R,LENGTH``: the nominal laser frame (mm, deg, FANUC WPR; the beam is its
+Y) and how far the robot travels along it (mm). ``--nominal-joints J1..J6``: the line as a
run config walks it — from the pose the box was placed at (deg), ``--points`` points
``--spacing`` mm apart along the beam (negative: away from the box), each roll's IK branch
chosen for identifiability as the campaign chooses it. ``--scenario thesis`` is the thesis's
Table 4.1 line (70 points), reachable only without joint limits, which it switches off.

``--offsets PATTERN`` adds poses off the line (:mod:`linecal_env.off_line`: ``cross:R``,
``square:XxZ``, ``ring:XxZ:N`` or ``x,z;x,z;...``, mm on both screens) at ``--offset-points``
(``all``, a count, or indices); the prediction is printed beside the same design without them.
The offsets must fit on the screens (``--screen-half-size``, default the EO-5012's 25 x 18.75 mm
field) with :data:`SCREEN_MARGIN_MM` to spare for the cross's arms.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np

from linecal_env.atomic_files import write_text_atomically
from linecal_env.identification import BoxSpec, LaserLine, UnreachableLineError, plan
from linecal_env.identification.parameter_sets import KEYWORDS
from linecal_env.identification.plan import PlanResult, predict_line_plan, side_by_side
from linecal_env.line_plan import LinePlan, UnplannableLineError
from linecal_env.off_line import OffLineError, OffLinePoses
from linecal_env.thesis_scenario import TABLE_4_1_LINE
from scheduler.commands.options import (
    add_noise_argument,
    add_robot_arguments,
    check_count,
    check_number,
    parse_noise,
    parse_numbers,
    parse_params,
    parse_rolls,
    robot_from_argument,
)
from scheduler.errors import CliError

SCENARIOS = ("thesis",)
BOX_MARGIN_MM = 300.0  # default box: this far beyond the end of the line
MAX_POINTS = 500  # poses per roll (a run config's line has at most as many)
MAX_LINE_LENGTH_MM = 10_000.0
MAX_BOX_DISTANCE_MM = 20_000.0
DEFAULT_SCREEN_HALF_MM = (25.0, 18.75)  # the EO-5012's field on the shipped cells' screens: 50 mm x 37.5 mm
# An offset leaves this much of the field: the cross's arms need some of it, and the nominal
# reading itself sits up to ~1 mm off the screen's centre on the shipped cells.
SCREEN_MARGIN_MM = 3.0
DEFAULT_NOMINAL_BOX_MM = 500.0  # --nominal-joints: the shipped cells' box, 500 mm beyond the nominal pose


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "plan",
        help="predict the std of each parameter for a planned line, rolls and noise",
        description="Cramér-Rao prediction from the same Jacobian the identification uses: choose rolls, "
        "points and line length before a night of robot motion.",
    )
    add_robot_arguments(parser)
    where = parser.add_mutually_exclusive_group(required=True)
    where.add_argument("--line", metavar="X,Y,Z,W,P,R,LENGTH",
                       help="nominal laser frame (mm, deg; beam = its +Y) and the travel along it (mm)")
    where.add_argument("--scenario", choices=SCENARIOS, help="thesis: the Table 4.1 line (joint limits off)")
    where.add_argument("--nominal-joints", metavar="J1,...,J6",
                       help="the box's nominal pose (deg): plan the line a run config walks from it")
    parser.add_argument("--points", type=int, default=None, metavar="N",
                        help="poses per roll (default 20; 70 for --scenario thesis)")
    parser.add_argument("--spacing", type=float, default=-100.0, metavar="MM",
                        help="--nominal-joints: mm along the beam per point, negative away from the box (default -100)")
    parser.add_argument("--offsets", metavar="PATTERN",
                        help="poses off the line: cross:R, square:XxZ, ring:XxZ:N or x,z;x,z;... (mm on both screens)")
    parser.add_argument("--offset-points", default="all", metavar="all|N|I,J,...",
                        help="which points of the line get the offsets: all (default), a count, or indices")
    parser.add_argument("--screen-half-size", default=None, metavar="X,Z",
                        help="readable half field of the screens (mm; default 25,18.75, the EO-5012's 50 mm field)")
    parser.add_argument("--rolls", default="0", metavar="DEG,...",
                        help="rolls of the tool about the line, e.g. 0,90,180,270 (default 0)")
    parser.add_argument("--params", default="all", metavar="LIST",
                        help=f"parameters: names and/or keywords {', '.join(KEYWORDS)} (default all)")
    add_noise_argument(parser)
    parser.add_argument("--box-distance", type=float, metavar="MM",
                        help=f"laser origin to screen 1 at the nominal pose (default: line length + {BOX_MARGIN_MM:g}; "
                        f"with --nominal-joints {DEFAULT_NOMINAL_BOX_MM:g})")
    parser.add_argument("--screen-separation", type=float, default=150.0, metavar="MM",
                        help="screen 2 behind screen 1 (default 150)")
    parser.add_argument("--no-readings", action="store_true",
                        help="plan for poses accepted within a tolerance, without recorded readings (the thesis)")
    parser.add_argument("--ignore-limits", action="store_true", help="switch the joint limits off")
    parser.add_argument("--q-start", metavar="J1,...,J6",
                        help="joint angles (deg) near which to start: picks the IK branch of the first pose")
    parser.add_argument("--json", type=Path, metavar="OUT", help="write the prediction as JSON (degrees, mm)")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    robot = robot_from_argument(args.robot)
    noise = parse_noise(args.noise)
    names = parse_params(args.params)
    rolls = parse_rolls(args.rolls)
    check_count(args.points, "--points", 2, MAX_POINTS)
    check_number(args.box_distance, "--box-distance", 0, MAX_BOX_DISTANCE_MM, low_open=True, unit="mm")
    check_number(args.screen_separation, "--screen-separation", -1000, 1000, unit="mm")
    if args.screen_separation == 0 or not math.isfinite(args.screen_separation):
        raise CliError("--screen-separation must be a non-zero number of mm")
    if args.nominal_joints is not None:
        return _run_nominal_joints(args, robot, noise, names, rolls)
    if args.scenario == "thesis":
        line = LaserLine.from_thesis(TABLE_4_1_LINE)
        points = args.points or TABLE_4_1_LINE.points
        robot = robot.without_limits()
        print("scenario thesis: Table 4.1 line, joint limits switched off (the line leaves them)")
    else:
        values = parse_numbers(args.line, 7, "--line", "1849.5,1354.3,-187.5,112.2,-49.9,15.4,300")
        if not 0 < values[6] <= MAX_LINE_LENGTH_MM:
            raise CliError(f"--line: the length (7th number) must be in (0, {MAX_LINE_LENGTH_MM:g}] mm, got {values[6]:g}")
        line = LaserLine.from_pose(values[:6], values[6])
        points = args.points or 20
    if points < 2:
        raise CliError(f"--points must be at least 2, got {points}")
    if args.ignore_limits:
        robot = robot.without_limits()
    distance = args.box_distance if args.box_distance is not None else line.length + BOX_MARGIN_MM
    if not args.no_readings and not distance > line.length:
        raise CliError(f"--box-distance {distance:g} mm must exceed the line length {line.length:g} mm")
    q_start = None if args.q_start is None else np.radians(
        parse_numbers(args.q_start, 6, "--q-start", "0,10,-10,0,-60,0"))
    off_line = _off_line(args, points)
    if off_line is not None and args.no_readings:
        raise CliError("--offsets: poses off the line are measured by their readings; drop --no-readings")
    box = BoxSpec(distance, args.screen_separation)
    results = []
    try:
        for design in (None, off_line) if off_line is not None else (None,):
            results.append(plan(robot, line, points, rolls, box, noise, names, with_readings=not args.no_readings,
                                q_start=q_start, off_line=design))
    except UnreachableLineError as exc:
        raise CliError(f"{exc}; try another --line, --q-start, --offsets or --ignore-limits") from None
    return _report(results, args)


def _run_nominal_joints(args: argparse.Namespace, robot, noise, names, rolls) -> int:
    """``--nominal-joints``: the run config's line from the box's nominal pose, planned branches."""
    if args.no_readings:
        raise CliError("--nominal-joints plans a run config's line, which has readings; drop --no-readings")
    if args.ignore_limits:
        robot = robot.without_limits()
    q0 = np.radians(parse_numbers(args.nominal_joints, 6, "--nominal-joints", "-131.6,-25.6,-31.1,-62.7,-44.3,0"))
    points = args.points or 12
    check_number(args.spacing, "--spacing", -1000, 1000, unit="mm")
    if args.spacing == 0:
        raise CliError("--spacing must be a non-zero number of mm along the beam per point, e.g. -100")
    box = BoxSpec(args.box_distance or DEFAULT_NOMINAL_BOX_MM, args.screen_separation)
    off_line = _off_line(args, points)
    results = []
    try:
        on_line = LinePlan(q0, points, args.spacing, rolls).with_planned_branches(robot, box, noise, names)
        for design in (None, off_line) if off_line is not None else (None,):
            line_plan = LinePlan(q0, points, args.spacing, rolls, on_line.roll_joints, design)
            results.append(predict_line_plan(robot, line_plan, box, noise, names))
    except UnplannableLineError as exc:
        raise CliError(f"--nominal-joints: {exc}; try another --nominal-joints, --points, --spacing or --offsets") from None
    return _report(results, args)


def _off_line(args: argparse.Namespace, points: int) -> OffLinePoses | None:
    """``--offsets`` / ``--offset-points`` as a design, checked against the screens' size."""
    if args.offsets is None:
        return None
    try:
        off_line = OffLinePoses.parse(args.offsets, args.offset_points, points)
        off_line.points_of(points)
    except OffLineError as exc:
        raise CliError(f"--offsets: {exc}") from None
    half = DEFAULT_SCREEN_HALF_MM if args.screen_half_size is None else tuple(
        parse_numbers(args.screen_half_size, 2, "--screen-half-size", "25,18.75"))
    if min(half) <= SCREEN_MARGIN_MM:
        raise CliError(f"--screen-half-size: {half[0]:g},{half[1]:g} mm leaves no room for a cross; give the readable "
                       "half field of the screens in mm, e.g. 25,18.75")
    x, z = off_line.largest_mm()
    if x > half[0] - SCREEN_MARGIN_MM or z > half[1] - SCREEN_MARGIN_MM:
        raise CliError(
            f"--offsets: ({x:g}, {z:g}) mm does not fit on screens of half size {half[0]:g} x {half[1]:g} mm with "
            f"{SCREEN_MARGIN_MM:g} mm left for the cross; use offsets within ±{half[0] - SCREEN_MARGIN_MM:g} (x), "
            f"±{half[1] - SCREEN_MARGIN_MM:g} (z) mm or give --screen-half-size"
        )
    return off_line


def _report(results: list[PlanResult], args: argparse.Namespace) -> int:
    """Print the design (beside the on-line one when it has off-line poses) and write the JSON."""
    final = results[-1]
    print(final.description)
    if len(results) == 1:
        print(final.table())
        payload = final.to_json()
    else:
        print(side_by_side(results, ("on the line", "with the off-line poses")))
        payload = {**final.to_json(), "on_line": results[0].to_json()}
    if args.json is not None:
        write_text_atomically(args.json, json.dumps(payload, indent=2, allow_nan=False) + "\n")
        print(f"wrote {args.json}")
    return 0
