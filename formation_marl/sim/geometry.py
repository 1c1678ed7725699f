"""Planar geometry of scenario obstacles (pure numpy): signed distances and gaps.

Used where a scenario is checked or generated (``sim.config`` rejects overlapping items,
``sim.scenarios.random_clutter`` keeps its guarantees); the physics world never calls it.
Obstacles are :class:`~formation_marl.sim.config.ObstacleConfig` objects: circles, boxes and
convex polygons, static or moving (``centre(t)``). Distances are in m; negative means inside or
overlapping.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["closest_point", "gap_segment", "obstacle_gap", "polyline_crosses", "surface_distance",
           "world_vertices"]


def world_vertices(obstacle, t: float = 0.0) -> np.ndarray | None:
    """(k, 2) world vertices of a box / polygon at time ``t`` (None for a circle)."""
    v = obstacle.local_vertices()
    if v is None:
        return None
    ca, sa = math.cos(obstacle.angle), math.sin(obstacle.angle)
    rot = np.array([[ca, -sa], [sa, ca]])
    return v @ rot.T + obstacle.centre(t)


def surface_distance(obstacle, points, t: float = 0.0) -> np.ndarray:
    """Signed distance (m) from ``points`` ``(..., 2)`` to the obstacle's surface at time ``t``
    (negative inside)."""
    pts = np.asarray(points, dtype=float)
    c = obstacle.centre(t)
    rel = pts - c
    if obstacle.shape == "circle":
        return np.hypot(rel[..., 0], rel[..., 1]) - obstacle.radius
    ca, sa = math.cos(obstacle.angle), math.sin(obstacle.angle)
    local = np.stack([ca * rel[..., 0] + sa * rel[..., 1], -sa * rel[..., 0] + ca * rel[..., 1]],
                     axis=-1)
    v = obstacle.local_vertices()
    a, b = v, np.roll(v, -1, axis=0)
    ab = b - a
    ap = local[..., None, :] - a
    u = np.clip(np.sum(ap * ab, -1) / np.sum(ab * ab, -1), 0.0, 1.0)
    closest = a + u[..., None] * ab
    dist = np.min(np.linalg.norm(local[..., None, :] - closest, axis=-1), axis=-1)
    # inside test for a convex polygon (either orientation): all cross products share a sign
    cross = ab[:, 0] * ap[..., 1] - ab[:, 1] * ap[..., 0]
    inside = np.all(cross >= 0, axis=-1) | np.all(cross <= 0, axis=-1)
    return np.where(inside, -dist, dist)


def _separating_overlap(pa: np.ndarray, pb: np.ndarray) -> float:
    """Separating-axis test of two convex polygons: the smallest overlap (m, > 0) of their
    projections over all edge normals, or a value <= 0 if some axis separates them."""
    best = math.inf
    for poly in (pa, pb):
        edges = np.roll(poly, -1, axis=0) - poly
        normals = np.stack([-edges[:, 1], edges[:, 0]], axis=-1)
        normals /= np.linalg.norm(normals, axis=-1, keepdims=True)
        sa, sb = pa @ normals.T, pb @ normals.T
        overlap = np.minimum(sa.max(0), sb.max(0)) - np.maximum(sa.min(0), sb.min(0))
        best = min(best, float(overlap.min()))
    return best


def obstacle_gap(a, b, t: float = 0.0) -> float:
    """Signed surface-to-surface distance (m) of two obstacles at time ``t``: the free gap
    between them, negative when they overlap (then minus the penetration depth, exact for two
    circles and a circle with a polygon, the separating-axis overlap for two polygons)."""
    va, vb = world_vertices(a, t), world_vertices(b, t)
    if va is None and vb is None:
        return float(np.hypot(*(a.centre(t) - b.centre(t))) - a.radius - b.radius)
    if va is None or vb is None:
        circle, poly = (a, b) if va is None else (b, a)
        return float(surface_distance(poly, circle.centre(t), t)) - float(circle.radius)
    overlap = _separating_overlap(va, vb)
    if overlap > 0.0:
        return -overlap
    return float(min(surface_distance(a, vb, t).min(), surface_distance(b, va, t).min()))


def closest_point(obstacle, point, t: float = 0.0) -> np.ndarray:
    """The point of the obstacle's surface (or interior, for a point inside) nearest to
    ``point`` (2,) at time ``t``."""
    p = np.asarray(point, dtype=float)
    c = obstacle.centre(t)
    if obstacle.shape == "circle":
        d = p - c
        n = float(np.hypot(*d))
        if n <= obstacle.radius:
            return p.copy()
        return c + obstacle.radius * d / n
    if float(surface_distance(obstacle, p, t)) <= 0.0:
        return p.copy()
    v = world_vertices(obstacle, t)
    a, b = v, np.roll(v, -1, axis=0)
    ab = b - a
    u = np.clip(np.sum((p - a) * ab, -1) / np.sum(ab * ab, -1), 0.0, 1.0)
    q = a + u[:, None] * ab
    return q[int(np.argmin(np.hypot(*(q - p).T)))]


def gap_segment(a, b, t: float = 0.0, iterations: int = 20) -> tuple[np.ndarray, np.ndarray]:
    """Closest points ``(p_a, p_b)`` of two disjoint convex obstacles at time ``t`` (alternating
    projections from the centres, exact for circles): the free gap between them is the segment
    ``p_a -> p_b``."""
    pb = closest_point(b, a.centre(t), t)
    pa = closest_point(a, pb, t)
    for _ in range(iterations):
        nb = closest_point(b, pa, t)
        na = closest_point(a, nb, t)
        done = float(np.hypot(*(na - pa))) + float(np.hypot(*(nb - pb))) < 1e-9
        pa, pb = na, nb
        if done:
            break
    return pa, pb


def polyline_crosses(path, p, q) -> bool:
    """True if the polyline ``path`` (k, 2) intersects the segment ``p -> q`` (2,)."""
    path = np.asarray(path, dtype=float)
    a, b = path[:-1], path[1:]
    p, q = np.asarray(p, dtype=float), np.asarray(q, dtype=float)

    def orient(u, v, w):
        return (v[..., 0] - u[..., 0]) * (w[..., 1] - u[..., 1]) - \
            (v[..., 1] - u[..., 1]) * (w[..., 0] - u[..., 0])

    d1, d2 = orient(a, b, p), orient(a, b, q)
    d3, d4 = orient(p, q, a), orient(p, q, b)
    return bool(np.any((d1 * d2 <= 0.0) & (d3 * d4 <= 0.0)))
