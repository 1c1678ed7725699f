"""Onboard range finder (paper Section 2.3, Figs. 3-4) on a pymunk space.

``n_rays`` rays leave the robot's axle midpoint M at fixed body-frame angles (ascending, CCW
positive, see :meth:`formation_marl.sim.config.SensorConfig.ray_angles`) and return the distance
to the first shape hit, or ``max_range`` (= ``r_d``) when nothing is within range. Each ray is one
``Space.segment_query_first`` with the robot's own ``ShapeFilter`` group, so the robot never sees
its own hull (pymunk 7 queries also hit sensor shapes; the world creates none).

The paper's sensor is noiseless; optional Gaussian noise (std ``noise_std`` m, added to hits and
clipped to ``[0, max_range]``) and dropout (each ray independently reads ``max_range`` with
probability ``dropout_prob``) are drawn from the generator passed in (the env's), fixed-size
draws so the random stream does not depend on what was hit.
"""

from __future__ import annotations

import math

import numpy as np
import pymunk

from formation_marl.sim.config import SensorConfig


class RangeFinder:
    """Ray caster for one sensor configuration (shared by all robots of a world).

    Attributes:
        angles: body-frame ray angles (rad, ascending), ``(n_rays,)``.
        max_range: ``r_d`` (m).
    """

    def __init__(self, config: SensorConfig):
        self.config = config
        self.angles = config.ray_angles()
        self.angles.flags.writeable = False
        self.max_range = float(config.max_range)
        self._cos = np.cos(self.angles)
        self._sin = np.sin(self.angles)

    @property
    def n_rays(self) -> int:
        return len(self.angles)

    def cast(self, space: pymunk.Space, x: float, y: float, heading: float,
             shape_filter: pymunk.ShapeFilter) -> np.ndarray:
        """Noiseless ranges (m) from ``(x, y)`` with body heading ``heading`` (rad)."""
        R = self.max_range
        ranges = np.full(self.n_rays, R)
        # Cheap early out: nothing (other than filtered shapes) within R of the origin.
        if not space.point_query((x, y), R, shape_filter):
            return ranges
        c, s = math.cos(heading), math.sin(heading)
        ex = x + R * (c * self._cos - s * self._sin)
        ey = y + R * (s * self._cos + c * self._sin)
        query = space.segment_query_first
        start = (x, y)
        for i in range(self.n_rays):
            hit = query(start, (float(ex[i]), float(ey[i])), 0.0, shape_filter)
            if hit is not None:
                ranges[i] = hit.alpha * R
        return ranges

    def corrupt(self, ranges: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Apply the configured noise and dropout in place (no draws when both are off)."""
        cfg = self.config
        R = self.max_range
        if cfg.noise_std > 0.0:
            noise = rng.normal(0.0, cfg.noise_std, size=ranges.shape)
            hit = ranges < R
            ranges[hit] += noise[hit]
            np.clip(ranges, 0.0, R, out=ranges)
        if cfg.dropout_prob > 0.0:
            ranges[rng.random(ranges.shape) < cfg.dropout_prob] = R
        return ranges

    def scan(self, space: pymunk.Space, x: float, y: float, heading: float,
             shape_filter: pymunk.ShapeFilter, rng: np.random.Generator) -> np.ndarray:
        """:meth:`cast` followed by :meth:`corrupt`: ``(n_rays,)`` float64 in ``[0, max_range]``."""
        return self.corrupt(self.cast(space, x, y, heading, shape_filter), rng)
