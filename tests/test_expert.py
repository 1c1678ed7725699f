"""Fast unit tests of the classical policies on hand-made observations (no simulator).

The observations follow the ``formation_v0`` layout through ``AgentSpec.obs_slices``; ranges
of circular obstacles are ray-cast in closed form.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from expert_obs import R_D, assert_valid_action, make_obs, make_spec
from expert_obs import cast as cast_circles

from formation_marl.baselines.apfm import APFMPolicy
from formation_marl.baselines.base import available_policies
from formation_marl.baselines.expert import ExpertConfig, ExpertPolicy
from formation_marl.baselines.tracking import (
    FormationOnlyPolicy,
    TrackingConfig,
    TrackingStack,
    WaypointPredictor,
    formation_reference,
    odometry_step,
    parse_observation,
    pursuit_inputs,
)
from formation_marl.core.robot import PAPER_EXPERIMENT_ROBOT, PAPER_SIM_ROBOT, body_velocity


# --------------------------------------------------------------------------- tracking stack
def test_odometry_step_closed_forms():
    p = PAPER_SIM_ROBOT
    # straight: both wheels 5 rad/s -> v = r * 5 = 0.4 m/s for 0.5 s
    q = odometry_step((1.0, 2.0, 0.5), (5.0, 5.0), 0.5, p)
    assert np.allclose(q, [1.0 + 0.2 * math.cos(0.5), 2.0 + 0.2 * math.sin(0.5), 0.5])
    # spin in place: v = 0, w = r (v1 - v2) / 2b = 0.08 * 2 / 0.25
    q = odometry_step((0.0, 0.0, 0.0), (1.0, -1.0), 1.0, p)
    assert np.allclose(q, [0.0, 0.0, 0.64])
    # arc: a quarter circle of radius v / w ends at (R, R)
    v, w = 0.4, 0.5
    wheels = ((v + p.b * w) / p.r, (v - p.b * w) / p.r)
    q = odometry_step((0.0, 0.0, 0.0), wheels, (math.pi / 2) / w, p)
    assert np.allclose(q, [v / w, v / w, math.pi / 2])


def test_waypoint_predictor_moves_held_waypoint_along_21_23():
    wp = WaypointPredictor(dt=0.1)
    E = np.array([1.0, 0.5, math.pi / 2])
    assert np.allclose(wp.predict(E, 0.4, 0.0, comms=True), E)
    # 10 steps without comms: straight motion along the held heading (+y of the body frame)
    for _ in range(9):
        wp.predict(E, 0.4, 0.0, comms=False)
    out = wp.predict(E, 0.4, 0.0, comms=False)
    assert np.allclose(out, [1.0, 0.5 + 0.4, math.pi / 2])
    assert np.allclose(wp.predict(E, 0.4, 0.0, comms=True), E)  # link back: no offset


def test_formation_reference_heads_along_true_waypoint_velocity():
    l, beta, v, w = 1.2, math.pi / 3, 0.4, 0.2
    E, vr, wr = formation_reference([0.0, 0.0, 0.0], v, w, l, beta)
    lat = -l * w * math.cos(beta)
    assert math.isclose(vr, math.hypot(v, lat))
    assert math.isclose(E[2], math.atan2(lat, v))
    assert wr == w
    E2, v2, w2 = formation_reference([0.1, 0.2, 0.3], v, w, l, beta, heading="leader")
    assert np.allclose(E2, [0.1, 0.2, 0.3]) and v2 == v and w2 == w
    with pytest.raises(ValueError, match="heading"):
        formation_reference([0, 0, 0], v, w, l, beta, heading="sideways")


def test_pursuit_inputs_arc_through_waypoint():
    v, w = pursuit_inputs([0.0, 0.5], 0.4, 10.0)  # waypoint straight left: circle radius 0.25
    assert v == 0.4 and math.isclose(w, 0.4 / 0.25)
    assert pursuit_inputs([1.0, 0.0], 0.4, 10.0)[1] == 0.0
    assert pursuit_inputs([0.0, -0.1], 0.4, 1.0)[1] == -1.0  # clipped to -w_max


def test_tracking_stack_drives_toward_waypoint_and_is_finite():
    st = TrackingStack(PAPER_SIM_ROBOT, 0.02, 10.0, 1.1, math.pi / 2)
    a = st.step([1.0, 0.0, 0.0], 0.4, 0.0, [0.0, 0.0])
    assert_valid_action(a)
    assert a[0] > 0 and a[1] > 0 and math.isclose(a[0], a[1], rel_tol=1e-6)
    st.reset()
    a = st.step([0.3, 0.5, 1.0], 0.4, 0.0, [0.0, 0.0])  # waypoint on the left: turn left
    assert a[0] > a[1]
    a = st.step([np.nan, 0.0, 0.0], np.inf, 0.0, [np.nan, 0.0])
    assert_valid_action(a)


def test_lateral_gain_schedule_closed_form():
    st = TrackingStack(PAPER_EXPERIMENT_ROBOT, 0.02, 0.05, 0.1, math.pi / 2,
                       TrackingConfig(lateral_omega_min=0.7, lateral_speed_floor=0.1))
    assert math.isclose(st.lateral_gain(0.02), (0.7 / 0.02) ** 2)    # 1225 1/m^2
    assert math.isclose(st.lateral_gain(-0.02), (0.7 / 0.02) ** 2)   # |v_w|
    assert math.isclose(st.lateral_gain(0.0), (0.7 / 0.01) ** 2)     # floor 0.1 v_max
    assert st.lateral_gain(0.4) == st.config.kinematic.K2             # 6 * 0.4^2 > 0.7^2
    off = TrackingStack(PAPER_EXPERIMENT_ROBOT, 0.02, 0.05, 0.1, math.pi / 2,
                        TrackingConfig(lateral_omega_min=None))
    assert off.lateral_gain(0.02) == off.config.kinematic.K2
    with pytest.raises(ValueError, match="lateral_speed_floor"):
        TrackingConfig(lateral_speed_floor=0.0)


def _lateral_offset_after(config, t_end_s=15.0, v_w=0.02, y0=0.035):
    """Formation tracking of a straight waypoint at ``v_w`` (m/s), the robot starting ``y0`` m
    to its side with the same heading, ideal wheels (the wheel speeds equal ``v_c``): the
    lateral error ``y_E`` (m) after ``t_end_s``."""
    dt = 0.02
    st = TrackingStack(PAPER_EXPERIMENT_ROBOT, dt, 0.05, 0.1, math.pi / 2, config)
    q, wv = np.array([0.0, -y0, 0.0]), np.zeros(2)
    for k in range(int(round(t_end_s / dt))):
        qw = np.array([v_w * k * dt, 0.0, 0.0])
        c, s = math.cos(q[2]), math.sin(q[2])
        d = qw - q
        E = np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1], -q[2]])  # eq. (24)
        st.track_formation(E, v_w, 0.0, 0.3, math.pi / 2, wv)
        wv = st.v_c.copy()
        v, w = body_velocity(wv, PAPER_EXPERIMENT_ROBOT)
        q = q + dt * np.array([v * math.cos(q[2]), v * math.sin(q[2]), w])
    return float(st.E_q[1])


def test_lateral_gain_schedule_removes_the_slow_lateral_offset():
    # experiment_static: 3.5 cm beside a waypoint moving at 0.02 m/s (below regain_enter 0.4 l).
    # Constant K2 = 6: decay rate K2 v_w^2 / K3 = 0.0012 /s, the offset stays; scheduled K2:
    # slow pole of s^2 + 2 s + 0.49 at 0.29 /s.
    stuck = _lateral_offset_after(TrackingConfig(lateral_omega_min=None))
    fixed = _lateral_offset_after(TrackingConfig(lateral_omega_min=0.7))
    assert abs(stuck) > 0.033
    assert abs(fixed) < 0.005


def test_parse_observation_rejects_wrong_length():
    spec = make_spec()
    with pytest.raises(ValueError, match="follower_0"):
        parse_observation(np.zeros(spec.obs_size + 1), spec)
    ob = parse_observation(make_obs(spec, comms=False), spec)
    assert not ob.comms and np.allclose(ob.ranges, R_D)


# --------------------------------------------------------------------------- expert
def test_registry_has_the_classical_policies():
    names = available_policies()
    for n in ("expert", "apfm", "formation_only", "zero", "random"):
        assert n in names


def test_expert_without_obstacle_tracks_the_formation_waypoint():
    spec = make_spec()
    pol = ExpertPolicy({"follower_0": spec})
    pol.reset(0)
    a = pol.act({"follower_0": make_obs(spec, E_q=(1.0, 0.0, 0.0))})["follower_0"]
    assert_valid_action(a)
    assert a[0] > 0 and a[1] > 0  # accelerate forward toward the waypoint ahead
    d = pol.diagnostics()["follower_0"]
    assert d["mode"] == "formation" and not d["avoiding"] and d["goacm_waypoint"] is None
    assert d["intersection"] is None
    assert d["tracking_error"].shape == (3,) and d["velocity_error"].shape == (2,)
    pol.reset(0)
    a = pol.act({"follower_0": make_obs(spec, E_q=(0.5, 0.8, 0.5))})["follower_0"]
    assert a[0] > a[1]  # waypoint on the left: right wheel pushes harder


@pytest.mark.parametrize("side", [+1.0, -1.0])
def test_expert_switches_to_goacm_and_passes_on_the_cheaper_side(side):
    """Obstacle inside the shell, slightly right (left) of the heading: 3.1.1 picks A_1 (A_n),
    the waypoint is on the left (right), the robot turns that way."""
    spec = make_spec()
    pol = ExpertPolicy({"follower_0": spec})
    ranges = cast_circles([(0.45, -0.1 * side, 0.15)])
    a = pol.act({"follower_0": make_obs(spec, ranges=ranges, E_q=(2.0, 0.0, 0.0),
                                        wheel=(5.0, 5.0))})["follower_0"]
    assert_valid_action(a)
    d = pol.diagnostics()["follower_0"]
    assert d["avoiding"] and d["mode"] == "goacm_static"
    assert d["intersection"] == ("first" if side > 0 else "last")
    wp = d["goacm_waypoint"]
    assert wp.shape == (3,) and np.all(np.isfinite(wp))
    assert side * wp[1] > 0
    assert side * (a[0] - a[1]) > 0


def test_expert_block_a_case_1_and_case_2():
    spec = make_spec()
    pol = ExpertPolicy({"follower_0": spec})
    behind = cast_circles([(-0.45, 0.0, 0.15)])
    pol.act({"follower_0": make_obs(spec, ranges=behind, E_q=(2.0, 0.0, 0.0))})
    d = pol.diagnostics()["follower_0"]
    assert not d["avoiding"] and d["reason"] == "moving_away"  # Case 1: |phi_wd| > pi/2
    far = cast_circles([(1.2, 0.3, 0.15)])
    pol.reset()
    pol.act({"follower_0": make_obs(spec, ranges=far, E_q=(2.0, 0.0, 0.0))})
    assert not pol.diagnostics()["follower_0"]["avoiding"]  # outside the shell
    pol.reset()
    pol.act({"follower_0": make_obs(spec, ranges=far, E_q=(2.0, 0.0, 0.0), comms=False)})
    d = pol.diagnostics()["follower_0"]
    assert d["avoiding"] and d["reason"] == "no_comms"  # Case 2: no leader link


def test_expert_reset_clears_memory_and_is_deterministic():
    spec = make_spec()
    rng = np.random.default_rng(3)
    seq = [make_obs(spec, ranges=cast_circles([(0.5, 0.05 * k, 0.15)]),
                    E_q=rng.uniform(-1, 1, 3), wheel=rng.uniform(-5, 5, 2))
           for k in range(12)]

    def run(pol):
        return [pol.act({"follower_0": o})["follower_0"].copy() for o in seq]

    pol = ExpertPolicy({"follower_0": spec})
    first = run(pol)
    assert pol.stack.odometry.pose.any()
    pol.reset(1)
    m = pol.memory["follower_0"]
    assert not m.avoiding and m.held is None and not pol.stack.odometry.pose.any()
    assert pol.diagnostics() == {}
    second = run(pol)
    third = run(ExpertPolicy({"follower_0": spec}))
    for a, b, c in zip(first, second, third, strict=True):
        assert_valid_action(a)
        assert np.array_equal(a, b) and np.array_equal(a, c)


def test_expert_team_rule_case_3_gives_opposite_intersections():
    """Two followers start avoiding one obstacle; by their own rule both would take A_n, the
    3.1.4 rule makes the left robot take A_1 and the right one A_n. (Shells measured from the
    hull with the full margin: 0.55 m from the centre, so both robots start.)"""
    cfg = ExpertConfig(shell_margin=0.2, static_safe_factor=1.0)
    specs = {"a": make_spec("a", neighbours=("b",)), "b": make_spec("b", neighbours=("a",))}
    obstacle = (1.0, 0.3, 0.15)
    pa, pb = (0.6, 0.25, 0.0), (0.6, -0.25, 0.0)
    obs = {
        "a": make_obs(specs["a"], ranges=cast_circles([obstacle], pose=pa), E_q=(2.0, 0.0, 0.0),
                      neighbours=[(0.0, -0.5, 0.0, 1.0)]),
        "b": make_obs(specs["b"], ranges=cast_circles([obstacle], pose=pb), E_q=(2.0, 0.0, 0.0),
                      neighbours=[(0.0, 0.5, 0.0, 1.0)]),
    }
    alone = {}
    for name in ("a", "b"):
        single = ExpertPolicy({name: specs[name]}, cfg)
        single.act({name: obs[name]})
        alone[name] = single.diagnostics()[name]
        assert alone[name]["avoiding"]
    assert alone["a"]["intersection"] == alone["b"]["intersection"] == "last"
    team = ExpertPolicy(specs, cfg)
    team.act(obs)
    d = team.diagnostics()
    assert d["a"]["intersection"] == "first" and d["b"]["intersection"] == "last"
    assert d["a"]["team_case"] == 3 and d["b"]["team_case"] == 3
    assert d["a"]["goacm_waypoint"][1] > 0 > d["b"]["goacm_waypoint"][1]


def test_expert_uses_dynamic_goacm_for_a_moving_circle():
    spec = make_spec(obstacle_radius=0.2)
    pol = ExpertPolicy({"follower_0": spec})
    d = None
    for k in range(25):  # robot at rest, circle approaching from the front-left
        c = (0.75 - 0.3 * 0.02 * k, 0.2, 0.2)
        pol.act({"follower_0": make_obs(spec, ranges=cast_circles([c]), E_q=(2.0, 0.0, 0.0))})
        d = pol.diagnostics()["follower_0"]
    assert d["avoiding"] and d["mode"] == "goacm_dynamic"
    assert np.allclose(d["obstacle_velocity"], [-0.3, 0.0], atol=0.03)


def test_expert_config_rejects_bad_values():
    from formation_marl.configio import ConfigError

    with pytest.raises(ConfigError, match="cruise_speed_min"):
        ExpertConfig(cruise_speed_min=-1.0)


# --------------------------------------------------------------------------- apfm / floor
def test_apfm_repels_from_the_obstacle_and_floor_ignores_it():
    spec = make_spec()
    ranges = cast_circles([(0.45, -0.15, 0.15)])
    obs = {"follower_0": make_obs(spec, ranges=ranges, E_q=(2.0, 0.0, 0.0))}
    ap = APFMPolicy({"follower_0": spec})
    a = ap.act(obs)["follower_0"]
    assert_valid_action(a)
    d = ap.diagnostics()["follower_0"]
    assert d["avoiding"] and d["mode"] == "apfm" and d["goacm_waypoint"][1] > 0
    fo = FormationOnlyPolicy({"follower_0": spec})
    assert_valid_action(fo.act(obs)["follower_0"])
    assert fo.diagnostics()["follower_0"]["mode"] == "formation"
    ap.act({"follower_0": make_obs(spec, E_q=(2.0, 0.0, 0.0))})
    assert not ap.diagnostics()["follower_0"]["avoiding"]
