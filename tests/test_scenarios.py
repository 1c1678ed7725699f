"""Scenario configs: strict validation, packaged scenarios, placement guarantees, random_clutter."""

from __future__ import annotations

import math

import numpy as np
import pytest
import world_facts as wf

from formation_marl.configio import ConfigError, from_mapping
from formation_marl.sim.config import ScenarioConfig, TrajectoryConfig
from formation_marl.sim.scenarios import (
    list_scenarios,
    load_scenario,
    nominal_paths,
    random_clutter,
    surface_distance,
)
from formation_marl.sim.world import World

PACKAGED = ["experiment_dynamic", "experiment_static", "paper_dynamic", "paper_dynamic_maneuver",
            "paper_shared_obstacle", "paper_static", "random_clutter"]


def base(**kw) -> dict:
    data = {"leader": {"v_max": 0.6},
            "followers": [{"l": 1.2, "beta": -1.0, "initial_pose": [-1.5, 1.2, 0.0]},
                          {"l": 1.2, "beta": 1.0, "initial_pose": [-0.5, -2.2, 0.5]}]}
    data.update(kw)
    return data


def test_list_scenarios():
    assert list_scenarios() == PACKAGED


@pytest.mark.parametrize("name", PACKAGED)
def test_scenario_loads_and_runs_500_random_steps(name):
    sc = load_scenario(name)
    assert sc.name == name
    assert sc.control_dt / sc.substeps <= 0.005 + 1e-12
    w = World(sc, np.random.default_rng(0))
    act = np.random.default_rng(1)
    for _ in range(500):
        w.step({n: act.uniform(-1, 1, 2) * sc.robot.tau_max for n in w.followers})
        for n in w.followers:
            s = wf.scan(w, n)
            assert np.all(np.isfinite(s)) and np.all((s >= 0) & (s <= sc.sensor.max_range))
            assert math.isfinite(wf.fact(w, "clearance", n))
    s = w.states()
    assert np.all(np.isfinite(s.poses)) and np.all(np.isfinite(s.velocities))
    assert all(np.all(np.isfinite(ob.position)) for ob in w.obstacles)


@pytest.mark.parametrize("name", PACKAGED)
def test_obstacles_clear_of_initial_robots_and_leader(name):
    """Every obstacle surface stays >= 0.5 m (paper scale) / >= 0.2 m (experiment scale) from the
    leader's hull along the whole episode and clear of every initial robot's shell."""
    sc = load_scenario(name)
    times = np.linspace(0.0, sc.max_cycles * sc.control_dt, 1201)
    paths = nominal_paths(sc, times)
    lead = paths["leader"][:, :2]
    need = (0.2 if sc.robot.preset == "paper_experiment" else 0.5) + sc.robot.body_radius
    for o in sc.obstacles:
        if o.is_moving:
            c = np.array([o.centre(float(t)) for t in times])
            gap = np.hypot(*(c - lead).T) - o.radius
        else:
            gap = surface_distance(o, lead)
        assert gap.min() >= need, o.label
        for f in sc.followers:
            d = surface_distance(o, np.array(f.initial_pose[:2]), 0.0)
            assert d >= f.r_p + sc.robot.body_radius, o.label


def _path_gap(sc, obstacle, follower, times):
    path = nominal_paths(sc, times)[follower][:, :2]
    return min(float(surface_distance(obstacle, path[i], float(t))) for i, t in enumerate(times))


def test_paper_static_obstacles_block_the_followers_paths():
    sc = load_scenario("paper_static")
    times = np.linspace(0, 40, 801)
    owners = ["follower_0", "follower_0", "follower_0", "follower_1", "follower_1"]
    assert [o.shape for o in sc.obstacles] == ["box", "circle", "circle", "box", "circle"]
    for o, owner in zip(sc.obstacles, owners, strict=True):
        assert _path_gap(sc, o, owner, times) < 0.0  # the nominal path runs into it
        other = "follower_1" if owner == "follower_0" else "follower_0"
        assert _path_gap(sc, o, other, times) > 1.0
    f = sc.followers
    assert (f[0].l, f[0].beta, f[1].beta) == (1.2, -math.pi / 3, math.pi / 3)
    assert f[0].r_p == f[0].r_s == 0.35 and (f[0].v_max, f[1].v_max) == (1.1, 0.7)
    assert sc.disturbance.max_torque == 3.0


