"""Physics of formation_marl.sim.world.World against the paper's model (eqs. (1)-(3), (7))."""

from __future__ import annotations

import math

import numpy as np
import pytest
import world_facts as wf

from formation_marl.configio import from_mapping
from formation_marl.core.robot import PAPER_SIM_ROBOT, integrate_dynamics
from formation_marl.core.trajectories import Linear, Sinusoid
from formation_marl.sim.config import ScenarioConfig
from formation_marl.sim.world import NO_OBSTACLE_CLEARANCE, World

FAR = [10.0, 10.0, 0.3]  # far from the leader's start at the origin


def make(followers=None, **kw) -> ScenarioConfig:
    data = {
        "leader": {"v_max": 0.6},
        "followers": followers or [{"l": 1.2, "beta": -1.0, "initial_pose": FAR}],
    }
    data.update(kw)
    return from_mapping(ScenarioConfig, data)


def world(scenario: ScenarioConfig, seed: int = 0) -> World:
    return World(scenario, np.random.default_rng(seed))


# --------------------------------------------------------------------------- eq. (7)
PROFILES = {
    "straight": lambda t: np.array([0.1, 0.1]),
    "spin": lambda t: np.array([0.1, -0.1]),
    "turn": lambda t: np.array([0.15 + 0.1 * np.sin(1.3 * t), 0.05 - 0.1 * np.cos(0.7 * t)]),
}


def open_loop_errors(profile, substeps: int, steps: int = 150):
    """Max errors of World vs a fine RK4 integration of eqs. (6)-(7) (core.robot)."""
    sc = make(substeps=substeps, enforce_velocity_limits=False)
    w = world(sc)
    q, wv = np.array(FAR), np.zeros(2)
    e_pos = e_th = e_wv = 0.0
    for k in range(steps):
        tau = PROFILES[profile](k * sc.control_dt)
        w.step({"follower_0": tau})
        q, wv = integrate_dynamics(q, wv, tau, sc.control_dt, PAPER_SIM_ROBOT,
                                   max_substep=0.002)
        pose = wf.pose(w, "follower_0")
        e_pos = max(e_pos, float(np.hypot(*(pose[:2] - q[:2]))))
        e_th = max(e_th, abs(math.remainder(pose[2] - q[2], 2 * math.pi)))
        e_wv = max(e_wv, float(np.max(np.abs(wf.wheels(w, "follower_0") - wv))))
    return e_pos, e_th, e_wv, wv


@pytest.mark.parametrize("profile", sorted(PROFILES))
def test_open_loop_matches_eq7_rk4(profile):
    """3 s of open-loop torques (no contacts, no disturbance) at the default 0.005 s substep:
    position within 5 mm, heading within 2 mrad, wheel speeds within 0.01 rad/s of RK4."""
    e_pos, e_th, e_wv, wv = open_loop_errors(profile, substeps=4)
    assert np.max(np.abs(wv)) > 0.5  # the robot really moved
    assert e_pos < 5e-3
    assert e_th < 2e-3
    assert e_wv < 1e-2


def test_open_loop_error_is_first_order_in_substep():
    """Semi-implicit Euler: 4x smaller substeps -> about 4x smaller error (ratio < 0.35)."""
    coarse = open_loop_errors("turn", substeps=4)
    fine = open_loop_errors("turn", substeps=16)
    for c, f in zip(coarse[:3], fine[:3], strict=True):
        assert f < 0.35 * c


def test_rigid_body_matches_paper_parameters():
    w = world(make())
    body = w.physics.robots[wf.row(w, "follower_0")].body
    p = PAPER_SIM_ROBOT
    d_cog = p.m_c * p.d / p.m
    assert body.mass == pytest.approx(p.m)
    assert body.center_of_gravity.x == pytest.approx(d_cog)
    assert body.center_of_gravity.y == 0.0
    # parallel axis: inertia about M equals the paper's I
    assert body.moment + p.m * d_cog ** 2 == pytest.approx(p.I)
    np.testing.assert_allclose(wf.pose(w, "follower_0"), FAR, atol=1e-12)


