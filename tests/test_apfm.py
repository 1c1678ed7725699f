"""APFM baseline of Section 5.1 (ref. [19]): Khatib magnitude from the nearest point,
direction from the obstacle centre."""

import math

import numpy as np
import pytest

from formation_marl.configio import ConfigError, from_mapping
from formation_marl.core.apfm import (
    APFMParams,
    apfm_force,
    apfm_waypoint,
    apfm_waypoint_from_hits,
    force_waypoint,
    obstacle_terms,
    repulsion,
    repulsive_force,
    repulsive_magnitude,
    total_force,
)
from formation_marl.core.sensing import Intersections

P = APFMParams()


def test_defaults_and_bounds():
    assert (P.k_att, P.k_rep, P.rho_0, P.step, P.rho_min) == (1.0, 0.02, 0.7, 0.2, 1e-3)
    with pytest.raises(ConfigError, match="k_att"):
        APFMParams(k_att=0.0)
    with pytest.raises(ConfigError, match="rho_0"):
        APFMParams(rho_0=-1.0)
    with pytest.raises(ConfigError, match="step"):
        from_mapping(APFMParams, {"step": 0.0})
    with pytest.raises(ConfigError, match="rho_min"):
        APFMParams(rho_0=0.01, rho_min=0.02)
    with pytest.raises(ConfigError, match="k_rep"):
        APFMParams(k_rep=float("nan"))
    assert from_mapping(APFMParams, {"k_rep": 0.1}).k_rep == 0.1


def test_repulsive_magnitude_closed_form():
    rho = 0.35
    assert repulsive_magnitude(rho, P) == pytest.approx(0.02 * (1 / 0.35 - 1 / 0.7) / 0.35**2)
    assert repulsive_magnitude(0.7, P) == 0.0
    assert repulsive_magnitude(2.0, P) == 0.0
    # clamped at rho_min: finite at contact
    assert repulsive_magnitude(0.0, P) == repulsive_magnitude(P.rho_min, P)
    assert math.isfinite(repulsive_magnitude(0.0, P))


def test_direction_comes_from_centre_not_nearest_point():
    # nearest point straight ahead, centre ahead-left: push is away from the centre
    f = repulsive_force((0.3, 0.0), (1.0, 1.0), P)
    mag = repulsive_magnitude(0.3, P)
    np.testing.assert_allclose(f, -mag * np.array([1.0, 1.0]) / math.sqrt(2))
    # centre at the robot: falls back to nearest point -> robot, then to -x
    np.testing.assert_allclose(repulsive_force((0.3, 0.0), (0.0, 0.0), P), [-mag, 0.0])
    np.testing.assert_allclose(repulsive_force((0.0, 0.0), (0.0, 0.0), P),
                               [-repulsive_magnitude(0.0, P), 0.0])


def test_free_space_goes_to_goal():
    np.testing.assert_allclose(apfm_waypoint((0.1, 0.05), [], P),
                               [0.1, 0.05, math.atan2(0.05, 0.1)])
    wp = apfm_waypoint((3.0, 4.0), [((2.0, 0.0), (2.5, 0.0))], P)  # obstacle out of range
    np.testing.assert_allclose(wp, [0.12, 0.16, math.atan2(4.0, 3.0)])
    np.testing.assert_allclose(apfm_waypoint((0.0, 0.0), [], P), [0.0, 0.0, 0.0])


def test_force_sum_and_deflection():
    goal = np.array([2.0, 0.0])
    obs = [((0.4, -0.1), (0.8, -0.4))]
    f = apfm_force(goal, obs, P)
    expected = goal + repulsive_force(*obs[0], P)
    np.testing.assert_allclose(f, expected)
    wp = apfm_waypoint(goal, obs, P)
    assert math.hypot(*wp[:2]) == pytest.approx(P.step)
    assert wp[1] > 0  # pushed to the left, away from the centre on the right
    assert wp[2] == pytest.approx(math.atan2(f[1], f[0]))