def test_paper_dynamic_obstacles_are_eqs_43_44():
    sc = load_scenario("paper_dynamic")
    o1, o2 = (o.motion.build() for o in sc.obstacles)
    for t in (0.0, 3.0, 7.5):
        k = 0.1 * math.sqrt(2) * t
        np.testing.assert_allclose(o1.position(t), [k - 0.35, -k + 2.42])
        np.testing.assert_allclose(o2.position(t), [-k + 1.15, k - 0.58])
    np.testing.assert_allclose(sc.leader.trajectory.build().position(0.0), [0.0, 1.0])
    assert [f.initial_pose for f in sc.followers] == [(-1.5, 1.2, 0.0),
                                                      (-1.0, -1.0, math.pi / 6)]


def test_paper_dynamic_maneuver_obstacle_turns_and_accelerates():
    sc = load_scenario("paper_dynamic_maneuver")
    assert sc.obstacles[0].motion.kind == "sinusoid"
    traj = sc.obstacles[1].motion.build()
    v_before, v_after = traj.velocity(3.0), traj.velocity(9.0)
    cos = np.dot(v_before, v_after) / np.linalg.norm(v_before) / np.linalg.norm(v_after)
    assert cos == pytest.approx(-1.0)  # 180-degree turn
    assert np.linalg.norm(traj.velocity(10.0)) > np.linalg.norm(traj.velocity(7.0))
    times = np.linspace(0, 25, 501)
    assert _path_gap(sc, sc.obstacles[0], "follower_0", times) < 0.0
    assert _path_gap(sc, sc.obstacles[1], "follower_1", times) < sc.followers[1].r_p


def test_paper_shared_obstacle_is_met_by_both_followers():
    sc = load_scenario("paper_shared_obstacle")
    (o,) = sc.obstacles
    times = np.linspace(0, 30, 601)
    for name, f in zip(sc.follower_names, sc.followers, strict=True):
        assert 0.0 < _path_gap(sc, o, name, times) < f.r_p


def test_experiment_scenarios_scale_and_walls():
    for name, n_f in (("experiment_static", 2), ("experiment_dynamic", 1)):
        sc = load_scenario(name)
        assert sc.robot.preset == "paper_experiment" and len(sc.followers) == n_f
        xmin, xmax, ymin, ymax = sc.arena.bounds
        assert sc.arena.walls
        assert (xmax - xmin, ymax - ymin) == pytest.approx((2.25, 1.85))
        assert all(f.r_p == 0.08 for f in sc.followers)
        paths = nominal_paths(sc, np.linspace(0, sc.max_cycles * sc.control_dt, 901))
        for p in paths.values():  # everyone stays inside the field
            assert p[:, 0].min() - sc.robot.body_radius > xmin
            assert p[:, 0].max() + sc.robot.body_radius < xmax
            assert p[:, 1].min() - sc.robot.body_radius > ymin
            assert p[:, 1].max() + sc.robot.body_radius < ymax
    st = load_scenario("experiment_static")
    assert [f.initial_pose for f in st.followers] == [(0.0, 0.9, 0.0), (0.0, 0.3, 0.0)]
    np.testing.assert_allclose(st.leader.trajectory.build().pose(0.0), [0.0, 0.6, 0.0],
                               atol=1e-12)
    dy = load_scenario("experiment_dynamic")
    assert dy.followers[0].beta == pytest.approx(math.radians(-56))
    assert dy.followers[0].l == 0.36
    np.testing.assert_allclose(dy.leader.trajectory.build().pose(0.0), [0.2, 0.9, 0.0],
                               atol=1e-12)


# --------------------------------------------------------------------------- loading
def test_unknown_scenario_lists_available():
    with pytest.raises(ConfigError, match="paper_static") as exc:
        load_scenario("no_such_world")
    assert "no_such_world" in str(exc.value)