def test_no_lateral_slip_while_turning():
    """Constraint (3): M's displacement over each control period lies along the mean heading;
    lateral slip speed stays below 1e-3 m/s during hard turning at up to 1 m/s."""
    sc = make(enforce_velocity_limits=False)
    w = world(sc)
    prev = wf.pose(w, "follower_0")
    worst, fastest = 0.0, 0.0
    for k in range(250):
        t = k * sc.control_dt
        w.step({"follower_0": np.array([0.4 + 0.3 * np.sin(2 * t), -0.1 + 0.3 * np.cos(t)])})
        pose = wf.pose(w, "follower_0")
        dp = pose[:2] - prev[:2]
        th_mid = prev[2] + 0.5 * math.remainder(pose[2] - prev[2], 2 * math.pi)
        slip = (-math.sin(th_mid) * dp[0] + math.cos(th_mid) * dp[1]) / sc.control_dt
        worst = max(worst, abs(slip))
        fastest = max(fastest, abs(wf.velocity(w, "follower_0")[1]))
        prev = pose
    assert fastest > 0.8  # turning hard (rad/s)
    assert worst < 1e-3


def test_zero_torque_keeps_robot_at_rest():
    w = world(make())
    for _ in range(50):
        w.step({})
    np.testing.assert_allclose(wf.pose(w, "follower_0"), FAR, atol=1e-12)
    np.testing.assert_allclose(wf.velocity(w, "follower_0"), 0.0, atol=1e-12)


def test_torque_clipping_and_velocity_limits():
    sc = make(followers=[{"l": 1.2, "beta": -1.0, "initial_pose": FAR, "v_max": 0.5,
                          "w_max": 0.8}], robot={"tau_max": 2.0})
    w = world(sc)
    for _ in range(200):
        w.step({"follower_0": [50.0, 3.0]})
        np.testing.assert_array_equal(np.array(wf.fact(w, "torque", "follower_0")), [2.0, 2.0])
        v, om = wf.velocity(w, "follower_0")
        assert abs(v) <= 0.5 + 1e-9 and abs(om) <= 0.8 + 1e-9
    assert wf.velocity(w, "follower_0")[0] == pytest.approx(0.5)
    w.step({"follower_0": [2.0, -2.0]})
    for _ in range(100):
        w.step({"follower_0": [2.0, -2.0]})
    assert wf.velocity(w, "follower_0")[1] == pytest.approx(0.8)


def test_bad_torque_inputs_rejected():
    w = world(make())
    with pytest.raises(ValueError, match="follower_0"):
        w.step({"follower_0": [float("nan"), 0.0]})
    with pytest.raises(ValueError, match="follower_0"):
        w.step({"follower_0": [1.0, 2.0, 3.0]})
    with pytest.raises(KeyError, match="follower_9"):
        w.step({"follower_9": [0.0, 0.0]})
    with pytest.raises(KeyError, match="leader"):
        w.step({"leader": [0.0, 0.0]})
    with pytest.raises(ValueError, match="follower_0"):
        w.step({"follower_0": (float("inf"), 0.0)})
    # the array form: shape (n_followers, 2), followers order
    with pytest.raises(ValueError, match=r"expected \(1, 2\)"):
        w.step(np.zeros((2, 2)))
    with pytest.raises(ValueError, match="follower_0.*finite"):
        w.step(np.array([[0.0, np.nan]]))
    with pytest.raises(ValueError, match="not real numbers"):
        w.step(np.array([["a", "b"]]))
    assert w.step_count == 0  # nothing was stepped by the rejected calls
    # odd inputs: a clear ValueError naming the follower, never a raw TypeError/OverflowError
    for bad in ("ab", (1 + 2j, 0.0), {"a": 1}, (10**400, 0.0), (True, False),
                np.array([1 + 1j, 0]), np.ma.masked_array([1.0, 2.0], mask=[True, False]),
                [1.0, [2.0, 3.0]]):
        with pytest.raises(ValueError, match="follower_0"):
            w.step({"follower_0": bad})
    with pytest.raises(ValueError, match="mapping follower"):
        w.step([(0.0, 0.0)])
    with pytest.raises(ValueError, match="not real numbers"):
        w.step(np.array([[1 + 1j, 0.0]]))
    assert w.step_count == 0


