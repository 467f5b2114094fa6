"""Exposures of the simulated cameras: frames computed ahead, and tiny shakes from derivatives.

A frame shaken by the ringing a second after a stop is computed from the rest reading and
its derivatives (drivers.sim.exposure): that must give what tracing all 16 instants gives,
to 1e-9 mm, and a frame with a larger shake must be traced instant by instant.
"""

from __future__ import annotations

import importlib.util

import numpy as np
import pytest

from drivers.sim import exposure
from drivers.sim.pybullet_cell import PyBulletCell


@pytest.fixture(scope="module")
def cell():
    c = PyBulletCell("default", {"readings": {"mode": "analytic"}, "vibration": {"bursts_per_hour": 0}})
    yield c
    c.close()


def _batches(cell, q):
    """The next frames' exposures after an approach to q: from derivatives where the shake is
    tiny, and traced instant by instant throughout; and the frames' shakes."""
    cell.approach_joints(q, np.radians(0.25))
    cam = cell.config.cameras
    starts = exposure.frame_starts(cell.clock.now + cell.config.motion.settle_time_s, exposure.FRAME_BATCH,
                                   cam.exposure_s, cam.transfer_s)
    twist, meets = exposure.frame_shakes(starts, cam.exposure_s, cell.vibration)
    args = (np.array([starts]), cell.true_robot.laser_pose(cell._q_true)[None],
            exposure.Shakes(meets[None], twist[None]),
            cell.box_tracer, cell.cameras, cell.config.readings.edge_margin_fraction)
    fast = exposure.expose(*args)
    limit = exposure.LINEAR_MAX_RAD
    exposure.LINEAR_MAX_RAD = -1.0  # nothing is small enough: trace every instant
    try:
        exact = exposure.expose(*args)
    finally:
        exposure.LINEAR_MAX_RAD = limit
    return fast, exact, twist


def test_tiny_shakes_from_derivatives_equal_tracing_every_instant(cell):
    rng = np.random.default_rng(3)
    compared = 0
    for _ in range(20):
        fast, exact, _ = _batches(cell, cell.nominal_joints + np.radians(0.2) * rng.normal(size=6))
        shaken = exact.shake_peak[0] >= 1e-7
        assert shaken[:3].all()  # the ringing is on for the first frames after the settle time
        np.testing.assert_array_equal(fast.visible, exact.visible)
        np.testing.assert_array_equal(fast.readable, exact.readable)
        np.testing.assert_allclose(fast.mean, exact.mean, atol=1e-9, rtol=0)
        np.testing.assert_allclose(fast.smear_mm, exact.smear_mm, atol=1e-9, rtol=0)
        assert np.all(fast.smear_mm[:, 0, shaken] > 0.0)  # a real smear, not zero
        compared += int(shaken.sum())
    assert compared >= 60


def test_a_burst_is_traced_instant_by_instant(cell):
    cell.force_vibration(cell.clock.now, duration_s=20.0)
    fast, exact, twist = _batches(cell, cell.nominal_joints)
    rot = np.sqrt((twist[..., 3:] ** 2).sum(axis=-1)).max(axis=-1)
    assert (rot > exposure.LINEAR_MAX_RAD).all()
    np.testing.assert_array_equal(fast.mean, exact.mean)  # the same code path: bit for bit
    np.testing.assert_array_equal(fast.smear_mm, exact.smear_mm)


@pytest.mark.parametrize("order", [[1] * 4 + [2] * 4, [1, 2] * 4], ids=["in-a-row", "in-turn"])
def test_cameras_exposing_apart_take_their_frames_from_batches(monkeypatch, order):
    """Auto-exposure set the cameras apart: a fused reading's frames (one camera in a row) and
    frames taken in turn still come from one batch per camera and step, and they are what each
    frame computed alone gives (to the batch arithmetic's rounding, ~1e-13 mm)."""
    from drivers.sim import pybullet_cell

    calls = []

    def counted(*args, **kwargs):
        calls.append(args[0].shape[1])
        return exposure.expose(*args, **kwargs)

    monkeypatch.setattr(pybullet_cell, "expose", counted)

    def frames(batch: int) -> list:
        monkeypatch.setattr(pybullet_cell, "FRAME_BATCH", batch)
        cell = PyBulletCell("default", {"readings": {"mode": "analytic"}, "seed": 4})
        try:
            cell.set_exposure_s(2, 0.6 * cell.exposure_s(1))
            out = []
            for step in range(3):
                cell.jog_tool([0.3 * (-1) ** step, 0.1, 0, 0, 2e-4, 0])
                for camera in order:
                    f = cell.capture(camera)
                    out.append((camera, f.time, f.reading, f.truth, f.info["smear_mm"], f.info["shake_peak"]))
            return out
        finally:
            cell.close()

    alone = frames(1)
    assert len(calls) == 3 * len(order)
    calls.clear()
    batched = frames(exposure.FRAME_BATCH)
    assert len(calls) == 3 * 2  # one batch per camera and step
    assert any(peak > 0 for *_, peak in batched)  # the ringing after each stop shakes some frames
    for a, b in zip(alone, batched, strict=True):
        assert a[:2] == b[:2]
        for x, y in zip(a[2:], b[2:]):
            np.testing.assert_allclose(x, y, atol=1e-9, rtol=0)