def test_load_from_file_and_overrides(tmp_path):
    sc = load_scenario("paper_static", **{"sensor.n_rays": 64, "followers.1.l": 1.5})
    assert sc.sensor.n_rays == 64 and sc.followers[1].l == 1.5
    assert sc.followers[0].l == 1.2
    path = tmp_path / "mine.yaml"
    from formation_marl.configio import dump_yaml

    dump_yaml(sc, path)
    again = load_scenario(path)
    assert again == sc
    assert load_scenario(str(path), sensor__max_range=2.0).sensor.max_range == 2.0
    bad = tmp_path / "bad.yaml"
    bad.write_text("followers: [{l: 1.0, beta: 0.0, colour: red}]\nleader: {v_max: 0.6}\n")
    with pytest.raises(ConfigError, match=r"bad\.yaml.*followers\[0\].*colour"):
        load_scenario(bad)
    with pytest.raises(ConfigError, match="sensor.nrays"):
        load_scenario("paper_static", **{"sensor.nrays": 3})


def test_round_trip_to_dict():
    for name in PACKAGED:
        sc = load_scenario(name)
        assert from_mapping(ScenarioConfig, sc.to_dict()) == sc


# --------------------------------------------------------------------------- validation
@pytest.mark.parametrize("patch, message", [
    ({"colour": "red"}, r"unknown key\(s\) \['colour'\]"),
    ({"obstacles": [{"shape": "circle", "position": [1, 1], "radius": -0.3}]},
     r"obstacles\[0\]\.radius: -0\.3 is outside the allowed range \(0\.0, inf\]"),
    ({"followers": [{"l": 1.2, "beta": 0.0}, {"l": -1.0, "beta": 0.0}]},
     r"followers\[1\]\.l: -1\.0 is outside the allowed range \(0\.0, inf\]"),
    ({"followers": [{"l": 1.2, "beta": 0.0, "leader": "follower_1"}, {"l": 1.0, "beta": 0.0}]},
     r"followers\[0\]\.leader: 'follower_1' is not one of \['leader'\]"),
    ({"followers": [{"l": 1.2, "beta": 0.0}, {"l": 1.0, "beta": 0.0, "leader": "boss"}]},
     r"followers\[1\]\.leader: 'boss' is not one of \['leader', 'follower_0'\]"),
    ({"sensor": {"n_rays": "many"}}, r"sensor\.n_rays: expected an integer"),
    ({"control_dt": 0.2}, r"substeps: control_dt / substeps = 0\.05 s exceeds"),
    ({"followers": [{"l": 1.2, "beta": 0.0, "r_p": 0.5, "r_s": 0.3}]},
     r"followers\[0\]: r_s: 0\.3 must be >= r_p 0\.5"),
    ({"followers": [{"l": 1.2, "beta": 0.0, "r_p": 2.0, "r_s": 2.0}]},
     r"sensor\.max_range: 1\.5 m is shorter than followers\[0\]\.r_p"),
    ({"obstacles": [{"shape": "circle", "radius": 0.2}]}, r"obstacles\[0\]: position: required"),
    ({"obstacles": [{"shape": "box", "position": [0, 0]}]},
     r"obstacles\[0\]: size: required for shape 'box'"),
    ({"obstacles": [{"shape": "box", "position": [0, 0], "size": [1, 1], "radius": 0.2}]},
     r"obstacles\[0\]: radius: not used by shape 'box'"),
    ({"obstacles": [{"shape": "polygon", "position": [0, 0],
                     "vertices": [[0, 0], [2, 0], [0.5, 0.5], [0, 2]]}]}, "must be convex"),
    ({"obstacles": [{"shape": "circle", "radius": 0.2, "position": [0, 0],
                     "motion": {"kind": "linear", "vx": 0.1}}]}, "omit it for a moving"),
    ({"obstacles": [{"shape": "circle", "radius": 0.2,
                     "motion": {"kind": "linear", "amplitude": 0.1}}]},
     r"obstacles\[0\]\.motion: amplitude: not used by trajectory kind 'linear'"),
    ({"leader": {"v_max": 0.2}}, r"leader\.v_max: reference speed"),
    ({"comms": {"loss_start_s": 1.0, "loss_end_s": 2.0, "loss_followers": ["follower_7"]}},
     r"comms\.loss_followers: 'follower_7'"),
    ({"comms": {"loss_start_s": 1.0}}, r"comms: loss_end_s: .*given together"),
    ({"arena": {"walls": True}}, r"arena: bounds: required"),
    ({"arena": {"bounds": [0, 1, 0, 1], "walls": True}}, r"followers\[0\]\.initial_pose"),
    ({"robot": {"preset": "custom"}}, r"robot: params: required"),
    ({"robot": {"preset": "tank"}}, r"robot\.preset: 'tank' is not one of"),
    ({"followers": []}, "at least one follower"),
])
def test_bad_configs_are_rejected_naming_the_field(patch, message):
    with pytest.raises(ConfigError, match=message):
        from_mapping(ScenarioConfig, base(**patch))