def test_rejected_torques_change_no_state():
    """A bad torque for a later follower leaves every follower's applied torque untouched."""
    sc = make(followers=[{"l": 1.2, "beta": -1.0, "initial_pose": FAR},
                         {"l": 1.2, "beta": 1.0, "initial_pose": [12.0, 10.0, 0.0]}])
    w = world(sc)
    w.step({"follower_0": (0.1, 0.2), "follower_1": (0.3, 0.4)})

    def now(w):  # recomputed from the parts, not the World's per-step facts
        phys = w.physics
        return ([rb.tau_f for rb in phys.robots], phys.states().poses.tolist(),
                w.queries.contacts(), w.queries.clearances(), w.queries.comms())

    before = (now(w), w.readout())
    with pytest.raises(ValueError, match="follower_1"):
        w.step({"follower_0": (0.5, -0.5), "follower_1": (float("nan"), 0.0)})
    assert (now(w), w.readout()) == before
    assert wf.fact(w, "torque", "follower_0") == (0.1, 0.2)
    assert w.step_count == 1


def test_array_and_mapping_torques_step_identically():
    sc = make(followers=[{"l": 1.2, "beta": -1.0, "initial_pose": FAR},
                         {"l": 1.2, "beta": 1.0, "initial_pose": [12.0, 10.0, 0.0]}])
    a, b = world(sc), world(sc)
    rng = np.random.default_rng(5)
    for _ in range(40):
        tau = rng.uniform(-2.0, 2.0, (2, 2))  # beyond tau_max sometimes: clipped alike
        a.step(tau)
        b.step({"follower_0": tau[0], "follower_1": tau[1]})
        np.testing.assert_array_equal(a.states().poses, b.states().poses)
        np.testing.assert_array_equal(np.array(wf.fact(a, "torque", "follower_1")),
                                      np.array(wf.fact(b, "torque", "follower_1")))
    assert np.abs(np.array(wf.fact(a, "torque", "follower_0"))).max() <= sc.robot.tau_max


def test_disturbance_bounded_seeded_and_applied():
    sc = make(disturbance={"kind": "uniform", "max_torque": 3.0})
    a, b, c = world(sc, 1), world(sc, 1), world(sc, 2)
    seen = []
    for _ in range(100):
        for w in (a, b, c):
            w.step({})
        da = np.array(wf.fact(a, "disturbance", "follower_0"))
        assert np.all(np.abs(da) <= 3.0)
        np.testing.assert_array_equal(da, np.array(wf.fact(b, "disturbance", "follower_0")))
        seen.append(da)
    assert not np.array_equal(np.array(wf.fact(a, "disturbance", "follower_0")),
                              np.array(wf.fact(c, "disturbance", "follower_0")))
    assert np.max(np.abs(seen)) > 2.0  # spans the allowed range
    # the disturbance moves a robot that gets no command
    assert np.hypot(*(wf.pose(a, "follower_0")[:2] - np.array(FAR[:2]))) > 1e-4


# --------------------------------------------------------------------------- leader, obstacles
def test_leader_tracks_its_reference_exactly():
    sc = make()
    w = world(sc)
    ref = Sinusoid()
    # initial heading = the reference's tangent (eq. (42): atan2(0.27, 0.38))
    assert wf.pose(w, "leader")[2] == pytest.approx(math.atan2(1.5 * 0.18, 0.38))
    for _ in range(300):
        w.step({})
        np.testing.assert_allclose(wf.pose(w, "leader"), ref.pose(w.t), atol=1e-9)
        np.testing.assert_allclose(wf.velocity(w, "leader"), ref.unicycle(w.t), atol=1e-12)
    assert w.t == pytest.approx(6.0)
    assert w.physics.leader_trajectory == ref