@pytest.mark.skipif(importlib.util.find_spec("numba") is None, reason="numba is not installed")
def test_compiled_shake_sizes_are_the_numpy_ones_bit_for_bit():
    """Shakes.sizes' compiled kernel gives the numpy code's floats exactly (they decide which
    frames are linear and bound the derivative step)."""
    from drivers.sim import _optics_kernels

    rng = np.random.default_rng(6)
    for k, f, scale in ((1, 8, 1e-7), (3, 8, 1e-4), (5, 1, 1.0), (2, 4, 0.0)):
        tw = rng.normal(size=(k, f, exposure.EXPOSURE_SAMPLES, 6)) * scale * 10.0 ** rng.integers(-3, 3, (k, f, 1, 1))
        tw[0, 0, :, :3] = 0.0  # a pure rotation
        for a, b in zip(_optics_kernels.twist_sizes(tw), exposure._twist_sizes_numpy(tw), strict=True):
            assert a.shape == b.shape and a.tobytes() == b.tobytes()


def _numpy_path(monkeypatch) -> None:
    """Run drivers.sim.exposure's numpy code (the reference) from here on."""
    monkeypatch.setattr(exposure, "compiled_optics", lambda: None)


def _compiled_and_numpy(monkeypatch, fn, *args):
    """``fn(*args)`` on the compiled path, then on the numpy path (the reference)."""
    compiled = fn(*args)
    with monkeypatch.context() as m:
        _numpy_path(m)
        return compiled, fn(*args)


def _assert_same_batch(a: exposure.ExposureBatch, b: exposure.ExposureBatch) -> None:
    for name in ("starts", "mean", "smear_mm", "visible", "truth", "path_mm", "in_view", "readable", "shake_peak"):
        x, y = getattr(a, name), getattr(b, name)
        assert x.dtype == y.dtype and x.shape == y.shape and x.tobytes() == y.tobytes(), name
    assert a.blocked_by == b.blocked_by


@pytest.mark.skipif(importlib.util.find_spec("numba") is None, reason="numba is not installed")
def test_compiled_exposure_is_the_numpy_one_bit_for_bit(cell, monkeypatch):
    """The single cell's exposures with numba (exposure._expose_compiled, the ringing's twist and
    the exposure instants in frame_shakes) give the numpy code's floats exactly: 1 and 3 arms
    near and far from the nominal pose (beams lost, on the standard path or ray-cast), tiny
    shakes taken from the derivatives, a burst traced instant by instant, and everything traced;
    and so do the batched cell's shakes by rows without a frame ringing alone (Shakes.own_twist)."""
    from drivers.sim import laser

    if laser.compiled_optics() is None:
        pytest.skip("the compiled path is switched off (LINECAL_NUMBA=0)")
    rng = np.random.default_rng(8)
    cam = cell.config.cameras
    compared = linear = by_rows = 0
    limits = (exposure.LINEAR_MAX_RAD, -1.0)  # derivatives where they may, then every instant traced
    for case in range(24):
        spread = (0.2, 3.0)[case % 2]  # degrees: near the nominal pose; far (beams lost or off the path)
        arms = 1 if case % 3 else 3
        if case == 20:
            cell.force_vibration(cell.clock.now, duration_s=5.0)
        rest, twists, meets, starts_all = [], [], [], []
        for _ in range(arms):
            cell.approach_joints(cell.nominal_joints + np.radians(spread) * rng.normal(size=6), np.radians(0.25))
            starts = exposure.frame_starts(cell.clock.now + cell.config.motion.settle_time_s * rng.uniform(0.2, 1.0),
                                           exposure.FRAME_BATCH, cam.exposure_s, cam.transfer_s)
            compiled_shakes, numpy_shakes = _compiled_and_numpy(monkeypatch, exposure.frame_shakes, starts,
                                                                cam.exposure_s, cell.vibration)
            for x, y in zip(compiled_shakes, numpy_shakes, strict=True):
                assert x.dtype == y.dtype and x.shape == y.shape and x.tobytes() == y.tobytes()
            rest.append(cell.true_robot.laser_pose(cell._q_true))
            twists.append(compiled_shakes[0])
            meets.append(compiled_shakes[1])
            starts_all.append(starts)
        args = (np.array(starts_all), np.stack(rest), exposure.Shakes(np.stack(meets), np.stack(twists)),
                cell.box_tracer, cell.cameras, cell.config.readings.edge_margin_fraction)
        for limit in limits:
            monkeypatch.setattr(exposure, "LINEAR_MAX_RAD", limit)
            compiled, reference = _compiled_and_numpy(monkeypatch, exposure.expose, *args)
            _assert_same_batch(compiled, reference)
            compared += 1
            linear += int(limit > 0 and bool((compiled.smear_mm > 0).any()))
        monkeypatch.setattr(exposure, "LINEAR_MAX_RAD", limits[0])
        if arms == 3:
            # The batched cell's form (BatchedCell._expose) where no frame rings alone: twists of
            # arms 0 and 2 by rows, arm 1 without one (nothing meets it), zero ringing.
            batched_meets = np.stack(meets)
            batched_meets[1] = False
            batched = exposure.Shakes(batched_meets, np.stack(twists)[[0, 2]], np.array([0, -1, 1]),
                                      np.zeros_like(batched_meets),
                                      np.zeros((3, exposure.FRAME_BATCH, exposure.EXPOSURE_SAMPLES)),
                                      np.zeros((3, 6)))
            batched_args = (args[0], args[1], batched, *args[3:])
            _assert_same_batch(*_compiled_and_numpy(monkeypatch, exposure.expose, *batched_args))
            by_rows += 1
    assert compared == 48 and linear >= 8 and by_rows == 8
