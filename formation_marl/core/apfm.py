"""Artificial potential field method, APFM: the comparison baseline of Section 5.1 (ref. [19]).

The paper only says: "the magnitude of the repulsive force is calculated by taking the nearest
point from the robot to the obstacle, while the direction is given from its center". We use the
classic Khatib form, in the robot BODY frame (robot at the origin):

* attraction toward the goal ``g`` (the eq. (8) formation waypoint, body frame)::

      F_att = k_att g                                   (potential  k_att |g - q|^2 / 2)

* repulsion of each obstacle ``k``, with ``rho_k`` the distance to its NEAREST sensed point and
  ``c_k`` its centre (estimated from the hits)::

      |F_rep,k| = k_rep (1/rho_k - 1/rho_0) / rho_k^2    if rho_k < rho_0, else 0
      F_rep,k   = |F_rep,k| (0 - c_k) / |c_k|            (pointing from the centre to the robot)

  ``rho_k`` is clamped below at ``rho_min`` so the magnitude stays finite.

* waypoint: one step of length ``min(step, |g|)`` along ``F = F_att + sum_k F_rep,k``, heading
  along ``F``. With no obstacle in range this is the goal itself when it is closer than
  ``step``. If ``|F|`` vanishes (the APFM local minimum) the waypoint is the robot itself,
  heading unchanged (0).

Units: forces are in "attraction units" (``k_att`` is dimensionless, forces in m; ``k_rep`` in
m^4 so the repulsion is in m as well). Default values (documented in :class:`APFMParams`) were
chosen for the Section 5.1 scale (``r_p = 0.35`` m, ``v_max dt ~ 0.2`` m); the paper gives none.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from formation_marl.configio import ConfigError, bounds, validate
from formation_marl.core.goacm import estimate_circle_center
from formation_marl.core.sensing import Intersections


@dataclass(frozen=True)
class APFMParams:
    """APFM gains (Section 5.1, ref. [19]); all bounds are checked on construction.

    Attributes:
        k_att: attraction gain (dimensionless), default 1.0.
        k_rep: repulsion gain (m^4), default 0.02: at ``rho = r_p = 0.35`` m with
            ``rho_0 = 0.7`` m the repulsion is ~0.23 m, equal to the attraction of a goal
            0.23 m away; it grows as ``1/rho^3`` closer in.
        rho_0: influence distance (m), default 0.7 (= 2 r_p of Section 5.1).
        step: waypoint step length (m), default 0.2 (~ v_max dt of Section 5).
        rho_min: clamp of the nearest-point distance (m), default 1e-3.
    """

    k_att: float = field(default=1.0, metadata=bounds(0.0, 1e3, lo_open=True))
    k_rep: float = field(default=0.02, metadata=bounds(0.0, 1e3))
    rho_0: float = field(default=0.7, metadata=bounds(0.0, 100.0, lo_open=True))
    step: float = field(default=0.2, metadata=bounds(0.0, 100.0, lo_open=True))
    rho_min: float = field(default=1e-3, metadata=bounds(1e-9, 1.0))

    def __post_init__(self) -> None:
        for f in ("k_att", "k_rep", "rho_0", "step", "rho_min"):
            v = getattr(self, f)
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise ConfigError(f"{f}: expected a number, got {v!r}")
        validate(self)
        if self.rho_min >= self.rho_0:
            raise ConfigError(f"rho_min: {self.rho_min!r} must be smaller than rho_0 "
                              f"({self.rho_0!r})")


def _xy(value, name: str) -> np.ndarray:
    arr = np.asarray(value, dtype=float).reshape(-1)
    if arr.shape[0] < 2 or not np.all(np.isfinite(arr[:2])):
        raise ValueError(f"{name}: expected a finite body-frame point (x, y), got {value!r}")
    return arr[:2]


def repulsive_magnitude(rho: float, params: APFMParams) -> float:
    """Khatib magnitude ``k_rep (1/rho - 1/rho_0) / rho^2`` for ``rho < rho_0`` else 0."""
    rho = max(float(rho), params.rho_min)
    if rho >= params.rho_0:
        return 0.0
    return params.k_rep * (1.0 / rho - 1.0 / params.rho_0) / (rho * rho)


def repulsion(magnitude: float, nearest: np.ndarray, centre: np.ndarray | None) -> np.ndarray:
    """``magnitude`` (:func:`repulsive_magnitude`) along the direction from the obstacle
    ``centre`` to the robot (body frame, finite points, unchecked; see
    :func:`repulsive_force`). A zero magnitude gives zero force whatever the centre, which may
    then be None (not estimated)."""
    if magnitude == 0.0:
        return np.zeros(2)
    for v in (-centre, -nearest):
        nv = float(np.hypot(v[0], v[1]))
        if nv > 1e-12:
            return magnitude * v / nv
    return np.array([-magnitude, 0.0])


def repulsive_force(nearest_point_body, obstacle_center_body, params: APFMParams) -> np.ndarray:
    """Repulsion of one obstacle (body frame): magnitude from the nearest sensed point,
    direction from the obstacle centre to the robot.

    If the centre coincides with the robot the direction falls back to nearest point -> robot,
    and if that is undefined too, to the robot's backward direction (-x).
    """
    p = _xy(nearest_point_body, "nearest_point_body")
    c = _xy(obstacle_center_body, "obstacle_center_body")
    return repulsion(repulsive_magnitude(float(np.hypot(p[0], p[1])), params), p, c)


def total_force(goal_body_xy, repulsions: Sequence[np.ndarray], params: APFMParams
                ) -> np.ndarray:
    """``F = F_att + sum_k F_rep,k`` (body frame) from the obstacles' repulsions (e.g.
    :func:`repulsion`)."""
    f = params.k_att * _xy(goal_body_xy, "goal_body_xy")
    for r in repulsions:
        f = f + r
    return f


def apfm_force(goal_body_xy, obstacles: Sequence[tuple], params: APFMParams) -> np.ndarray:
    """Total APFM force ``F_att + sum_k F_rep,k`` (body frame).

    ``obstacles``: sequence of ``(nearest_point_body, obstacle_center_body)`` pairs.
    """
    g = _xy(goal_body_xy, "goal_body_xy")
    return total_force(g, [repulsive_force(n, c, params) for n, c in obstacles], params)


def force_waypoint(goal_body_xy, force, params: APFMParams) -> np.ndarray:
    """Body-frame APFM waypoint ``(x, y, theta)``: a step of ``min(step, |goal|)`` along the
    total ``force`` (:func:`total_force`; module docstring)."""
    g = _xy(goal_body_xy, "goal_body_xy")
    f = np.asarray(force, dtype=float)
    nf = float(np.hypot(f[0], f[1]))
    dist = float(np.hypot(g[0], g[1]))
    length = min(params.step, dist) if dist > 0 else params.step
    if nf < 1e-12 or length <= 0:
        return np.zeros(3)
    d = f / nf
    return np.array([length * d[0], length * d[1], math.atan2(d[1], d[0])])


def apfm_waypoint(goal_body_xy, obstacles: Sequence[tuple], params: APFMParams) -> np.ndarray:
    """Body-frame APFM waypoint ``(x, y, theta)``: a step of ``min(step, |goal|)`` along the
    total force (module docstring). ``obstacles`` as in :func:`apfm_force`."""
    return force_waypoint(goal_body_xy, apfm_force(goal_body_xy, obstacles, params), params)


def nearest_point(inter: Intersections) -> np.ndarray:
    """The sensed point of the obstacle nearest to the robot (body frame, m; a copy)."""
    return inter.points[int(np.argmin(inter.ranges))].copy()


def obstacle_centre(inter: Intersections, radius: float | None = None) -> np.ndarray:
    """The obstacle centre the repulsion points away from: the least-squares circle centre
    (:func:`formation_marl.core.goacm.estimate_circle_center`) if the obstacle radius is known
    (m), else the centroid of the sensed points (for a flat wall this makes the repulsion point
    along the mean line of sight, as the paper's "direction ... from its center")."""
    return (estimate_circle_center(inter, radius) if radius is not None
            else inter.points.mean(axis=0))


def obstacle_terms(inters: Sequence[Intersections], radius: float | None = None) -> list[tuple]:
    """``(nearest_point, centre)`` per sensed obstacle for :func:`apfm_waypoint`
    (:func:`nearest_point`, :func:`obstacle_centre`)."""
    return [(nearest_point(inter), obstacle_centre(inter, radius)) for inter in inters]


def apfm_waypoint_from_hits(goal_body_xy, inters: Sequence[Intersections], params: APFMParams,
                            radius: float | None = None) -> np.ndarray:
    """APFM waypoint straight from grouped sensor hits (see :func:`obstacle_terms`)."""
    return apfm_waypoint(goal_body_xy, obstacle_terms(inters, radius), params)