def test_moving_obstacles_follow_their_trajectories():
    sc = make(obstacles=[
        {"shape": "circle", "radius": 0.2,
         "motion": {"kind": "linear", "x0": -0.35, "y0": 2.42, "vx": 0.1, "vy": -0.1}},
        {"shape": "box", "size": [0.4, 0.2], "angle": 0.3,
         "motion": {"kind": "piecewise", "x0": 5.0, "y0": -3.0, "segments": [
             {"duration": 1.0, "heading": 0.0, "speed": 0.3, "accel": -0.3},
             {"duration": 1.0, "heading": math.pi, "speed": 0.0, "accel": 0.5}]}},
    ])
    w = world(sc)
    lin = Linear(x0=-0.35, y0=2.42, vx=0.1, vy=-0.1)
    pw = sc.obstacles[1].motion.build()
    for _ in range(150):
        w.step({})
        np.testing.assert_allclose(w.obstacles[0].position, lin.position(w.t), atol=1e-9)
        np.testing.assert_allclose(w.obstacles[0].velocity, [0.1, -0.1], atol=1e-12)
        np.testing.assert_allclose(w.obstacles[1].position, pw.position(w.t), atol=1e-9)
        body = w.physics.obstacle_shapes[0].body
        np.testing.assert_allclose(tuple(body.position), lin.position(w.t), atol=1e-9)
    # piecewise: stopped at t = 1 s, reversed, 0.5 m/s^2 for 2 s (last segment continues)
    np.testing.assert_allclose(w.obstacles[1].velocity, [-1.0, 0.0], atol=1e-9)
    verts = w.obstacles[1].vertices()
    assert verts.shape == (4, 2)
    np.testing.assert_allclose(verts.mean(axis=0), w.obstacles[1].position, atol=1e-12)


# --------------------------------------------------------------------------- contacts
def drive(w: World, name: str, steps: int, tau=(1.0, 1.0)) -> None:
    for _ in range(steps):
        w.step({name: np.array(tau)})


def test_contact_with_wall_registers():
    sc = make(followers=[{"l": 1.2, "beta": -1.0, "initial_pose": [8.5, 0.0, 0.0]}],
              arena={"bounds": [-5.0, 9.5, -5.0, 5.0], "walls": True})
    w = world(sc)
    assert wf.fact(w, "clearance", "follower_0") == pytest.approx(9.5 - 8.5 - 0.2)
    assert sum(wf.fact(w, "contacts", "follower_0")) == 0
    hit_step = None
    for k in range(200):
        w.step({"follower_0": np.array([1.0, 1.0])})
        if wf.fact(w, "collided", "follower_0") and hit_step is None:
            hit_step = k
    assert hit_step is not None
    assert wf.contacts(w, "follower_0")["wall"] >= 1
    assert wf.contacts(w, "follower_0")["obstacle"] == 0
    # pushed against the wall: the hull stops at the wall (within the collision slop)
    assert wf.pose(w, "follower_0")[0] == pytest.approx(9.5 - 0.2, abs=0.02)
    assert wf.fact(w, "collided", "follower_0")  # still touching


@pytest.mark.parametrize("obstacle", [None, {"shape": "circle", "position": [1.0, 0.0],
                                             "radius": 0.3},
                                      {"shape": "box", "position": [1.0, 0.0], "size": [0.4, 1.0]}])
def test_robot_pushing_into_a_wall_or_obstacle_comes_to_rest(obstacle):
    """Full torque into a wall / obstacle: the contact solver cancels the push, so the robot
    settles at rest (no phantom speed in its wheel velocities) and sinks no deeper than the
    collision slop."""
    from formation_marl.sim.world import COLLISION_SLOP

    kw = ({"obstacles": [obstacle]} if obstacle else
          {"arena": {"bounds": [-5.0, 1.0, -5.0, 5.0], "walls": True}})
    sc = make(followers=[{"l": 1.2, "beta": -1.0, "initial_pose": [0.0, 0.0, 0.0]}],
              leader={"v_max": 0.6, "trajectory": {"kind": "static", "x0": -4.0, "y0": -4.0}},
              **kw)
    w = world(sc)
    for _ in range(400):
        w.step({"follower_0": np.array([3.0, 3.0])})
    assert wf.fact(w, "collided", "follower_0")
    assert np.abs(wf.velocity(w, "follower_0")).max() < 1e-6
    assert np.abs(wf.wheels(w, "follower_0")).max() < 1e-5
    assert wf.fact(w, "clearance", "follower_0") >= -COLLISION_SLOP - 1e-6


