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

Speed: given bounding circles of everything the rays may hit (``circles``) and the wall box
(``bounds``), :meth:`RangeFinder.cast` skips the rays that cannot touch any of them (a cheap
numpy test, conservative by :data:`PREFILTER_MARGIN_M`); the rays it does cast are the same
``segment_query_first`` calls with the same end points, so every range is bit-identical.
"""

from __future__ import annotations

import math

import numpy as np
import pymunk

from formation_marl.sim.config import SensorConfig

#: Safety margin (m) of the ray prefilter: a ray is cast if it passes within a bounding circle
#: grown by this much (or this close to a wall), so rounding can never skip a real hit.
PREFILTER_MARGIN_M = 1e-6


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
        # the same values as Python floats (scalar end points of the few rays actually cast)
        self._cs = tuple(zip(self._cos.tolist(), self._sin.tolist(), strict=True))

    @property
    def n_rays(self) -> int:
        return len(self.angles)

    def cast(self, space: pymunk.Space, x: float, y: float, heading: float,
             shape_filter: pymunk.ShapeFilter, *, circles: np.ndarray | None = None,
             bounds: tuple[float, float, float, float] | None = None,
             rays: list[int] | None = None) -> np.ndarray:
        """Noiseless ranges (m) from ``(x, y)`` with body heading ``heading`` (rad).

        ``circles`` (optional, ``(M, 3)``: centre x, y and radius, m) must enclose every shape
        the filter lets a ray hit except the walls, whose box ``(xmin, xmax, ymin, ymax)`` is
        ``bounds`` (``None``: no walls). With them only the rays that pass within a circle or
        reach a wall are queried; the result is the same as without. ``rays`` (optional)
        are those candidate ray indices already computed (:meth:`candidate_rays_many`); then
        ``circles`` and ``bounds`` are not used."""
        R = self.max_range
        ranges = np.full(self.n_rays, R)
        if rays is None:
            if circles is None:
                # Cheap early out: nothing (other than filtered shapes) within R of the origin.
                if space.point_query_nearest((x, y), R, shape_filter) is None:
                    return ranges
                rays = range(self.n_rays)
            else:
                rays = self._candidate_rays(x, y, heading, circles, bounds)
        if not rays:
            return ranges
        c, s = math.cos(heading), math.sin(heading)
        query = space.segment_query_first
        start = (x, y)
        cs = self._cs
        for i in rays:
            # the ray's end point, x + R (c cos a_i - s sin a_i) etc. in Python floats (the
            # same IEEE operations, hence the same bits, as the numpy form)
            ci, si = cs[i]
            hit = query(start, (x + R * (c * ci - s * si), y + R * (s * ci + c * si)), 0.0,
                        shape_filter)
            if hit is not None:
                ranges[i] = hit.alpha * R
        return ranges

    def _candidate_rays(self, x: float, y: float, heading: float, circles: np.ndarray,
                        bounds: tuple[float, float, float, float] | None) -> list[int]:
        """Indices of the rays that may hit a circle of ``circles`` or a wall (conservative)."""
        R, eps = self.max_range, PREFILTER_MARGIN_M
        need = None
        if bounds is not None:
            xmin, xmax, ymin, ymax = bounds
            if not (xmin + R + eps < x < xmax - R - eps and ymin + R + eps < y < ymax - R - eps):
                # a segment whose bounding box stays strictly inside the box misses the walls
                c, s = math.cos(heading), math.sin(heading)
                ex = x + R * (c * self._cos - s * self._sin)
                ey = y + R * (s * self._cos + c * self._sin)
                lo, hi = xmin + eps, xmax - eps
                need = (np.minimum(ex, x) <= lo) | (np.maximum(ex, x) >= hi)
                lo, hi = ymin + eps, ymax - eps
                need |= (np.minimum(ey, y) <= lo) | (np.maximum(ey, y) >= hi)
        if len(circles):
            rx = circles[:, 0] - x
            ry = circles[:, 1] - y
            reach = circles[:, 2] + eps
            d2 = rx * rx + ry * ry
            near = d2 < (R + reach) ** 2
            if near.any():
                rx, ry, reach, d2 = rx[near], ry[near], reach[near], d2[near]
                c, s = math.cos(heading), math.sin(heading)
                ux = (c * self._cos - s * self._sin)[:, None]
                uy = (s * self._cos + c * self._sin)[:, None]
                proj = ux * rx + uy * ry  # (rays, circles): centre along the ray
                t = np.clip(proj, 0.0, R)  # closest point of the segment
                hit = ((d2 - 2.0 * t * proj + t * t) <= reach * reach).any(axis=1)
                need = hit if need is None else need | hit
        if need is None:
            return []
        return np.flatnonzero(need).tolist()

    def candidate_rays_many(self, xs, ys, headings, circles: np.ndarray, near: np.ndarray,
                            bounds: tuple[float, float, float, float] | None
                            ) -> list[list[int]]:
        """:meth:`_candidate_rays` of several sensors in one batch of numpy operations.

        Sensor ``k`` sits at ``(xs[k], ys[k])`` (m) with heading ``headings[k]`` (rad) and may
        see the circles ``circles[near[k]]`` (``near``: ``(K, M)`` bool). Every element is
        computed with the same operations in the same order as the one-sensor method, so the
        returned lists (ascending ray indices) are identical to it."""
        R, eps = self.max_range, PREFILTER_MARGIN_M
        n = len(xs)
        out: list[list[int]] = [[] for _ in range(n)]
        walls = []
        if bounds is not None:
            xmin, xmax, ymin, ymax = bounds
            walls = [k for k, (x, y) in enumerate(zip(xs, ys, strict=True))
                     if not (xmin + R + eps < x < xmax - R - eps
                             and ymin + R + eps < y < ymax - R - eps)]
        ri, ci = np.nonzero(near)
        if not walls and not len(ri):
            return out
        need = np.zeros((n, self.n_rays), dtype=bool)
        C = np.array([math.cos(h) for h in headings])[:, None]
        S = np.array([math.sin(h) for h in headings])[:, None]
        X = np.array(xs, dtype=float)
        Y = np.array(ys, dtype=float)
        UX = C * self._cos - S * self._sin  # (K, rays) ray directions, world frame
        UY = S * self._cos + C * self._sin
        if walls:
            # a segment whose bounding box stays strictly inside the box misses the walls
            k = np.array(walls, dtype=np.intp)
            x, y = X[k, None], Y[k, None]
            ex = x + R * UX[k]
            ey = y + R * UY[k]
            lo, hi = xmin + eps, xmax - eps
            wall = (np.minimum(ex, x) <= lo) | (np.maximum(ex, x) >= hi)
            lo, hi = ymin + eps, ymax - eps
            wall |= (np.minimum(ey, y) <= lo) | (np.maximum(ey, y) >= hi)
            need[k] = wall
        if len(ri):
            rx = circles[ci, 0] - X[ri]
            ry = circles[ci, 1] - Y[ri]
            reach = circles[ci, 2] + eps
            d2 = rx * rx + ry * ry
            keep = d2 < (R + reach) ** 2
            if keep.any():
                ri, rx, ry, reach, d2 = ri[keep], rx[keep], ry[keep], reach[keep], d2[keep]
                proj = UX[ri] * rx[:, None] + UY[ri] * ry[:, None]  # (pairs, rays)
                t = np.minimum(np.maximum(proj, 0.0), R)  # np.clip(proj, 0, R), cheaper
                hit = (d2[:, None] - 2.0 * t * proj + t * t) <= (reach * reach)[:, None]
                # ri is sorted (row-major nonzero): one OR-reduction per run of equal rows
                starts = np.flatnonzero(np.concatenate(([True], ri[1:] != ri[:-1])))
                need[ri[starts]] |= np.logical_or.reduceat(hit, starts, axis=0)
        rr, cc = np.nonzero(need)
        for r, c in zip(rr.tolist(), cc.tolist(), strict=True):
            out[r].append(c)
        return out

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
             shape_filter: pymunk.ShapeFilter, rng: np.random.Generator, *,
             circles: np.ndarray | None = None,
             bounds: tuple[float, float, float, float] | None = None,
             rays: list[int] | None = None) -> np.ndarray:
        """:meth:`cast` followed by :meth:`corrupt`: ``(n_rays,)`` float64 in ``[0, max_range]``."""
        return self.corrupt(self.cast(space, x, y, heading, shape_filter, circles=circles,
                                      bounds=bounds, rays=rays), rng)