_CIRCLE = {"shape": "circle", "radius": 0.3}


@pytest.mark.parametrize("patch, message", [
    # an obstacle on a follower's start pose / on the leader's start
    ({"obstacles": [dict(_CIRCLE, position=[3, 3]), dict(_CIRCLE, position=[-1.4, 1.3],
                                                       label="crate")]},
     r"obstacles\[1\] \('crate'\): lies on the start pose of followers\[0\]\.initial_pose"),
    ({"obstacles": [{"shape": "box", "position": [0.3, 0.0], "size": [0.4, 0.4]}]},
     r"obstacles\[0\]: lies on the start pose of leader"),
    # the start jitter counts: 0.45 m from the centre clears a 0.2 m hull, not hull + jitter
    ({"obstacles": [dict(_CIRCLE, position=[-1.5, 1.95])], "seed_jitter": 0.2},
     r"obstacles\[0\]: lies on the start pose of followers\[0\].*plus the start jitter"),
    # a follower starting on the leader / on another follower
    ({"followers": [{"l": 1.2, "beta": -1.0, "initial_pose": [0.1, 0.2, 0.0]}]},
     r"followers\[0\]\.initial_pose: the robot starts on leader"),
    ({"followers": [{"l": 1.2, "beta": -1.0, "initial_pose": [-1.5, 1.2, 0.0]},
                    {"l": 1.2, "beta": 1.0, "initial_pose": [-1.2, 1.2, 0.0]}]},
     r"followers\[1\]\.initial_pose: the robot starts on followers\[0\]\.initial_pose"),
    # overlapping obstacles: circle-circle, circle-box, box-box (a cross: no corner inside)
    ({"obstacles": [dict(_CIRCLE, position=[3, 3]), dict(_CIRCLE, position=[3.5, 3])]},
     r"obstacles\[1\]: overlaps obstacles\[0\] at t = 0 \(by 0\.1 m\)"),
    ({"obstacles": [{"shape": "box", "position": [3, 3], "size": [1.0, 0.2]},
                    dict(_CIRCLE, position=[3.7, 3.0])]},
     r"obstacles\[1\]: overlaps obstacles\[0\]"),
    ({"obstacles": [{"shape": "box", "position": [3, 3], "size": [1.0, 0.2]},
                    {"shape": "box", "position": [3, 3], "size": [0.2, 1.0]}]},
     r"obstacles\[1\]: overlaps obstacles\[0\]"),
    ({"obstacles": [dict(_CIRCLE, position=[3, 3]),
                    dict(_CIRCLE, motion={"kind": "linear", "x0": 3.2, "y0": 3.0, "vx": 0.1})]},
     r"obstacles\[1\]: overlaps obstacles\[0\] at t = 0"),
])
def test_impossible_worlds_are_rejected_naming_the_item(patch, message):
    with pytest.raises(ConfigError, match=message):
        from_mapping(ScenarioConfig, base(**patch))


def test_touching_and_separate_items_are_accepted():
    sc = from_mapping(ScenarioConfig, base(obstacles=[
        dict(_CIRCLE, position=[3, 3]), dict(_CIRCLE, position=[3.6, 3]),       # touching
        {"shape": "box", "position": [5, 3], "size": [1.0, 0.2], "angle": 0.3},
        dict(_CIRCLE, position=[-1.5, 1.2 + 0.2 + 0.3 + 1e-6])]))               # grazes a hull
    assert len(sc.obstacles) == 4


def test_custom_robot_params():
    sc = from_mapping(ScenarioConfig, base(robot={"preset": "custom", "params": {
        "b": 0.1, "d": 0.05, "r": 0.05, "m_c": 2.0, "m_w": 0.5, "I_c": 0.1, "I_w": 0.001,
        "I_m": 0.0005}}))
    p = sc.robot.robot_params()
    assert (p.b, p.m) == (0.1, 3.0)
    World(sc, np.random.default_rng(0)).step({})


