"""An example policy from outside the registry: a proportional servo on the box's geometry.

    linecal bench --policies jacobian,linecal_env.policies.examples.geometric:GeometricServo

It inverts the nominal sensitivity of the six readings to a tool-frame jog (the beam along
tool +Y meeting the two screens at the context's distances, turned by the tool's roll; see
:func:`~linecal_env.policies.jacobian.geometric_sensitivity`) and commands ``gain`` times the
jog that would cancel the observed error. It learns nothing, so what the nominal model gets
wrong (the arm's errors, the laser's mounting) costs it extra jogs: the built-in Jacobian
policy refines the same model from its own moves. docs/policies.md walks through it.
"""

from __future__ import annotations

import numpy as np

from linecal_env.policies import AdjustmentPolicy, PolicyContext
from linecal_env.policies.jacobian import geometric_sensitivity

FALLBACK_DISTANCES_MM = (560.0, 710.0)  # a backend that does not know its box: the default cell's


class GeometricServo(AdjustmentPolicy):
    """``gain`` (0, 1]: the share of the estimated error removed per jog."""

    name = "geometric-servo"

    def __init__(self, gain: float = 0.8):
        if not 0 < gain <= 1:
            raise ValueError(f"gain must be in (0, 1], got {gain}")
        self.gain = gain

    def start_episode(self, context: PolicyContext, obs: np.ndarray) -> None:
        super().start_episode(context, obs)  # keeps the context as self.context
        d1, d2 = context.screen_distance_mm or FALLBACK_DISTANCES_MM
        # readings (x1, z1 mm, γ1 deg, x2, z2 mm, γ2 deg) ≈ J @ jog (dx, dy, dz mm, rx, ry, rz rad)
        self._inverse = np.linalg.pinv(geometric_sensitivity(d1, d2, context.roll_deg))

    def act(self, obs: np.ndarray) -> np.ndarray:
        jog = -self.gain * (self._inverse @ np.asarray(obs, dtype=float))
        jog[1] = 0.0  # tool Y runs along the line: never move along it
        # Shrink the whole jog to the env's limits so its direction survives.
        return self.action_for_jog(self.context.jog_limits.shrink(jog))
