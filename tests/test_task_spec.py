"""What ``envs/task.py`` derives from the config alone: agent specs, observation bounds, the
obstacle-radius hint and the reward weights, against the numbers of a hand-written scenario
and the tables of the ``FormationEnv`` docstring (the public contract).

Every follower gets values no other follower and no default shares, so a field read from the
wrong follower, from a default or from the wrong config section changes the answer.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from formation_marl.configio import from_mapping
from formation_marl.envs.formation_v0 import parallel_env
from formation_marl.envs.task import (
    POS_CLIP_M,
    REWARD_TERMS,
    agent_specs,
    observation_bounds,
    observation_layout,
    obstacle_radius_hint,
    reward_weights,
)
from formation_marl.sim.config import ScenarioConfig

# robot "custom": b = 0.2 m, r = 0.05 m
B, R = 0.2, 0.05
FOLLOWERS = [  # v_max, w_max, r_p, r_s, l, beta all distinct; the second is chained
    dict(l=1.5, beta=math.pi / 2, initial_pose=[-1.0, 1.0, 0.0], v_max=0.6, w_max=2.5,
         r_p=0.45, r_s=0.55),
    dict(l=1.0, beta=-math.pi / 3, initial_pose=[-2.0, -1.0, 0.0], leader="follower_0",
         v_max=0.9, w_max=1.25, r_p=0.3, r_s=0.4),
    dict(l=2.0, beta=math.pi, initial_pose=[-3.0, 0.0, 0.0], v_max=0.7, w_max=2.0,
         r_p=0.5, r_s=0.65),
]


def scenario(obstacles=(), **kw) -> ScenarioConfig:
    data = dict(
        name="spec",
        robot=dict(preset="custom", tau_max=3.5, body_radius=0.17,
                   params=dict(b=B, d=0.05, r=R, m_c=4.0, m_w=1.0, I_c=2.0, I_w=0.005,
                               I_m=0.0025)),
        leader=dict(trajectory=dict(kind="static", x0=0.0, y0=0.0)),
        followers=FOLLOWERS, obstacles=list(obstacles),
        sensor=dict(n_rays=6, max_range=2.5, fov_deg=180.0), comms=dict(range_m=7.5),
        control_dt=0.05, substeps=10,
        reward=dict(formation=0.5, collision=4.0, intrusion=1.5, effort=0.02))
    data.update(kw)
    return from_mapping(ScenarioConfig, data)


def moving_circle(radius, y):
    return dict(shape="circle", radius=radius,
                motion=dict(kind="linear", x0=8.0, y0=y, vx=-0.1, vy=0.0))


def test_agent_specs_carry_each_followers_own_values():
    cfg = scenario()
    specs = agent_specs(cfg)
    names = ["follower_0", "follower_1", "follower_2"]
    assert list(specs) == names
    half = math.pi / 2  # fov 180 deg: both ends included
    for name, fc in zip(names, FOLLOWERS, strict=True):
        s = specs[name]
        assert s.agent == name
        assert (s.v_max, s.w_max, s.r_p, s.r_s) == (fc["v_max"], fc["w_max"], fc["r_p"],
                                                    fc["r_s"])
        assert (s.l, s.beta, s.leader) == (fc["l"], fc["beta"], fc.get("leader", "leader"))
        assert (s.dt, s.tau_max, s.r_d, s.comms_range, s.body_radius) == (0.05, 3.5, 2.5, 7.5,
                                                                          0.17)
        assert (s.robot.b, s.robot.r) == (B, R)
        assert s.ray_angles == pytest.approx((-half, -0.6 * half, -0.2 * half, 0.2 * half,
                                              0.6 * half, half))
        assert all(type(a) is float for a in s.ray_angles)
        assert s.neighbours == tuple(n for n in names if n != name)
        assert s.obstacle_radius is None  # no moving circle
        # 6 rays, error 3, waypoint velocity 2, wheels 2, comms 1, 2 neighbours x 4
        assert s.obs_size == 6 + 3 + 2 + 2 + 1 + 8
        assert s.obs_slices["neighbours"] == slice(14, 22)


def test_observation_layout_of_a_single_follower_has_an_empty_neighbour_block():
    sl = observation_layout(5, 1)
    assert [(k, s.start, s.stop) for k, s in sl.items()] == [
        ("ranges", 0, 5), ("error", 5, 8), ("waypoint_velocity", 8, 10),
        ("wheel_velocity", 10, 12), ("comms", 12, 13), ("neighbours", 13, 13)]


def test_observation_bounds_follow_the_docstring_table():
    """V, W are the largest v_max / w_max over followers (0.9 of follower_1, 2.5 of
    follower_0); Wc = 2 (V + b W) / r, twice the right wheel's speed at (V, W) by eq. (2)."""
    lo, hi = observation_bounds(list(agent_specs(scenario()).values()))
    assert lo.dtype == hi.dtype == np.float32
    V, W = 0.9, 2.5
    wheel = (V + B * W) / R  # eq. (2): right wheel at v = V, w = W
    P, pi = POS_CLIP_M, math.pi
    assert P == 10.0
    want_hi = [1.0] * 6 + [P, P, pi] + [2 * V, 2 * W] + [2 * wheel] * 2 + [1.0] \
        + [P, P, pi, 1.0] * 2
    want_lo = [0.0] * 6 + [-P, -P, -pi] + [-2 * V, -2 * W] + [-2 * wheel] * 2 + [0.0] \
        + [-P, -P, -pi, 0.0] * 2
    np.testing.assert_allclose(hi, np.float32(want_hi), rtol=1e-7)
    np.testing.assert_allclose(lo, np.float32(want_lo), rtol=1e-7)
    env = parallel_env(scenario=scenario())
    space = env.observation_space("follower_2")
    np.testing.assert_array_equal(space.low, lo)
    np.testing.assert_array_equal(space.high, hi)
    env.close()


def test_obstacle_radius_hint_is_the_largest_moving_circle():
    static_big = dict(shape="circle", position=[5.0, 5.0], radius=1.0)
    moving_box = dict(shape="box", size=[2.0, 2.0],
                      motion=dict(kind="linear", x0=9.0, y0=-6.0, vx=0.0, vy=0.1))
    obstacles = [static_big, moving_circle(0.3, 4.0), moving_box, moving_circle(0.45, -4.0),
                 moving_circle(0.2, 7.0)]
    cfg = scenario(obstacles)
    assert obstacle_radius_hint(cfg) == 0.45
    assert {s.obstacle_radius for s in agent_specs(cfg).values()} == {0.45}
    # a moving box or a static circle alone gives no hint
    assert obstacle_radius_hint(scenario([static_big, moving_box])) is None


def test_reward_weights_are_the_scenarios_in_term_order():
    w = reward_weights(scenario())
    assert list(w) == list(REWARD_TERMS) == ["formation", "collision", "intrusion", "effort"]
    assert w == {"formation": 0.5, "collision": 4.0, "intrusion": 1.5, "effort": 0.02}
    assert all(type(v) is float for v in w.values())