def test_local_minimum_stays():
    # goal straight behind a symmetric obstacle with the exact balancing gain
    goal = np.array([1.0, 0.0])
    params = APFMParams(k_rep=1.0)
    rho = 0.5
    params = APFMParams(k_rep=1.0 / ((1 / rho - 1 / params.rho_0) / rho**2))
    wp = apfm_waypoint(goal, [((rho, 0.0), (1.0, 0.0))], params)
    np.testing.assert_allclose(wp, [0.0, 0.0, 0.0], atol=1e-9)


def test_from_hits_uses_nearest_point_and_centroid_or_circle():
    inter = Intersections.from_polar([0.5, 0.4, 0.45], [0.2, 0.0, -0.2])
    (nearest, centre), = obstacle_terms([inter])
    np.testing.assert_allclose(nearest, [0.4, 0.0])
    np.testing.assert_allclose(centre, inter.points.mean(axis=0))
    B = np.array([1.0, 0.3])
    ang = np.linspace(-0.05, 0.6, 15)
    r = []
    for a in ang:
        u = np.array([math.cos(a), math.sin(a)])
        b = u @ B
        r.append(b - math.sqrt(b * b - (B @ B - 0.4**2)))
    circ = Intersections.from_polar(r, ang)
    (_, c2), = obstacle_terms([circ], radius=0.4)
    np.testing.assert_allclose(c2, B, atol=1e-6)
    wp = apfm_waypoint_from_hits((2.0, 0.0), [circ], P, radius=0.4)
    assert np.all(np.isfinite(wp))


def test_bad_points():
    with pytest.raises(ValueError, match="goal_body_xy"):
        apfm_waypoint((np.nan, 0.0), [], P)
    with pytest.raises(ValueError, match="obstacle_center_body"):
        repulsive_force((0.1, 0.0), (np.inf, 0.0), P)


def test_repulsion_total_force_and_step_from_a_given_force():
    # beyond rho_0 the magnitude is 0 and the centre is never looked at (the policy does not
    # estimate it)
    np.testing.assert_array_equal(repulsion(0.0, np.array([1.0, 0.0]), None), [0.0, 0.0])
    # 0.5 along the direction centre (0.3, 0.4) -> robot: -(0.3, 0.4) / 0.5
    np.testing.assert_allclose(repulsion(0.5, np.array([0.2, 0.0]), np.array([0.3, 0.4])),
                               [-0.3, -0.4])
    # F = k_att g + the repulsions: 2 (1, 1) + (-0.5, 0) + (0, -1)
    f = total_force((1.0, 1.0), [np.array([-0.5, 0.0]), np.array([0.0, -1.0])],
                    APFMParams(k_att=2.0))
    np.testing.assert_allclose(f, [1.5, 1.0])
    # one step of min(step, |goal|) = 0.2 along the force (0, 3): straight left
    np.testing.assert_allclose(force_waypoint((3.0, 4.0), np.array([0.0, 3.0]), P),
                               [0.0, 0.2, math.pi / 2], atol=1e-15)
    # a vanishing force: the robot itself
    np.testing.assert_array_equal(force_waypoint((3.0, 4.0), np.zeros(2), P), [0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="goal_body_xy"):
        total_force((np.inf, 0.0), [], P)


def test_apfm_policy_rejects_a_bad_obstacle_radius_hint():
    import dataclasses

    from formation_marl.baselines.apfm import APFMPolicy
    from formation_marl.envs import formation_v0

    env = formation_v0.parallel_env(scenario="paper_dynamic")
    specs = {a: env.agent_spec(a) for a in env.possible_agents}
    assert all(s.obstacle_radius > 0 for s in specs.values())
    APFMPolicy(specs)
    for bad in (0.0, -0.3, math.nan):
        broken = dict(specs)
        a = env.possible_agents[0]
        broken[a] = dataclasses.replace(specs[a], obstacle_radius=bad)
        with pytest.raises(ValueError, match=f"{a}: obstacle_radius"):
            APFMPolicy(broken)
