"""Every block of every follower's observation, every step of an episode, against closed
forms computed here from the World's public state (poses, body velocities, time) and the
scenario config: eq. (8) waypoint, eq. (24) body-frame error, eqs. (21)-(23) waypoint inputs,
eq. (2) wheel speeds, ranges by closed-form ray casting (tests/test_world_geometry.py), the
comms flag and the neighbour block. A chained follower (leader = another follower) and a moving
obstacle are included; the true waypoint and formation errors in the infos are checked too.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import world_facts as wf
from test_world_geometry import mixed_world, reference_scan

from formation_marl.envs.formation_v0 import parallel_env

FOLLOWERS = (
    {"l": 0.8, "beta": -0.9, "initial_pose": [1.0, 0.4, 0.3]},
    {"l": 0.7, "beta": 1.1, "initial_pose": [0.2, 1.4, -2.0], "leader": "follower_0"},
    {"l": 0.9, "beta": 2.5, "initial_pose": [3.1, 0.6, 2.8]},
)


def wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


def body(dx: float, dy: float, th: float) -> tuple[float, float]:
    return math.cos(th) * dx + math.sin(th) * dy, -math.sin(th) * dx + math.cos(th) * dy


@pytest.fixture  # per test, not per module: mutation testing (scripts/mutation.py)
def episode():  # maps tests to the code they run, and a cached episode runs none
    cfg = mixed_world(walls=True, followers=FOLLOWERS).with_overrides(
        **{"comms.range_m": 2.2, "sensor.n_rays": 24, "max_cycles": 40})
    env = parallel_env(scenario=cfg)
    obs, infos = env.reset(seed=3)
    rng = np.random.default_rng(9)
    steps = [(obs, infos, _state(env))]
    while env.agents:
        obs, _, _, _, infos = env.step({a: rng.uniform(-0.6, 1.0, 2).astype(np.float32)
                                        for a in env.agents})
        steps.append((obs, infos, _state(env)))
    return env, steps


def _state(env):
    w = env.world
    return {"t": w.t, "pose": {n: wf.pose(w, n) for n in w.names},
            "vel": {n: wf.velocity(w, n) for n in w.names},
            "scan": {n: reference_scan(w, n)[0] for n in env.possible_agents}}


def test_observation_blocks_equal_the_closed_forms(episode):
    env, steps = episode
    sl = env.obs_slices
    robot = env.agent_spec(env.possible_agents[0]).robot
    n_down = 0
    for k, (obs, infos, st) in enumerate(steps):
        for a in env.possible_agents:
            spec = env.agent_spec(a)
            o = obs[a].astype(float)
            x, y, th = st["pose"][a]
            xl, yl, thl = st["pose"][spec.leader]
            v_l, w_l = st["vel"][spec.leader]
            # eq. (8) waypoint and the formation errors of the infos
            wp = (xl - spec.l * math.cos(spec.beta + thl), yl - spec.l * math.sin(spec.beta + thl),
                  wrap(thl))
            np.testing.assert_allclose(infos[a]["waypoint"], wp, atol=1e-9)
            assert infos[a]["distance_error"] == pytest.approx(
                math.hypot(xl - x, yl - y) - spec.l, abs=1e-9)
            assert wrap(infos[a]["bearing_error"] - (wrap(math.atan2(yl - y, xl - x) - thl)
                                                     - spec.beta)) == pytest.approx(0, abs=1e-9)
            up = math.hypot(xl - x, yl - y) <= spec.comms_range or k == 0
            assert o[sl["comms"]][0] == (1.0 if up else 0.0)
            n_down += not up
            if up:  # eq. (24) and eqs. (21)-(23) from the current leader message
                ex, ey = body(wp[0] - x, wp[1] - y, th)
                np.testing.assert_allclose(o[sl["error"]], np.clip(
                    [ex, ey, wrap(wp[2] - th)], -10, 10), atol=2e-5)
                np.testing.assert_allclose(o[sl["waypoint_velocity"]],
                                           [v_l + spec.l * math.sin(spec.beta) * w_l, w_l],
                                           atol=2e-5)
            # eq. (2): wheel speeds of the follower's own (v, w)
            v, w = st["vel"][a]
            np.testing.assert_allclose(o[sl["wheel_velocity"]],
                                       [(v + robot.b * w) / robot.r, (v - robot.b * w) / robot.r],
                                       rtol=1e-5, atol=1e-5)
            np.testing.assert_allclose(o[sl["ranges"]], st["scan"][a] / spec.r_d, atol=1e-6)
            for other in spec.neighbours:
                xo, yo, tho = st["pose"][other]
                block = o[spec.neighbour_slice(other)]
                if math.hypot(xo - x, yo - y) <= spec.comms_range:
                    np.testing.assert_allclose(block, [*body(xo - x, yo - y, th),
                                                       wrap(tho - th), 1.0], atol=2e-5)
                else:
                    np.testing.assert_array_equal(block, np.zeros(4))
    assert n_down > 0  # some link really went down (held message, not checked here)


def test_the_episode_exercises_every_block(episode):
    env, steps = episode
    sl = env.obs_slices
    allobs = np.array([o[a] for o, _, _ in steps for a in env.possible_agents])
    assert (allobs[:, sl["ranges"]] < 1.0).mean() > 0.1  # obstacles, walls and robots seen
    present = allobs[:, sl["neighbours"]][:, 3::4]
    assert present.min() == 0.0 and present.max() == 1.0
    assert np.abs(allobs[:, sl["wheel_velocity"]]).max() > 1.0