def test_trajectory_config_builds_core_objects():
    s = TrajectoryConfig().build()
    assert (s.vx, s.amplitude, s.omega) == (0.38, 1.5, 0.18)  # eq. (42) defaults
    st = TrajectoryConfig(kind="static", x0=1.0, y0=2.0).build()
    np.testing.assert_array_equal(st.position(5.0), [1.0, 2.0])


# --------------------------------------------------------------------------- random clutter
def test_random_clutter_same_seed_same_world():
    a, b, c = random_clutter(7), random_clutter(7), random_clutter(8)
    assert a == b
    assert a.obstacles != c.obstacles
    assert load_scenario("random_clutter", seed=7) == a
    assert load_scenario("random_clutter").description.startswith("random_clutter(seed=0")


@pytest.mark.parametrize("formation", ["wedge", "line", "column"])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_random_clutter_guarantees(formation, seed):
    sc = random_clutter(seed, n_followers=3, formation=formation, n_static=5, n_moving=2,
                        difficulty=0.7)
    assert len(sc.followers) == 3
    assert sum(o.is_moving for o in sc.obstacles) == 2 and len(sc.obstacles) == 7
    if formation == "column":
        assert [f.leader for f in sc.followers] == ["leader", "follower_0", "follower_1"]
    times = np.linspace(0.0, sc.max_cycles * sc.control_dt, 401)
    paths = nominal_paths(sc, times)
    need = 0.5 + sc.robot.body_radius
    starts = np.array([paths[n][0, :2] for n in paths])
    for f, n in zip(sc.followers, sc.follower_names, strict=True):
        np.testing.assert_allclose(f.initial_pose[:2], paths[n][0, :2])
    for o in sc.obstacles:
        lo, hi = 0.15, 0.4
        assert lo <= o.bounding_radius() <= hi * math.sqrt(2) + 1e-9
        if o.is_moving:
            c = np.array([o.centre(float(t)) for t in times])
            assert (np.hypot(*(c - paths["leader"][:, :2]).T) - o.radius).min() >= need
        else:
            assert surface_distance(o, paths["leader"][:, :2]).min() >= need
        assert surface_distance(o, starts, 0.0).min() >= 0.35 + sc.robot.body_radius
    statics = [o for o in sc.obstacles if not o.is_moving]
    for i, a in enumerate(statics):
        for b in statics[i + 1:]:
            assert np.hypot(*(a.centre() - b.centre())) > a.bounding_radius() + b.bounding_radius()


