"""The World's clearance, nearest obstacle and range scans against references that share
nothing with it: the obstacle geometry is rebuilt from the *scenario config* at ``World.t``
(circle centres and radii, box / polygon vertices rotated by their angle, scripted motions
evaluated by :mod:`formation_marl.core.trajectories`) and distances and ray hits are computed
in closed form with numpy here -- no pymunk query, no World cache, no World helper.

Only public accessors of the World are read (``pose``, ``min_clearance``,
``nearest_obstacle``, ``scan``, ``ray_angles``, ``names``, ``followers``, ``t``), so these
tests hold whatever the World does inside (spatial index, ray prefilter, caches)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import world_facts as wf

from formation_marl.commands.bench import clutter_scenario
from formation_marl.configio import from_mapping
from formation_marl.sim.config import ScenarioConfig
from formation_marl.sim.world import NO_OBSTACLE_CLEARANCE, World


# ---------------------------------------------------------------------- closed-form geometry
def shapes_at(cfg: ScenarioConfig, t: float):
    """``(circles (m, 3) [cx, cy, r], polygons [list of (n, 2) world vertices])`` of the
    config's obstacles at time ``t``, with the obstacle index of each."""
    circles, circle_ids, polys, poly_ids = [], [], [], []
    for i, oc in enumerate(cfg.obstacles):
        c = oc.motion.build().position(t) if oc.is_moving else np.asarray(oc.position, float)
        if oc.shape == "circle":
            circles.append((c[0], c[1], oc.radius))
            circle_ids.append(i)
        else:
            v = oc.local_vertices()
            ca, sa = math.cos(oc.angle), math.sin(oc.angle)
            polys.append(np.stack([ca * v[:, 0] - sa * v[:, 1] + c[0],
                                   sa * v[:, 0] + ca * v[:, 1] + c[1]], axis=1))
            poly_ids.append(i)
    return np.array(circles).reshape(-1, 3), circle_ids, polys, poly_ids


def segment_distance(p, a, b) -> np.ndarray:
    """Distance from point ``p`` to segments ``a[k] b[k]``."""
    ab = b - a
    s = np.clip(((p - a) * ab).sum(-1) / (ab * ab).sum(-1), 0.0, 1.0)
    return np.hypot(*(a + s[:, None] * ab - p).T)