def test_contact_with_static_obstacle_and_clearance():
    sc = make(followers=[{"l": 1.2, "beta": -1.0, "initial_pose": [6.0, 0.0, 0.0]}],
              obstacles=[{"shape": "circle", "position": [7.5, 0.0], "radius": 0.3},
                         {"shape": "box", "position": [6.0, 3.0], "size": [1.0, 1.0]}])
    w = world(sc)
    assert wf.fact(w, "clearance", "follower_0") == pytest.approx(1.5 - 0.3 - 0.2)
    assert wf.fact(w, "nearest", "follower_0") == 0
    drive(w, "follower_0", 150, tau=(0.5, 0.5))
    assert wf.contacts(w, "follower_0")["obstacle"] >= 1
    assert wf.fact(w, "clearance", "follower_0") == pytest.approx(0.0, abs=0.02)
    assert wf.fact(w, "collided", "follower_0")


def test_robot_robot_contact_counts_both():
    sc = make(followers=[{"l": 1.2, "beta": -1.0, "initial_pose": [5.0, 0.0, 0.0]},
                         {"l": 1.2, "beta": 1.0, "initial_pose": [6.5, 0.0, math.pi]}])
    w = world(sc)
    gap = np.hypot(*(wf.pose(w, "follower_0") - wf.pose(w, "follower_1"))[:2])
    assert gap - 2 * sc.robot.body_radius == pytest.approx(1.5 - 0.4)  # hulls 1.1 m apart
    for _ in range(120):
        w.step({"follower_0": np.array([0.5, 0.5]), "follower_1": np.array([0.5, 0.5])})
    assert wf.contacts(w, "follower_0")["robot"] >= 1
    assert wf.contacts(w, "follower_1")["robot"] >= 1
    assert sum(wf.fact(w, "contacts", "follower_0")) == wf.contacts(w, "follower_0")["robot"]


def test_follower_hit_by_leader_counts():
    # the leader starts at the origin heading ~35 deg; a follower sits on its path
    ref = Sinusoid()
    p = ref.position(2.0)
    sc = make(followers=[{"l": 1.2, "beta": -1.0, "initial_pose": [p[0], p[1], 0.0]}])
    w = world(sc)
    for _ in range(150):
        w.step({})
    assert wf.contacts(w, "follower_0")["robot"] >= 1
    assert wf.contacts(w, "leader")["robot"] >= 1


def test_no_obstacles_clearance_sentinel():
    w = world(make())
    assert wf.fact(w, "clearance", "follower_0") == NO_OBSTACLE_CLEARANCE
    assert wf.fact(w, "nearest", "follower_0") == -1


# --------------------------------------------------------------------------- comms, state
def test_comms_range_and_scheduled_loss():
    sc = make(followers=[{"l": 1.2, "beta": -1.0, "initial_pose": [-1.0, 1.0, 0.0]},
                         {"l": 1.2, "beta": 1.0, "initial_pose": [30.0, 0.0, 0.0]}],
              comms={"range_m": 5.0, "loss_start_s": 0.1, "loss_end_s": 0.2,
                     "loss_followers": ["follower_0"]})
    w = world(sc)
    assert wf.fact(w, "comms", "leader")
    assert wf.fact(w, "comms", "follower_0")
    assert not wf.fact(w, "comms", "follower_1")  # 30 m away, range 5 m
    ups = []
    for _ in range(15):
        w.step({})
        ups.append(wf.fact(w, "comms", "follower_0"))
    # t = 0.02 k: down for 0.1 <= t < 0.2, i.e. steps 5..9
    assert ups == [t < 0.1 - 1e-12 or t >= 0.2 - 1e-12 for t in 0.02 * np.arange(1, 16)]


