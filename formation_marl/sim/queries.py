"""Queries of the World: contacts (counted from pymunk's collision callbacks), clearance to
the nearest obstacle or wall, and the comms model (range and scheduled loss).

Nearest-obstacle queries use pymunk's spatial index (``point_query_nearest``, its C call in
``sim/fastcalls.py``) from the last distance found, so in free space one bounded query finds
the nearest shape again; any search radius gives the brute-force minimum's distance.
"""

from __future__ import annotations

import math

import pymunk

from formation_marl.sim.fastcalls import CALLS as _cp
from formation_marl.sim.physics import (
    CAT_OBSTACLE,
    COLLISION_KINDS,
    OBSTACLE_CT,
    ROBOT_CT,
    WALL_CT,
    Physics,
)

#: Clearance (m) reported when there is no obstacle or wall at all.
NO_OBSTACLE_CLEARANCE = 1000.0

_NEVER = -2  # a step index no contact event carries


class Queries:
    """Contacts, clearances and comms of a :class:`~formation_marl.sim.physics.Physics`
    world's robots; every method answers for all robots at once, rows in
    :attr:`Physics.names` order (leader first).

    Reads the physics' space, robots (positions, configs), obstacles, walls and time; holds
    only the contact counters (updated by pymunk's callbacks during the substeps) and the
    nearest-obstacle search hints.
    """

    def __init__(self, physics: Physics):
        self.physics = physics
        n = len(physics.robots)
        #: contacts begun since reset, per robot and kind (COLLISION_KINDS order)
        self._counts = [[0] * len(COLLISION_KINDS) for _ in range(n)]
        self._touching = [0] * n  # contacts in progress
        self._touch_step = [_NEVER] * n  # the step in which a contact last began or ended
        for kind, ct in (("obstacle", OBSTACLE_CT), ("wall", WALL_CT), ("robot", ROBOT_CT)):
            physics.space.on_collision(ROBOT_CT, ct, begin=self._on_begin,
                                       separate=self._on_separate,
                                       data=COLLISION_KINDS.index(kind))
        # nearest-obstacle queries: spatial index, obstacle shapes only
        self._obstacle_index = {_cp.shape_key(shape): i
                                for i, shape in enumerate(physics.obstacle_shapes)}
        self._nearest = _cp.nearest_query(physics.space, pymunk.ShapeFilter(mask=CAT_OBSTACLE))
        #: first search radius (m) of the nearest-obstacle query (any value is exact)
        self._near_radius = max(1.0, float(physics.scenario.sensor.max_range))
        self._near_d = [math.inf] * n  # distance (m) to the nearest obstacle, last query
        #: each follower's formation-leader row (comms)
        self._link = [physics.robot_index(rb.cfg.leader) for rb in physics.robots[1:]]

    def _on_begin(self, arbiter: pymunk.Arbiter, space: pymunk.Space, kind: int) -> None:
        step = self.physics.step_count  # the step being taken
        for shape in arbiter.shapes:
            rb = self.physics.shape_robot.get(shape)
            if rb is not None:
                k = rb.index
                self._counts[k][kind] += 1
                self._touching[k] += 1
                self._touch_step[k] = step

    def _on_separate(self, arbiter: pymunk.Arbiter, space: pymunk.Space, kind: int) -> None:
        step = self.physics.step_count
        for shape in arbiter.shapes:
            rb = self.physics.shape_robot.get(shape)
            if rb is not None and self._touching[rb.index] > 0:
                self._touching[rb.index] -= 1
                self._touch_step[rb.index] = step

    def contacts(self) -> tuple[list[bool], list[tuple[int, ...]]]:
        """``(collided, counts)`` of every robot: whether it touched anything (obstacle,
        robot, wall) during the last step (a contact in progress at its start, begun or
        ended in it), and the contacts begun since reset per kind (``COLLISION_KINDS``
        order)."""
        last = self.physics.step_count - 1
        collided = [n > 0 or s == last for n, s in zip(self._touching, self._touch_step,
                                                       strict=False)]
        return collided, [tuple(c) for c in self._counts]

    def _nearest_obstacle_at(self, x: float, y: float, hint: float = 0.0) -> tuple[float, int]:
        """``(distance, index)`` of the obstacle surface nearest to ``(x, y)`` (m; negative
        inside), ``(inf, -1)`` without obstacles.

        Uses pymunk's spatial index (``point_query_nearest``) within :attr:`_near_radius`
        plus ``hint`` (m, e.g. the distance found from a nearby point) first and, only when
        nothing is that close, an unbounded query. Any hit within a radius is the global
        nearest, and both evaluate ``cpShapePointQuery`` like a loop over every shape, so
        distances are bit-identical to the brute-force minimum whatever the radius (on an
        exact tie the index may be another tied obstacle).
        """
        if not self._obstacle_index:
            return math.inf, -1
        query = self._nearest
        hit = query((x, y), self._near_radius + hint) if hint < math.inf else None
        if hit is None:
            hit = query((x, y), math.inf)
        return hit[0], self._obstacle_index[hit[1]]

    def clearances(self) -> tuple[list[float], list[int]]:
        """``(clearance, nearest)`` of every robot now: the distance (m) from its hull to the
        nearest obstacle or wall surface (negative when overlapping;
        :data:`NO_OBSTACLE_CLEARANCE` if the world has neither), and the index into
        :attr:`Physics.obstacles` of the closest obstacle (walls excluded; -1 without
        obstacles)."""
        phys = self.physics
        bounds, radius = phys.bounds, phys.radius
        nearest_at, hints = self._nearest_obstacle_at, self._near_d
        clearance, nearest = [], []
        for k, rb in enumerate(phys.robots):
            x, y = rb.snap[:2]
            # first search radius: the last distance found plus _near_radius, so that in
            # free space a single bounded query finds the nearest obstacle again
            best, best_i = nearest_at(x, y, max(hints[k], 0.0))
            hints[k] = best
            if bounds is not None:
                xmin, xmax, ymin, ymax = bounds
                best = min(best, x - xmin, xmax - x, y - ymin, ymax - y)
            clearance.append(NO_OBSTACLE_CLEARANCE if best == math.inf else best - radius)
            nearest.append(best_i)
        return clearance, nearest

    def comms(self) -> list[bool]:
        """Whether each robot's link to its formation leader is up now (range and scheduled
        loss of :class:`~formation_marl.sim.config.CommsConfig`); always true for the
        leader."""
        phys = self.physics
        comms = phys.scenario.comms
        t = phys.t
        lossy = comms.loss_start_s is not None and comms.loss_start_s <= t < comms.loss_end_s
        robots = phys.robots
        out = [True]
        for rb, k in zip(robots[1:], self._link, strict=False):
            if lossy and rb.name in comms.loss_followers:
                out.append(False)
                continue
            # (other - position).length of pymunk's Vec2d on the snapshot positions
            ox, oy = robots[k].snap[:2]
            x, y = rb.snap[:2]
            dx, dy = ox - x, oy - y
            out.append(math.sqrt(dx**2 + dy**2) <= comms.range_m)
        return out
