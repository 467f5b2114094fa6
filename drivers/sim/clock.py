"""Simulated time: a clock that only moves when the cell does something, and move durations.

A night of calibration is a few hundred thousand simulated seconds computed in minutes:
nothing sleeps. A joint move lasts as long as its slowest joint needs on a trapezoidal
speed profile (joint speed × override, one acceleration for all joints) plus a fixed
overhead (command round trip and FINE positioning). Units: seconds, radians.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np


class SimClock:
    """Simulated time (s): monotonic while the cell runs; only :meth:`restore` sets it back
    (a resumed night returning to the moment its interrupted point began)."""

    def __init__(self, start: float = 0.0):
        self._now = float(start)

    @property
    def now(self) -> float:
        return self._now

    def advance(self, seconds: float) -> float:
        """Let ``seconds`` (>= 0) pass; returns the new time."""
        if not seconds >= 0:
            raise ValueError(f"time cannot run backwards (advance by {seconds})")
        self._now += float(seconds)
        return self._now

    def restore(self, t: float) -> float:
        """Set the clock to ``t`` (s, finite, >= 0), forwards or back: restoring a saved
        state, never during a point. Returns the new time."""
        t = float(t)
        if not (np.isfinite(t) and t >= 0):
            raise ValueError(f"cannot restore the clock to {t!r} s")
        self._now = t
        return self._now

    def wait_until(self, t: float) -> float:
        """Advance to ``t`` if it is still ahead; returns the new time."""
        self._now = max(self._now, float(t))
        return self._now


@dataclass(frozen=True)
class MotionTiming:
    """Joint ``speeds`` (6,) rad/s at 100 %, one ``acceleration`` rad/s², ``overhead_s`` per move."""

    speeds: np.ndarray
    acceleration: float
    overhead_s: float
    # Per speed override and joint: the speed v, the distance v²/a from which it cruises, v/a.
    _profiles: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    def duration(self, q_from: np.ndarray, q_to: np.ndarray, speed_percent: float) -> float:
        """Seconds from command to standstill for a joint move ``q_from`` → ``q_to`` (rad)."""
        a = float(self.acceleration)
        profile = self._profiles.get(speed_percent)
        if profile is None:
            v = self.speeds * (speed_percent / 100.0)
            profile = self._profiles[speed_percent] = list(zip(v.tolist(), (v * v / a).tolist(), (v / a).tolist()))
        # Joint by joint in floats (six joints: cheaper than numpy's calls, the same arithmetic).
        t = 0.0
        for q1, q0, (v, cruise_from, brake_s) in zip(np.asarray(q_to, dtype=float).tolist(),
                                                   np.asarray(q_from, dtype=float).tolist(), profile):
            distance = abs(q1 - q0)
            # Reaches full speed: accelerate, cruise, brake; else accelerate and brake.
            t = max(t, distance / v + brake_s if distance >= cruise_from else 2.0 * math.sqrt(distance / a))
        return t + self.overhead_s


@dataclass(frozen=True)
class PoseCycle:
    """The robot time of a night's stored poses on a simulated cell (s), as the cell's clock counts it.

    Each pose is approached through its back stop ``back_rad`` below (two joint moves of
    ``timing`` at ``speed_percent``), then the fixed ``settle_s``, then the reading's frames:
    ``frame_s`` (exposure and transfer) per frame of both cameras when they are triggered together
    (``simultaneous``), twice that when they take their frames one after the other; a back stop
    passed without stopping (``blend``, :class:`~linecal_env.backend.BlendedBackStop`) saves the
    first move's overhead. Adjustment
    jogs, a roll's nominal reading beyond ``frames``, pauses and retries are not in it: a night
    spends more (docs/BENCHMARKS.md compares the two).
    """

    timing: MotionTiming
    speed_percent: float
    settle_s: float
    frame_s: float
    simultaneous: bool
    blend: bool = False

    def pose_seconds(self, joints: np.ndarray, back_rad: float, frames: int) -> np.ndarray:
        """Seconds (N,) of each of ``joints`` (N, 6) rad, visited in that order (the first from its back stop)."""
        joints = np.asarray(joints, dtype=float)
        reading = self.settle_s + frames * self.frame_s * (1 if self.simultaneous else 2)
        out = np.empty(len(joints))
        previous = joints[0] - back_rad if len(joints) else np.zeros(6)
        for k, q in enumerate(joints):
            stop = q - back_rad  # the back stop; q itself without one
            moves = 0.0
            if back_rad > 0:
                moves = self.timing.duration(previous, stop, self.speed_percent) - self.blend * self.timing.overhead_s
            out[k] = moves + self.timing.duration(stop if back_rad > 0 else previous, q, self.speed_percent) + reading
            previous = q
        return out
