"""`BoxRayCaster`: the ray casts of :meth:`PhysicsClient.cast_rays` against the camera box,
computed in numpy instead of by PyBullet.

Every collision part of the box (:attr:`BoxBodies.parts`) is an axis-aligned box in the box
frame (enclosure walls, screen sheets, camera bodies: their body frames are signed
permutations of the box axes) or the splitter plate (a rectangle), so a ray's first hit is a
slab test per box and a plane intersection for the plate, vectorised over rays and parts.
PyBullet ray-casts the same geometry as triangle meshes, front and back faces alike; the
two agree to ~1e-12 mm (tests/test_sim_optics.py). Obstacles are not part of this: with
obstacles in the cell, :class:`~drivers.sim.pybullet_cell.PyBulletCell` casts through
PyBullet. Frames: rays in the world frame (mm), as PyBullet's; parts in the box frame.
"""

from __future__ import annotations

import numpy as np

from drivers.sim.box_bodies import CollisionPart
from drivers.sim.physics import RayHits

AXIS_TOLERANCE = 1e-9  # a part's axes must be box axes to this (they are, by construction)


class BoxRayCaster:
    """First hits of ray segments on ``parts`` of a box at ``world_pose`` (world → box, mm)."""

    def __init__(self, parts: list[CollisionPart], world_pose: np.ndarray):
        self.world_pose = np.asarray(world_pose, dtype=float)
        lo, hi, box_body, quads = [], [], [], []
        for part in parts:
            R, t = part.pose[:3, :3], part.pose[:3, 3]
            if part.boxes is not None:
                if np.abs(np.abs(R) - np.round(np.abs(R))).max() > AXIS_TOLERANCE:
                    raise ValueError(f"{part.role}: collision boxes must be aligned with the box axes")
                centres, halves = (np.atleast_2d(np.asarray(a, dtype=float)) for a in part.boxes)
                c = centres @ R.T + t
                h = halves @ np.abs(R).T
                lo.append(c - h)
                hi.append(c + h)
                box_body += [part.body] * len(c)
            if part.quad is not None:
                quads.append((part.body, t, R[:, 0], R[:, 1], R[:, 2], part.quad))
        self._lo = np.concatenate(lo) if lo else np.zeros((0, 3))
        self._hi = np.concatenate(hi) if hi else np.zeros((0, 3))
        self._box_body = np.array(box_body, dtype=int)
        self._quads = quads

    def cast_rays(self, start_mm: np.ndarray, end_mm: np.ndarray) -> RayHits:
        """First hit of each segment (N, 3) → (N, 3) (world, mm), as :meth:`PhysicsClient.cast_rays`."""
        start = np.asarray(start_mm, dtype=float).reshape(-1, 3)
        end = np.asarray(end_mm, dtype=float).reshape(-1, 3)
        R, t = self.world_pose[:3, :3], self.world_pose[:3, 3]
        o = (start - t) @ R  # box frame
        d = (end - start) @ R
        n = len(o)
        best = np.full(n, np.inf)  # fraction of the segment
        body = np.full(n, -1, dtype=int)
        if len(self._lo):
            near = np.full((n, len(self._lo)), -np.inf)
            far = np.full((n, len(self._lo)), np.inf)
            with np.errstate(divide="ignore", invalid="ignore"):
                for axis in range(3):  # slab by slab: (N, B) arrays, no reduction over a short axis
                    inv = 1.0 / d[:, axis, None]
                    t1 = (self._lo[None, :, axis] - o[:, axis, None]) * inv
                    t2 = (self._hi[None, :, axis] - o[:, axis, None]) * inv
                    # fmin/fmax skip the NaN of 0 * inf (a ray in a face's plane).
                    near = np.fmax(near, np.fmin(t1, t2))
                    far = np.fmin(far, np.fmax(t1, t2))
            # The surface is met at the entry, or at the exit for a ray starting inside.
            hit_t = np.where(near >= 0.0, near, far)
            hit_t[~((near <= far) & (hit_t >= 0.0) & (hit_t <= 1.0))] = np.inf
            k = np.argmin(hit_t, axis=1)
            first = hit_t[np.arange(n), k]
            found = np.isfinite(first)
            best[found] = first[found]
            body[found] = self._box_body[k[found]]
        for quad_body, centre, u, normal, v, (half_u, half_v) in self._quads:
            dn = d @ normal
            with np.errstate(divide="ignore", invalid="ignore"):
                s = ((centre - o) @ normal) / dn
            p = o + s[:, None] * d - centre
            ok = (dn != 0.0) & (s >= 0.0) & (s <= 1.0) & (np.abs(p @ u) <= half_u) & (np.abs(p @ v) <= half_v)
            nearer = ok & (s < best)
            best[nearer] = s[nearer]
            body[nearer] = quad_body
        hit = body >= 0
        fraction = np.where(hit, best, 1.0)
        position = np.full((n, 3), np.nan)
        position[hit] = start[hit] + fraction[hit, None] * (end[hit] - start[hit])
        return RayHits(body, fraction, position)
