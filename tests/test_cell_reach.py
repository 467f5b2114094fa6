"""Where the simulated cell's arm stands after a night-like approach (drivers/sim/cell_reach.py)."""

from __future__ import annotations

import numpy as np
import pytest

from drivers.sim.cell_reach import CellReach, arm_approached_from_below
from drivers.sim.pybullet_cell import PyBulletCell

NO_NOISE = {"motion": {"repeatability_deg": [0.0] * 6}, "readings": {"mode": "analytic"}}


@pytest.mark.parametrize("cell_name", ["default", "emulated_fanuc"])  # MH180; S-420iF with its J2/J3 coupling
def test_an_arm_approached_from_below_stands_where_its_shifted_zeros_say(cell_name):
    """Every joint approaching from below leaves the lost motion on one side: the tool stands where
    the true arm with each zero shifted by half the play puts it (≤ 1e-9 mm), whatever the joints
    did before; plain moves from alternating sides do not (the backlash shows, ~0.1 mm)."""
    cell = PyBulletCell(cell_name, NO_NOISE)
    try:
        assert max(cell.config.motion.backlash_deg) > 0
        rng = np.random.default_rng(3)
        q = cell.nominal_joints + np.radians(rng.uniform(-10.0, 10.0, (6, 6)))
        shifted = arm_approached_from_below(cell).fk(q)[:, :3, 3]
        approached = CellReach(cell, seed=1, back_rad=np.radians(0.25))(q)[:, :3, 3]
        np.testing.assert_allclose(approached, shifted, atol=1e-9)
        plain = CellReach(cell, seed=1)(q)[:, :3, 3]
        assert np.linalg.norm(plain - shifted, axis=1).max() > 0.02
    finally:
        cell.close()
