"""Queries of the World: contacts (counted from pymunk's collision callbacks), clearance to
the nearest obstacle or wall, the comms model (range and scheduled loss), and the per-step
readout of every follower.

Nearest-obstacle queries use pymunk's spatial index (``point_query_nearest``, its C call in
``sim/fastcalls.py``) from the last distance found, so in free space one bounded query finds
the nearest shape again; any search radius gives the brute-force minimum's distance.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
import pymunk

from formation_marl.sim.fastcalls import CALLS as _cp
from formation_marl.sim.physics import (
    CAT_OBSTACLE,
    OBSTACLE_CT,
    ROBOT_CT,
    WALL_CT,
    _Robot,
)

#: Clearance (m) reported when there is no obstacle or wall at all.
NO_OBSTACLE_CLEARANCE = 1000.0


class FollowerReadout(NamedTuple):
    """Per-step data of every follower (:attr:`World.followers` order) from one call of
    :meth:`World.follower_readout`; each field equals the per-robot accessor's value."""

    comms: list[bool]                    # comms_up
    torque: list[tuple[float, float]]    # applied_torque (N m, right, left)
    clearance: list[float]               # min_clearance (m)
    nearest: list[int]                   # nearest_obstacle
    collided: list[bool]                 # collisions_this_step
    collisions: list[int]                # collision_count