def polygon_signed_distance(p, verts) -> float:
    """Signed distance from ``p`` to a convex polygon's boundary (negative inside)."""
    a, b = verts, np.roll(verts, -1, axis=0)
    d = segment_distance(p, a, b).min()
    cross = (b[:, 0] - a[:, 0]) * (p[1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (p[0] - a[:, 0])
    inside = (cross > 0).all() or (cross < 0).all()
    return -d if inside else d


def reference_clearance(cfg: ScenarioConfig, t: float, p) -> tuple[float, list[int], float]:
    """``(clearance of a hull centred on p, indices of the nearest obstacles (ties within
    1e-9 m), surface distance of the nearest obstacle)``."""
    circles, cids, polys, pids = shapes_at(cfg, t)
    d = {i: math.hypot(p[0] - cx, p[1] - cy) - r for (cx, cy, r), i in zip(circles, cids,
                                                                           strict=True)}
    d.update({i: polygon_signed_distance(p, v) for v, i in zip(polys, pids, strict=True)})
    best = min(d.values(), default=math.inf)
    nearest = [i for i, x in d.items() if x <= best + 1e-9]
    surface = best
    if cfg.arena.walls:
        xmin, xmax, ymin, ymax = cfg.arena.bounds
        surface = min(surface, p[0] - xmin, xmax - p[0], p[1] - ymin, ymax - p[1])
    clear = (NO_OBSTACLE_CLEARANCE if surface == math.inf
             else surface - cfg.robot.body_radius)
    return clear, nearest, best


def reference_scan(w: World, name: str) -> tuple[np.ndarray, np.ndarray]:
    """Ranges of every ray of ``name`` on every shape (closed-form ray-circle and ray-segment
    intersections), and the kind hit by each ray (0 none, 1 circle obstacle, 2 polygon,
    3 wall, 4 robot)."""
    cfg = w.scenario
    x, y, th = wf.pose(w, name)
    ang = th + np.asarray(w.ray_angles)
    u = np.stack([np.cos(ang), np.sin(ang)], axis=1)  # (n, 2)
    circles, _, polys, _ = shapes_at(cfg, w.t)
    robots = np.array([(*wf.pose(w, n)[:2], cfg.robot.body_radius) for n in w.names if n != name])
    kinds = [(circles, 1), (robots.reshape(-1, 3), 4)]
    segs = [(v, np.roll(v, -1, axis=0), 2) for v in polys]
    if cfg.arena.walls:
        xmin, xmax, ymin, ymax = cfg.arena.bounds
        corners = np.array([(xmin, ymin), (xmax, ymin), (xmax, ymax), (xmin, ymax)], float)
        segs.append((corners, np.roll(corners, -1, axis=0), 3))
    r_max = w.sensing.range_finder.max_range
    best = np.full(len(ang), np.inf)
    kind = np.zeros(len(ang), int)

    def take(t, k):
        t = np.where(np.isfinite(t), t, np.inf).min(axis=1) if t.size else np.full(len(ang),
                                                                                    np.inf)
        better = t < best
        best[better] = t[better]
        kind[better] = k

    for circ, k in kinds:
        if not len(circ):
            continue
        c = circ[None, :, :2] - (x, y)  # (1, m, 2)
        b = (u[:, None, :] * c).sum(-1)  # (n, m)
        disc = b * b - ((c * c).sum(-1) - circ[None, :, 2] ** 2)
        t = b - np.sqrt(np.where(disc >= 0, disc, np.nan))
        take(np.where((disc >= 0) & (t >= 0), t, np.inf), k)
    for a, bb, k in segs:
        p, e = a[None] - (x, y), (bb - a)[None]  # (1, s, 2)
        ux, uy = u[:, None, 0], u[:, None, 1]
        den = -ux * e[..., 1] + uy * e[..., 0]
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (-p[..., 0] * e[..., 1] + p[..., 1] * e[..., 0]) / den
            s = (ux * p[..., 1] - uy * p[..., 0]) / den
        take(np.where((np.abs(den) > 1e-12) & (t >= 0) & (s >= 0) & (s <= 1), t, np.inf), k)
    kind[best > r_max] = 0
    return np.minimum(best, r_max), kind


# ---------------------------------------------------------------------- worlds
MIXED_FOLLOWERS = (
    {"l": 0.6, "beta": -1.0, "initial_pose": [3.2, 0.5, 0.3]},
    {"l": 0.6, "beta": 1.0, "initial_pose": [1.2, 0.9, 2.0], "leader": "follower_0"},
    {"l": 0.6, "beta": 2.0, "initial_pose": [-1.3, -1.4, -2.0]})


def mixed_world(walls: bool = True, followers=MIXED_FOLLOWERS) -> ScenarioConfig:
    """Walls, static circles / a rotated box / an off-centre triangle, a moving box on a line,
    a moving circle on a sinusoid, a moving triangle on a piecewise path; by default three
    followers, two of them near walls."""
    return from_mapping(ScenarioConfig, {
        "leader": {"v_max": 0.6},
        "followers": list(followers),
        "arena": {"bounds": [-2.0, 4.0, -2.0, 3.0], "walls": walls},
        "sensor": {"n_rays": 64, "max_range": 1.5},
        "obstacles": [
            {"shape": "circle", "position": [2.0, 1.0], "radius": 0.2},
            {"shape": "box", "position": [0.0, -1.0], "size": [0.8, 0.2], "angle": 0.6},
            {"shape": "polygon", "position": [2.5, -1.0],
             "vertices": [[0.3, 0.1], [0.9, 0.2], [0.5, 0.7]]},
            {"shape": "box", "size": [0.3, 0.5], "angle": 0.2,
             "motion": {"kind": "linear", "x0": -1.0, "y0": 1.5, "vx": 0.2, "vy": -0.1}},
            {"shape": "circle", "radius": 0.15,
             "motion": {"kind": "sinusoid", "x0": 2.8, "y0": 2.0, "vx": -0.3,
                        "amplitude": 0.4, "omega": 1.5}},
            {"shape": "polygon", "vertices": [[-0.2, -0.1], [0.25, 0.0], [0.0, 0.3]],
             "angle": -0.4,
             "motion": {"kind": "piecewise", "x0": 0.2, "y0": 2.2,
                        "segments": [{"duration": 0.6, "heading": -1.2, "speed": 0.4},
                                     {"duration": 5.0, "heading": 2.5, "speed": 0.3}]}},
        ]})


def dense_field() -> ScenarioConfig:
    """About 120 small static circles and rotated boxes on a jittered 0.8 m lattice (the
    World's static-obstacle ray grid has many cells), walls, a leader driving through, four
    followers (one near a corner)."""
    rng = np.random.default_rng(8)
    starts = [(0.0, 0.0, 0.4), (0.5, 1.2, 2.5), (-1.0, -0.8, -1.2), (3.7, -3.7, -0.8)]
    obstacles = []
    for gx in np.arange(-4.0, 4.01, 0.8):
        for gy in np.arange(-4.0, 4.01, 0.8):
            c = (gx + rng.uniform(-0.2, 0.2), gy + rng.uniform(-0.2, 0.2))
            if min(math.hypot(c[0] - x, c[1] - y) for x, y, _ in starts) < 0.55 \
                    or abs(c[1]) < 0.25:  # the leader's lane
                continue
            if rng.random() < 0.6:
                obstacles.append({"shape": "circle", "position": list(c),
                                  "radius": float(rng.uniform(0.06, 0.14))})
            else:
                obstacles.append({"shape": "box", "position": list(c),
                                  "size": [float(rng.uniform(0.1, 0.3)),
                                           float(rng.uniform(0.1, 0.3))],
                                  "angle": float(rng.uniform(-3.0, 3.0))})
    return from_mapping(ScenarioConfig, {
        "leader": {"trajectory": {"kind": "linear", "x0": -1.0, "y0": 0.0, "vx": 0.3}},
        "followers": [{"l": 0.8, "beta": 0.5, "initial_pose": list(p)} for p in starts],
        "arena": {"bounds": [-4.5, 4.5, -4.5, 4.5], "walls": True},
        "sensor": {"n_rays": 48, "max_range": 1.5},
        "obstacles": obstacles})


def drive(w: World, steps: int, seed: int, check) -> None:
    """Random torques (some robots pressed into things); ``check(w)`` after every step."""
    rng = np.random.default_rng(seed)
    tau = w.scenario.robot.tau_max
    for _ in range(steps):
        w.step({n: rng.uniform(-0.4, 1.0, 2) * tau for n in w.followers})
        check(w)


# ---------------------------------------------------------------------- clearance / nearest
@pytest.mark.parametrize("make, walls_reached", [
    (lambda: (mixed_world(True), 40), True),
    (lambda: (mixed_world(False), 40), False),
    # random_clutter's walls lie 1.5 m beyond every path: its 80 obstacles are always nearer
    (lambda: (clutter_scenario(3, 80, 16, seed=5), 40), False),
    (lambda: (dense_field(), 40), True),
], ids=["mixed-walls", "mixed-no-walls", "clutter", "dense"])
def test_min_clearance_and_nearest_obstacle_equal_the_closed_form(make, walls_reached):
    cfg, steps = make()
    w = World(cfg, np.random.default_rng(2))
    seen = {"wall": 0, "obstacle": 0, "negative": 0}
    nearest_ids = set()

    def check(w):
        for n in w.followers:
            p = wf.pose(w, n)[:2]
            clear, nearest, best = reference_clearance(cfg, w.t, p)
            assert wf.fact(w, "clearance", n) == pytest.approx(clear, abs=1e-9), (n, w.t)
            assert wf.fact(w, "nearest", n) in nearest, (n, w.t)
            nearest_ids.add(wf.fact(w, "nearest", n))
            seen["obstacle" if best - cfg.robot.body_radius <= clear + 1e-12 else "wall"] += 1
            seen["negative"] += clear < 0

    check(w)
    drive(w, steps, 4, check)
    assert len(nearest_ids) >= 2  # different obstacles really were the nearest
    assert seen["obstacle"] > 0
    if walls_reached:  # the wall really was the nearest thing somewhere
        assert seen["wall"] > 0


def test_clearance_far_from_every_obstacle_and_in_contact():
    """Far beyond any first search radius (tens of metres) the nearest obstacle is still
    found; pressed into a box, the clearance is the (negative) overlap."""
    cfg = from_mapping(ScenarioConfig, {
        "leader": {"trajectory": {"kind": "static", "x0": -30.0, "y0": 0.0}},
        "followers": [{"l": 1.0, "beta": 0.0, "initial_pose": [0.0, 0.0, 0.0]},
                      {"l": 1.0, "beta": 0.0, "initial_pose": [-40.0, 25.0, 0.0]}],
        "obstacles": [{"shape": "box", "position": [0.8, 0.0], "size": [0.4, 1.0]},
                      {"shape": "circle", "position": [-3.0, 30.0], "radius": 0.5},
                      {"shape": "circle", "position": [-60.0, -45.0], "radius": 1.5}]})
    w = World(cfg, np.random.default_rng(0))
    n_overlap = 0
    for _ in range(60):
        w.step({"follower_0": (cfg.robot.tau_max, cfg.robot.tau_max)})
        for n in w.followers:
            clear, nearest, _ = reference_clearance(cfg, w.t, wf.pose(w, n)[:2])
            assert wf.fact(w, "clearance", n) == pytest.approx(clear, abs=1e-9)
            assert wf.fact(w, "nearest", n) in nearest
        n_overlap += wf.fact(w, "clearance", "follower_0") < 0
    assert wf.fact(w, "nearest", "follower_1") == 1
    assert wf.fact(w, "clearance", "follower_1") == pytest.approx(math.hypot(37.0, 5.0) - 0.5 - 0.2)
    assert n_overlap > 10  # follower_0 was pressed into the box face


def test_no_obstacles_no_walls_gives_the_sentinel():
    sc = from_mapping(ScenarioConfig, {
        "leader": {"v_max": 0.6},
        "followers": [{"l": 1.2, "beta": -1.0, "initial_pose": [3.0, 3.0, 0.0]}]})
    w = World(sc, np.random.default_rng(0))
    w.step({})
    assert wf.fact(w, "clearance", "follower_0") == NO_OBSTACLE_CLEARANCE
    assert wf.fact(w, "nearest", "follower_0") == -1


# ---------------------------------------------------------------------- scans
@pytest.mark.parametrize("make", [
    lambda: (mixed_world(True), 40),
    lambda: (dense_field(), 40),
], ids=["mixed", "dense"])
def test_scans_equal_casting_every_ray_in_closed_form(make):
    """Every ray of every follower, every step, against every obstacle, wall and other robot
    (the leader included): the same first hit."""
    cfg, steps = make()
    w = World(cfg, np.random.default_rng(1))
    kinds = np.zeros(5, int)

    def check(w):
        for n in w.followers:
            ref, kind = reference_scan(w, n)
            np.testing.assert_allclose(wf.scan(w, n), ref, rtol=0, atol=1e-9,
                                       err_msg=f"{n} at t = {w.t}")
            np.add.at(kinds, kind, 1)

    check(w)
    drive(w, steps, 3, check)
    # every kind of target (none, circle, polygon, wall, robot) was hit many times
    assert (kinds >= 50).all(), kinds