def _boundary(o, t=0.0, n=400) -> np.ndarray:
    """Dense samples (n, 2) of an obstacle's outline at time ``t``, built from its config by
    hand (the tests' own geometry, not ``sim.geometry``)."""
    c = np.asarray(o.centre(t))
    if o.shape == "circle":
        a = np.linspace(0.0, 2 * math.pi, n, endpoint=False)
        return c + o.radius * np.stack([np.cos(a), np.sin(a)], -1)
    w, h = o.size
    corners = np.array([[-w / 2, -h / 2], [w / 2, -h / 2], [w / 2, h / 2], [-w / 2, h / 2]])
    ca, sa = math.cos(o.angle), math.sin(o.angle)
    corners = corners @ np.array([[ca, sa], [-sa, ca]]) + c
    u = np.linspace(0.0, 1.0, n // 4, endpoint=False)[:, None]
    return np.concatenate([corners[k] + u * (corners[(k + 1) % 4] - corners[k])
                           for k in range(4)])


def _segments_cross(path, a, b) -> bool:
    """Brute force: does the polyline ``path`` cross segment a-b (sign changes of both)?"""
    def side(p, q, r):
        return (q[0] - p[0]) * (r[..., 1] - p[1]) - (q[1] - p[1]) * (r[..., 0] - p[0])
    s_path = np.sign(side(a, b, path))
    for k in np.flatnonzero(s_path[:-1] * s_path[1:] <= 0):
        p, q = path[k], path[k + 1]
        if side(p, q, a) * side(p, q, b) <= 0:
            return True
    return False


ISSUE_SETTINGS = {
    "defaults": dict(),
    "hard": dict(difficulty=0.9, n_static=8, n_moving=3),
    "line4": dict(n_followers=4, formation="line", difficulty=0.7),
    "column3": dict(n_followers=3, formation="column", n_moving=3, difficulty=0.7),
    "wedge8": dict(n_followers=8, difficulty=1.0, n_static=8, n_moving=3),
}


@pytest.mark.parametrize("setting", sorted(ISSUE_SETTINGS))
@pytest.mark.parametrize("seed", [11, 12])
def test_random_clutter_builds_only_passable_worlds(setting, seed):
    """docs/scenarios.md "Guarantees", checked with the tests' own outline samples: no
    follower's nominal path crosses a static gap narrower than ``pass_gap``; no follower's
    nominal position sits in a narrow gap next to a mover (surface distances summing to less
    than ``pass_gap``); movers slower than half the slowest follower."""
    sc = random_clutter(seed, **ISSUE_SETTINGS[setting])
    hull = sc.robot.body_radius
    pass_gap = 2 * (hull + 0.2)
    times = np.linspace(0.0, sc.max_cycles * sc.control_dt, 201)
    paths = nominal_paths(sc, times)
    followers = [paths[n][:, :2] for n in sc.follower_names]
    v_slowest = min(f.v_max for f in sc.followers)
    statics = [o for o in sc.obstacles if not o.is_moving]
    movers = [o for o in sc.obstacles if o.is_moving]
    for i, a in enumerate(statics):
        pa = _boundary(a)
        for b in statics[i + 1:]:
            pb = _boundary(b)
            d = np.hypot(*(pa[:, None, :] - pb[None, :, :]).transpose(2, 0, 1))
            gap = float(d.min())
            assert gap >= 0.1 - 1e-3
            if gap < pass_gap:
                k, m = np.unravel_index(int(np.argmin(d)), d.shape)
                assert not any(_segments_cross(f, pa[k], pb[m]) for f in followers), (gap,)
    for mv in movers:
        assert math.hypot(mv.motion.vx, mv.motion.vy) <= 0.5 * v_slowest + 1e-12
        for other in statics + [o for o in movers if o is not mv]:
            for t in times[::4]:
                pm, po = _boundary(mv, t, 100), _boundary(other, t, 100)
                gap = float(np.min(np.hypot(*(pm[:, None] - po[None]).transpose(2, 0, 1))))
                if gap >= pass_gap:
                    continue
                k = int(np.searchsorted(times, t))
                for f in followers:
                    d_m = float(np.min(np.hypot(*(pm - f[k]).T)))
                    d_o = float(np.min(np.hypot(*(po - f[k]).T)))
                    assert d_m + d_o >= pass_gap - 0.02, (t, gap, d_m, d_o)


def test_random_clutter_rejects_movers_a_follower_cannot_outrun():
    with pytest.raises(ConfigError, match=r"speed_range: the fastest mover \(0\.6 m/s\)"):
        random_clutter(0, speed_range=(0.1, 0.6))
    assert random_clutter(0, speed_range=(0.1, 0.6), mover_speed_frac=0.6).obstacles


def test_random_clutter_bad_params():
    with pytest.raises(ConfigError, match="difficulty"):
        random_clutter(0, difficulty=1.5)
    with pytest.raises(ConfigError, match="size_range"):
        random_clutter(0, size_range=(0.5, 0.1))
    with pytest.raises(ConfigError, match=r"params\.formation"):
        load_scenario("random_clutter", formation="blob")


def test_sampler_accepts_parameters_whose_own_seed_cannot_be_built():
    # a short horizon leaves few mover placements: some seeds have no world, others do; the
    # sampler must not reject valid parameters because the file's own seed is one of the former
    from formation_marl.sim.scenarios import UnbuildableWorld, random_clutter, scenario_sampler

    params = dict(n_followers=2, formation="wedge", n_static=4, n_moving=1, difficulty=0.5,
                  horizon_s=10.0)
    built, failed = [], []
    for seed in (0, 300001):  # the file's own seed (0) has no world here, 300001 has
        try:
            random_clutter(seed=seed, **params)
            built.append(seed)
        except UnbuildableWorld as exc:
            assert f"seed={seed}" in str(exc) and "could not place" in str(exc)
            failed.append(seed)
    assert failed == [0] and built == [300001]
    sample = scenario_sampler("random_clutter", **params)
    assert sample(built[0]).obstacles
    with pytest.raises(UnbuildableWorld, match=f"seed={failed[0]}"):
        sample(failed[0])