class Queries:
    """Contacts, clearances, comms and the followers' readout of a
    :class:`~formation_marl.sim.physics.Physics` world (a part of
    :class:`~formation_marl.sim.world.World`)."""

    def _init_queries(self) -> None:
        for kind, ct in (("obstacle", OBSTACLE_CT), ("wall", WALL_CT), ("robot", ROBOT_CT)):
            self.space.on_collision(ROBOT_CT, ct, begin=self._on_begin,
                                    separate=self._on_separate, data=kind)

        self._clear_cache: dict[str, tuple[int, float, int]] = {}
        # nearest-obstacle queries (min_clearance): spatial index, obstacle shapes only
        self._obstacle_filter = pymunk.ShapeFilter(mask=CAT_OBSTACLE)
        self._obstacle_index = {_cp.shape_key(shape): i
                                for i, shape in enumerate(self._obstacle_shapes)}
        self._nearest = _cp.nearest_query(self.space, self._obstacle_filter)
        #: first search radius (m) of the nearest-obstacle query (any value is exact)
        self._near_radius = max(1.0, float(self.scenario.sensor.max_range))

    def _on_begin(self, arbiter: pymunk.Arbiter, space: pymunk.Space, kind: str) -> None:
        for shape in arbiter.shapes:
            rb = self._shape_robot.get(shape)
            if rb is not None:
                rb.counts[kind] += 1
                rb.n_contacts += 1
                rb.touching += 1
                rb.touched_this_step = True

    def _on_separate(self, arbiter: pymunk.Arbiter, space: pymunk.Space, kind: str) -> None:
        for shape in arbiter.shapes:
            rb = self._shape_robot.get(shape)
            if rb is not None and rb.touching > 0:
                rb.touching -= 1

    def collisions_this_step(self, name: str) -> bool:
        """Whether robot ``name`` touched anything (obstacle, robot, wall) during the last step."""
        return self._robot(name).touched_this_step

    def collision_count(self, name: str) -> int:
        """Contacts begun since reset (all kinds)."""
        return self._robot(name).n_contacts

    def collision_counts(self, name: str) -> dict[str, int]:
        """Contacts begun since reset per kind: ``{"obstacle", "robot", "wall"}``."""
        return dict(self._robot(name).counts)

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
        if not self._obstacle_shapes:
            return math.inf, -1
        query = self._nearest
        hit = query((x, y), self._near_radius + hint) if hint < math.inf else None
        if hit is None:
            hit = query((x, y), math.inf)
        return hit[0], self._obstacle_index[hit[1]]

    def _clearance(self, name: str) -> tuple[float, int]:
        step = self._step_index
        cached = self._clear_cache.get(name)
        if cached is not None and cached[0] == step:
            return cached[1], cached[2]
        rb = self._robots.get(name) or self._robot(name)
        x, y = (rb.snap if rb.snap_step == step else self._snapshot(rb))[:2]
        # first search radius: the last distance found plus _near_radius, so that in free
        # space a single bounded query finds the nearest obstacle again
        best, best_i = self._nearest_obstacle_at(x, y, max(rb.near_d, 0.0))
        rb.near_d = best
        if self._bounds is not None:
            xmin, xmax, ymin, ymax = self._bounds
            best = min(best, x - xmin, xmax - x, y - ymin, ymax - y)
        clear = NO_OBSTACLE_CLEARANCE if best == math.inf else best - self._radius
        self._clear_cache[name] = (step, clear, best_i)
        return clear, best_i

    def min_clearance(self, name: str) -> float:
        """Distance (m) from the robot's hull to the nearest obstacle or wall surface (negative
        when overlapping); :data:`NO_OBSTACLE_CLEARANCE` if the world has neither."""
        return self._clearance(name)[0]

    def min_clearances(self, names=None) -> np.ndarray:
        """:meth:`min_clearance` of every robot in ``names`` (default :attr:`followers`) (m)."""
        names = self.followers if names is None else names
        return np.array([self._clearance(n)[0] for n in names], dtype=float)

    def nearest_obstacle(self, name: str) -> int:
        """Index into :attr:`obstacles` of the obstacle closest to the robot (walls excluded),
        or -1 when the scenario has no obstacles."""
        return self._clearance(name)[1]

    def robot_clearance(self, name: str) -> float:
        """Distance (m) between the hull of ``name`` and the nearest other robot's hull."""
        p = self._robot(name).body.position
        best = math.inf
        for other, rb in self._robots.items():
            if other != name:
                best = min(best, (rb.body.position - p).length - 2.0 * self._radius)
        return NO_OBSTACLE_CLEARANCE if best == math.inf else best

    def follower_readout(self) -> FollowerReadout:
        """:class:`FollowerReadout` of the current step: the same values as calling
        :meth:`comms_up`, :meth:`applied_torque`, :meth:`min_clearance`,
        :meth:`nearest_obstacle`, :meth:`collisions_this_step` and :meth:`collision_count`
        for every follower, as Python values, in one call."""
        comms, torque, clearance, nearest, collided, collisions = [], [], [], [], [], []
        clear_of, comms_of = self._clearance, self._comms_up
        for rb in self._follower_list:
            comms.append(comms_of(rb))
            torque.append(rb.tau_f)
            c, i = clear_of(rb.name)
            clearance.append(c)
            nearest.append(i)
            collided.append(rb.touched_this_step)
            collisions.append(rb.n_contacts)
        return FollowerReadout(comms, torque, clearance, nearest, collided, collisions)

    def comms_up(self, name: str) -> bool:
        """Whether follower ``name``'s link to its formation leader is up (range and scheduled
        loss of :class:`~formation_marl.sim.config.CommsConfig`); always true for the leader."""
        return self._comms_up(self._robot(name))

    def _comms_up(self, rb: _Robot) -> bool:
        if rb.is_leader:
            return True
        name = rb.name
        comms = self.scenario.comms
        if (comms.loss_start_s is not None and name in comms.loss_followers
                and comms.loss_start_s <= self.t < comms.loss_end_s):
            return False
        # (other - position).length of pymunk's Vec2d on the per-step snapshot positions
        step = self._step_index
        lead = self._robots[rb.cfg.leader]
        ox, oy = (lead.snap if lead.snap_step == step else self._snapshot(lead))[:2]
        x, y = (rb.snap if rb.snap_step == step else self._snapshot(rb))[:2]
        dx, dy = ox - x, oy - y
        return math.sqrt(dx**2 + dy**2) <= comms.range_m
