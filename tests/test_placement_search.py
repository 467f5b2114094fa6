"""The box placement search (linecal_env/placement_search.py) on a random cell of
drivers/sim/random_cell.py: usable placements only, the campaign's own branches, the predicted
accuracy it reports, the reasons it refuses placements for (the same seed, the same search:
tests/test_plan_cli.py, through the CLI). Real parts, no mocks."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from drivers.sim.cell_config import CellConfig, controller_robot
from drivers.sim.random_cell import plan_lines, random_cell
from linecal_env.identification import BoxSpec, NoiseModel
from linecal_env.identification.plan import predict_line_plan
from linecal_env.off_line import OffLinePoses, ScreenField
from linecal_env.placement import DEFAULT_LIMITS, LineDesign, PlacementLimits, pose_problem
from linecal_env.placement_search import (
    JOINT_DECIMALS,
    relative_distance_mm,
    screening_design,
    search_placements,
)

#: A small design (seconds a placement): two rolls, four points, a square off the line at every point.
DESIGN = LineDesign(points=4, spacing_mm=-100.0, rolls_deg=(0.0, 180.0), params=("joints", "twists", "lengths"),
                    off_line=OffLinePoses.parse("square:10x7.5", "all", 4))
TRIALS, SEED = 6, 0  # two usable draws, both better than the cell's own placement


@pytest.fixture(scope="module")
def cell():
    """A random MH180 cell: its controller model, box, the campaign's noise and its own placement."""
    config = CellConfig.model_validate(random_cell("motoman_mh180", 1))
    robot = controller_robot(config)
    box = BoxSpec(config.box.distance_mm, config.box.screen_separation_mm)
    branch_noise = NoiseModel.for_one_frame(config.reading_repeatability(), config.joint_repeatability_rad())
    noise = NoiseModel.for_campaign(config.reading_repeatability(), 0.5, config.joint_repeatability_rad())
    half = (0.5 * config.cameras.width * config.cameras.scale_mm_per_px,
            0.5 * config.cameras.height * config.cameras.scale_mm_per_px)
    return {"config": config, "robot": robot, "box": box, "noise": noise, "branch_noise": branch_noise,
            "field": ScreenField.centred(*half), "q0": np.radians(config.box.nominal_joints_deg)}


def _search(cell, trials=TRIALS, seed=SEED, **kwargs):
    return search_placements(cell["robot"], DESIGN, cell["box"], cell["noise"], trials, seed,
                             branch_noise=cell["branch_noise"], reference=cell["q0"],
                             base_height_mm=cell["config"].base_height_mm, field=cell["field"], **kwargs)


@pytest.fixture(scope="module")
def found(cell):
    return _search(cell)


def test_the_best_placement_is_usable_and_planned_as_the_campaign_plans_it(cell, found):
    robot, config = cell["robot"], cell["config"]
    best = found.best
    assert best is not None and found.improves and found.valid >= 1
    assert found.valid + sum(found.rejected.values()) >= found.trials
    np.testing.assert_array_equal(np.degrees(best.nominal_joints).round(JOINT_DECIMALS), best.joints_deg)
    # every pose the campaign will command, off-line poses included, inside the limits
    for roll in best.plan.rolls_deg:
        q = np.array([best.plan.planned_joints(robot, k, roll) for k in range(best.plan.n_poses)])
        assert pose_problem(robot, q, config.base_height_mm, DEFAULT_LIMITS) == ""
    # the campaign's plan of the cell with its box at the best placement: the same branches
    moved = config.model_copy(update={"box": config.box.model_copy(update={"nominal_joints_deg": best.joints_deg})})
    [campaign] = plan_lines(moved, robot, (DESIGN,))
    for ours, theirs in zip(best.plan.roll_joints, campaign.roll_joints):
        np.testing.assert_allclose(ours, theirs, atol=1e-12)
    # the score is the full design's predicted relative distance at that plan
    assert not best.screened and best.plan.off_line == DESIGN.off_line
    again = predict_line_plan(robot, campaign, cell["box"], cell["noise"], DESIGN.parameter_names())
    assert best.score == pytest.approx(relative_distance_mm(robot, again), rel=1e-9)


def test_the_best_ranks_before_the_cells_own_placement(found):
    ref, best = found.reference, found.best
    assert ref is not None and best is not None and found.reference_problem == ""
    assert best.rank <= ref.rank
    assert 0 < best.score < math.inf and 0 <= best.dropped_fraction <= 1
    if best.fits == ref.fits:
        assert best.score <= ref.score


def test_screening_uses_fewer_points_of_the_pattern():
    screen = screening_design(DESIGN, 3)
    assert screen is not None and screen.offsets_mm == DESIGN.off_line.offsets_mm
    assert screen.points_of(DESIGN.points) == (0, 2, 3)
    assert screening_design(DESIGN, None) is DESIGN.off_line and screening_design(DESIGN, 4) is DESIGN.off_line
    assert screening_design(replace(DESIGN, off_line=None)) is None


def test_placements_under_impossible_limits_are_all_refused_with_their_reasons(cell):
    """A box that must stand 100 m above the floor: no draw is usable, the cell's own placement
    breaks the same limit (and is still scored), and the search says why each draw was refused."""
    found = _search(cell, trials=6, limits=PlacementLimits(box_min_height_mm=1e5))
    assert found.best is None and found.valid == 0 and not found.improves
    assert sum(found.rejected.values()) == 6 and "box low" in found.rejected
    assert found.reference is not None and found.reference_problem.startswith("box low")
    with pytest.raises(ValueError, match="trials"):
        _search(cell, trials=0)