def test_global_state_after_one_step():
    """Time, the robots' states and the obstacles' (position, velocity, bounding radius)."""
    sc = make(obstacles=[{"shape": "circle", "radius": 0.2,
                          "motion": {"kind": "linear", "x0": 3.0, "y0": 0.0, "vx": -0.1}}])
    w = world(sc)
    w.step({"follower_0": [0.3, 0.1]})
    assert w.t == pytest.approx(0.02)
    states = w.states()
    assert states.poses.shape == (2, 3) and states.velocities.shape == (2, 2)
    assert np.all(np.isfinite(states.poses)) and np.all(np.isfinite(states.velocities))
    assert wf.velocity(w, "follower_0")[0] > 0.0  # both wheels pushed forward
    (ob,) = w.obstacles
    np.testing.assert_allclose([*ob.position, *ob.velocity, ob.bounding_radius],
                               [3.0 - 0.002, 0.0, -0.1, 0.0, 0.2])


# --------------------------------------------------------------------------- determinism
def test_same_seed_bit_identical_replay():
    sc = make(followers=[{"l": 1.2, "beta": -1.0, "initial_pose": [-1.0, 1.0, 0.0]},
                         {"l": 1.2, "beta": 1.0, "initial_pose": [-0.6, -1.0, 0.3]}],
              obstacles=[{"shape": "circle", "position": [0.5, 1.2], "radius": 0.3},
                         {"shape": "circle", "radius": 0.2, "motion": {
                             "kind": "linear", "x0": 2.0, "y0": -1.0, "vx": -0.2, "vy": 0.1}}],
              disturbance={"kind": "uniform", "max_torque": 3.0},
              sensor={"noise_std": 0.02, "dropout_prob": 0.1},
              seed_jitter=0.1, seed_jitter_theta=0.1)

    def run(seed):
        w = world(sc, seed)
        act = np.random.default_rng(99)
        states, scans = [], []
        for _ in range(200):
            w.step({n: act.uniform(-3, 3, 2) for n in w.followers})
            s = w.states()
            states.append(np.concatenate([s.poses.ravel(), s.velocities.ravel(),
                                          *(ob.position for ob in w.obstacles)]))
            scans.append(np.concatenate([wf.scan(w, n) for n in w.followers]))
        counts = [sum(wf.fact(w, "contacts", n)) for n in w.followers]
        return np.array(states), np.array(scans), counts

    s1, r1, c1 = run(5)
    s2, r2, c2 = run(5)
    s3, _, _ = run(6)
    assert np.array_equal(s1, s2)
    assert np.array_equal(r1, r2)
    assert c1 == c2
    assert not np.array_equal(s1, s3)
    assert sum(c1) >= 1  # contacts happened, so the replay covers the contact solver


def test_moving_obstacle_pushes_a_resting_robot():
    sc = make(followers=[{"l": 1.2, "beta": -1.0, "initial_pose": [6.0, 0.0, 0.0]}],
              obstacles=[{"shape": "circle", "radius": 0.2, "motion": {
                  "kind": "linear", "x0": 6.0, "y0": -1.5, "vx": 0.0, "vy": 0.5}}])
    w = world(sc)
    for _ in range(150):  # 3 s: the obstacle passes y = 0 at t = 3 s
        w.step({})
    assert wf.contacts(w, "follower_0")["obstacle"] == 1
    pose = wf.pose(w, "follower_0")
    assert np.hypot(pose[0] - 6.0, pose[1]) > 0.05 or abs(pose[2]) > 0.05  # shoved


def test_world_copy_and_pickle_give_a_clear_error():
    import copy
    import pickle

    w = world(make())
    for fn in (copy.deepcopy, copy.copy, pickle.dumps):
        with pytest.raises(TypeError, match="build another World"):
            fn(w)
