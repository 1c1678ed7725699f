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
(``bounds``), :meth:`RangeFinder.cast` skips the rays that cannot touch any of them (angular
sectors per nearby shape, :meth:`RangeFinder.candidate_rays`, conservative by
:data:`PREFILTER_MARGIN_M` and :data:`PREFILTER_MARGIN_RAD`); the rays it does cast are the same
``segment_query_first`` calls with the same end points, so every range is bit-identical.
"""

from __future__ import annotations

import math
from bisect import bisect_left, bisect_right
from collections.abc import Iterable

import numpy as np
import pymunk

from formation_marl.sim.config import SensorConfig
from formation_marl.sim.fastcalls import CALLS
from formation_marl.sim.physics import Physics

#: Safety margin (m) of the ray prefilter: a ray is cast if it passes within a bounding circle
#: grown by this much (or this close to a wall), so rounding can never skip a real hit.
PREFILTER_MARGIN_M = 1e-6
#: Angular safety margin (rad) added to every prefilter sector (rounding of bearings).
PREFILTER_MARGIN_RAD = 1e-7
#: Ray prefilter: robots x (moving obstacles + robots) from which the step's dynamic circles
#: are reduced per robot by one numpy distance test (below it a Python loop is cheaper).
_NEAR_BATCH_MIN = 96

_HALF_PI = 0.5 * math.pi
_TWO_PI = 2.0 * math.pi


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
        self._angle_list = self.angles.tolist()
        self._n = len(self._angle_list)
        #: whether :meth:`corrupt` changes anything (noise or dropout configured)
        self.noisy = config.noise_std > 0.0 or config.dropout_prob > 0.0

    @property
    def n_rays(self) -> int:
        return len(self.angles)

    def cast(self, space: pymunk.Space, x: float, y: float, heading: float,
             shape_filter: pymunk.ShapeFilter, *, circles: Iterable | None = None,
             bounds: tuple[float, float, float, float] | None = None,
             rays: list[int] | None = None, caster=None) -> np.ndarray:
        """Noiseless ranges (m) from ``(x, y)`` with body heading ``heading`` (rad).

        ``circles`` (optional, ``(cx, cy, rho)`` rows, m) must enclose every shape the filter
        lets a ray hit except the walls, whose box ``(xmin, xmax, ymin, ymax)`` is ``bounds``
        (``None``: no walls). With them only the rays of :meth:`candidate_rays` are queried;
        the result is the same as without. ``rays`` (optional) are those candidate ray
        indices already computed; then ``circles`` and ``bounds`` are not used. ``caster``
        (optional) is a :mod:`~formation_marl.sim.fastcalls` ``segment_caster(space,
        shape_filter)`` to reuse (the same query, bit-identical ranges)."""
        if rays is None:
            if circles is None:
                # Cheap early out: nothing (other than filtered shapes) within R of the origin.
                if space.point_query_nearest((x, y), self.max_range, shape_filter) is None:
                    return np.full(self._n, self.max_range)
                rays = range(self._n)
            else:
                rays = self.candidate_rays(x, y, heading, circles, bounds)
        return self.cast_rays(x, y, heading, rays,
                              caster or CALLS.segment_caster(space, shape_filter))

    def cast_rays(self, x: float, y: float, heading: float, rays: Iterable[int],
                  caster, out: np.ndarray | None = None) -> np.ndarray:
        """:meth:`cast` of the rays ``rays`` only (the others read ``max_range``) with the
        :mod:`~formation_marl.sim.fastcalls` ``segment_caster`` ``caster``; into ``out``
        (``(n_rays,)`` float64) when given."""
        R = self.max_range
        if out is None:
            ranges = np.full(self._n, R)
        else:
            ranges = out
            ranges.fill(R)
        if not rays:
            return ranges
        c, s = math.cos(heading), math.sin(heading)
        start = (x, y)
        cs = self._cs
        for i in rays:
            # the ray's end point, x + R (c cos a_i - s sin a_i) etc. in Python floats (the
            # same IEEE operations, hence the same bits, as the numpy form)
            ci, si = cs[i]
            alpha = caster(start, (x + R * (c * ci - s * si), y + R * (s * ci + c * si)))
            if alpha is not None:
                ranges[i] = alpha * R
        return ranges

    def reach2(self, rho: float) -> float:
        """Squared distance (m^2) beyond which a circle of radius ``rho`` is out of every ray's
        reach: ``(max_range + rho + PREFILTER_MARGIN_M)^2``."""
        far = self.max_range + (rho + PREFILTER_MARGIN_M)
        return far * far

    def candidate_rays(self, x: float, y: float, heading: float, circles: Iterable,
                       bounds: tuple[float, float, float, float] | None) -> list[int]:
        """Ascending indices of the rays that may hit a circle of ``circles`` or a wall.

        ``circles``: ``(cx, cy, rho)`` tuples (m) enclosing every shape a ray can hit other
        than the walls, whose box ``(xmin, xmax, ymin, ymax)`` is ``bounds`` (``None``: no
        walls); a 4th element, if present, must be :meth:`reach2` of ``rho`` (precomputed by
        callers that reuse circles). Conservative (a superset): every shape is grown by
        :data:`PREFILTER_MARGIN_M` and every angular sector by :data:`PREFILTER_MARGIN_RAD`, so
        rounding never drops a ray that a ``segment_query_first`` would report as a hit (for
        ``|heading|`` below ~1e8 rad: beyond that the float bearing differences lose more than
        the angular margin; a World's headings would need years of spinning to get there).

        Sector form (cost per nearby shape, not per ray x shape): a circle whose centre lies
        at distance ``D`` in ``(rho, R + rho)`` is met only by rays within ``asin(rho / D)`` of
        its bearing; the wall ``x = xmin`` at distance ``g < R`` only by rays within
        ``acos(g / R)`` of the -x direction (their end point passes the wall), and likewise for
        the other three walls. A sensor inside a grown circle or beyond a wall needs every
        ray. The sectors become index ranges by bisection of the ascending body angles.
        """
        R, eps, n = self.max_range, PREFILTER_MARGIN_M, self._n
        sectors = []  # (world bearing, half-width) (rad)
        if bounds is not None:
            xmin, xmax, ymin, ymax = bounds
            g0, g1, g2, g3 = x - xmin - eps, xmax - eps - x, y - ymin - eps, ymax - eps - y
            if g0 < R or g1 < R or g2 < R or g3 < R:
                if g0 <= 0.0 or g1 <= 0.0 or g2 <= 0.0 or g3 <= 0.0:
                    return list(range(n))
                if g0 < R:
                    sectors.append((math.pi, math.acos(g0 / R)))
                if g1 < R:
                    sectors.append((0.0, math.acos(g1 / R)))
                if g2 < R:
                    sectors.append((-_HALF_PI, math.acos(g2 / R)))
                if g3 < R:
                    sectors.append((_HALF_PI, math.acos(g3 / R)))
        for circle in circles:
            dx = circle[0] - x
            dy = circle[1] - y
            d2 = dx * dx + dy * dy
            if d2 >= (circle[3] if len(circle) > 3 else self.reach2(circle[2])):
                continue
            reach = circle[2] + eps
            if d2 <= reach * reach:
                return list(range(n))
            sectors.append((math.atan2(dy, dx), math.asin(reach / math.sqrt(d2))))
        if not sectors:
            return []
        angles, pi = self._angle_list, math.pi
        need: set[int] | None = None if len(sectors) == 1 else set()
        for bearing, half in sectors:
            half += PREFILTER_MARGIN_RAD
            if half >= pi:
                return list(range(n))
            lo = (bearing - heading - half + pi) % _TWO_PI - pi  # body frame, [-pi, pi]
            hi = lo + 2.0 * half
            i0 = bisect_left(angles, lo)
            if hi < pi:
                rays = range(i0, bisect_right(angles, hi))
                if need is None:
                    return list(rays)
                need.update(rays)
            else:  # the sector wraps past +pi: [-pi, hi - 2 pi] and [lo, pi)
                head = range(bisect_right(angles, hi - _TWO_PI))
                if need is None:
                    return [*head, *range(i0, n)]
                need.update(head)
                need.update(range(i0, n))
        return sorted(need)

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
             circles: Iterable | None = None,
             bounds: tuple[float, float, float, float] | None = None,
             rays: list[int] | None = None, caster=None) -> np.ndarray:
        """:meth:`cast` followed by :meth:`corrupt`: ``(n_rays,)`` float64 in ``[0, max_range]``."""
        ranges = self.cast(space, x, y, heading, shape_filter, circles=circles, bounds=bounds,
                           rays=rays, caster=caster)
        return self.corrupt(ranges, rng) if self.noisy else ranges


class Sensing:
    """The range finders of a :class:`~formation_marl.sim.physics.Physics` world's followers,
    with the ray prefilter: a grid of static-obstacle bounding circles (built lazily) and the
    moving obstacles' and robots' circles at the time of the scan.

    Reads the physics' space, robots (positions, shape groups), obstacles and Generator (for
    noise). Attributes: ``range_finder`` (the shared :class:`RangeFinder`), ``ray_angles``
    (its body-frame angles, rad, ascending), ``ray_filters`` (each robot's ``ShapeFilter``,
    :attr:`Physics.names` order: its rays skip its own hull).
    """

    def __init__(self, physics: Physics):
        self.physics = physics
        self.range_finder = RangeFinder(physics.scenario.sensor)
        self.ray_angles = self.range_finder.angles
        self.ray_filters = [pymunk.ShapeFilter(group=rb.group) for rb in physics.robots]
        self._casters = [CALLS.segment_caster(physics.space, f) for f in self.ray_filters]
        self._build_ray_circles()

    def _build_ray_circles(self) -> None:
        """Bounding circles ``(cx, cy, rho)`` (m) of every shape a ray can hit but the walls:
        static obstacles (for the grid cells, :meth:`_static_ray_circles`) and the radii of
        the moving obstacles (their centres move)."""
        phys = self.physics
        static, moving = [], []
        for st, shape in zip(phys.obstacles, phys.obstacle_shapes, strict=True):
            # body-frame geometry: static shapes live in the world frame (body at the origin)
            centre = (0.0, 0.0) if st.moving else (float(st.position[0]), float(st.position[1]))
            if isinstance(shape, pymunk.Circle):
                ox, oy = shape.offset
                rho = math.hypot(ox - centre[0], oy - centre[1]) + shape.radius
            else:
                rho = max(math.hypot(v.x - centre[0], v.y - centre[1])
                          for v in shape.get_vertices()) + shape.radius
            rho = max(rho, st.bounding_radius)
            if st.moving:
                moving.append(rho)
            else:
                static.append((float(st.position[0]), float(st.position[1]), rho))
        self._ray_static = np.array(static, dtype=float).reshape(-1, 3)
        reach2 = self.range_finder.reach2
        self._ray_moving = [(rho, reach2(rho)) for rho in moving]  # (rho, reach2)
        self._ray_robot = (phys.radius, reach2(phys.radius))
        #: side (m) of the static-obstacle grid cells of the ray prefilter
        self._ray_cell_m = max(self.range_finder.max_range, 0.25)
        self._ray_grid: dict[tuple[int, int], list[tuple[float, ...]]] = {}

    def _static_ray_circles(self, i: int, j: int) -> list[tuple[float, ...]]:
        """Static obstacles' bounding circles that a ray cast from anywhere in grid cell
        ``(i, j)`` (``[i G, (i + 1) G] x [j G, (j + 1) G]``, ``G`` = :attr:`_ray_cell_m`) may
        reach: centre within ``max_range + rho`` of the cell (grown by 1 mm), cached per cell."""
        cell = self._ray_grid.get((i, j))
        if cell is None:
            S = self._ray_static
            g, pad = self._ray_cell_m, 1e-3
            x0, x1, y0, y1 = i * g - pad, (i + 1) * g + pad, j * g - pad, (j + 1) * g + pad
            dx = np.maximum(np.maximum(x0 - S[:, 0], S[:, 0] - x1), 0.0)
            dy = np.maximum(np.maximum(y0 - S[:, 1], S[:, 1] - y1), 0.0)
            reach = self.range_finder.max_range + S[:, 2] + pad
            keep = dx * dx + dy * dy < reach * reach
            reach2 = self.range_finder.reach2
            cell = [(cx, cy, rho, reach2(rho)) for cx, cy, rho in S[keep].tolist()]
            self._ray_grid[(i, j)] = cell
        return cell

    def _dynamic_circles(self) -> list[tuple[float, float, float, float]]:
        """``(cx, cy, rho, reach2)`` of the moving obstacles, then of every robot's hull
        (:attr:`Physics.names` order), at their positions now."""
        dyn = [(x, y, rho, reach2)
               for (x, y), (rho, reach2) in zip(self.physics.moving_xy, self._ray_moving,
                                                strict=False)]
        r, r2 = self._ray_robot
        dyn += [(*rb.snap[:2], r, r2) for rb in self.physics.robots]
        return dyn

    def ray_circles(self, robot: int, x: float, y: float) -> list[tuple[float, ...]]:
        """Bounding circles ``(cx, cy, rho, reach2)`` (``RangeFinder.candidate_rays``) that the
        rays of robot row ``robot`` from ``(x, y)`` may hit now: the static obstacles near
        its grid cell, every moving obstacle and every other robot's hull (never its own)."""
        g = self._ray_cell_m
        k = len(self._ray_moving) + robot
        dyn = self._dynamic_circles()
        return self._static_ray_circles(math.floor(x / g), math.floor(y / g)) + dyn[:k] \
            + dyn[k + 1:]

    def _near_lists(self, dyn: list[tuple[float, ...]]) -> list[list[int]]:
        """For every robot, the indices into ``dyn`` (:meth:`_dynamic_circles`) of the
        circles whose centre is within ray reach of it, own hull excluded: one numpy test, a
        superset of the exact ``d2 < reach2`` test of ``RangeFinder.candidate_rays``."""
        n_mov = len(self._ray_moving)
        n_rob = len(dyn) - n_mov
        D = np.array(dyn)
        dx = D[None, :, 0] - D[n_mov:, None, 0]
        dy = D[None, :, 1] - D[n_mov:, None, 1]
        near = dx * dx + dy * dy < D[None, :, 3] * (1.0 + 1e-9)
        own = np.arange(n_rob)
        near[own, n_mov + own] = False
        lists: list[list[int]] = [[] for _ in range(n_rob)]
        rows, cols = np.nonzero(near)
        for i, j in zip(rows.tolist(), cols.tolist(), strict=True):
            lists[i].append(j)
        return lists

    def scans(self) -> np.ndarray:
        """Range-finder readings of every follower now: a fresh ``(n_followers, n_rays)``
        float64 array in ``[0, max_range]`` (``max_range`` = no hit), rows in
        :attr:`Physics.followers` order, rays from M at body angles :attr:`ray_angles`.
        Noise and dropout are drawn per follower, in that order."""
        phys = self.physics
        rf = self.range_finder
        followers = phys.robots[1:]
        out = np.empty((len(followers), rf.n_rays))
        dyn = self._dynamic_circles()
        n_mov = len(self._ray_moving)
        # many robots x circles: reduce the dynamic circles per robot by one numpy test
        near = self._near_lists(dyn) if len(phys.robots) * len(dyn) >= _NEAR_BATCH_MIN \
            else None
        g, bounds, casters = self._ray_cell_m, phys.bounds, self._casters
        for i, rb in enumerate(followers):
            x, y, a = rb.snap[:3]
            k = rb.index
            static = self._static_ray_circles(math.floor(x / g), math.floor(y / g))
            if near is None:
                circles = static + dyn[:n_mov + k] + dyn[n_mov + k + 1:]
            else:
                circles = static + [dyn[j] for j in near[k]]
            ranges = rf.cast_rays(x, y, a, rf.candidate_rays(x, y, a, circles, bounds),
                                  casters[k], out=out[i])
            if rf.noisy:
                rf.corrupt(ranges, phys.rng)
        return out
