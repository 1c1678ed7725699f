"""The radio range at its boundary: a link (leader -> follower, follower -> follower) is up when
the two robots are at most ``comms.range_m`` apart (``CommsConfig``; the env docstring's
``comms`` and ``neighbours`` blocks), down just beyond it.

Robots parked on a 3-4-5 triangle are exactly 5 m apart in floating point, so the boundary
itself is tested, not only its neighbourhood."""

from __future__ import annotations

import math

import numpy as np
import pytest
import world_facts as wf

from formation_marl.configio import from_mapping
from formation_marl.envs.formation_v0 import parallel_env
from formation_marl.sim.config import ScenarioConfig

F0, F1 = "follower_0", "follower_1"


def parked(range_m: float, **kw) -> ScenarioConfig:
    """Leader parked at the origin; follower_0 5 m from it at (3, 4); follower_1 (following
    follower_0) 5 m from follower_0 at (3, 9) and 9.49 m from the leader."""
    data = dict(
        name="radio",
        leader=dict(trajectory=dict(kind="static", x0=0.0, y0=0.0)),
        followers=[dict(l=1.0, beta=0.0, initial_pose=[3.0, 4.0, 0.3]),
                   dict(l=1.0, beta=0.0, initial_pose=[3.0, 9.0, -2.0], leader=F0)],
        sensor=dict(n_rays=4), max_cycles=50, comms=dict(range_m=range_m))
    data.update(kw)
    return from_mapping(ScenarioConfig, data)


def step_at_rest(range_m: float):
    env = parallel_env(scenario=parked(range_m))
    env.reset(seed=0)  # the first message is always received: look after a step
    obs, _, _, _, infos = env.step({a: np.zeros(2, np.float32) for a in env.agents})
    for a, xy in ((F0, (3.0, 4.0)), (F1, (3.0, 9.0))):  # nothing moved them
        assert tuple(infos[a]["pose"][:2]) == xy
    assert tuple(infos[F0]["leader_pose"][:2]) == (0.0, 0.0)
    return env, obs, infos


@pytest.mark.parametrize("range_m, up", [
    (5.0, True),  # exactly at the range: at most range_m apart -> up
    (math.nextafter(5.0, math.inf), True),  # just inside
    (5.0 + 1e-9, True),
    (math.nextafter(5.0, 0.0), False),  # just outside
    (5.0 - 1e-9, False),
    (4.9, False),
])
def test_leader_link_at_the_range_boundary(range_m, up):
    env, obs, infos = step_at_rest(range_m)
    sl = env.obs_slices
    for a in (F0, F1):  # follower_1's formation leader is follower_0, also 5 m away
        assert infos[a]["comms"] is up
        assert obs[a][sl["comms"]][0] == (1.0 if up else 0.0)
        assert wf.fact(env.world, "comms", a) is up


@pytest.mark.parametrize("range_m, present", [
    (5.0, True), (math.nextafter(5.0, math.inf), True),
    (math.nextafter(5.0, 0.0), False), (4.9, False)])
def test_neighbour_presence_at_the_range_boundary(range_m, present):
    env, obs, infos = step_at_rest(range_m)
    nb = env.obs_slices["neighbours"]
    for a, other in ((F0, F1), (F1, F0)):
        block = obs[a][nb]
        assert block[3] == (1.0 if present else 0.0)
        if present:  # the other follower in this one's body frame
            th = infos[a]["pose"][2]
            dx, dy = infos[other]["pose"][:2] - infos[a]["pose"][:2]
            expect = [math.cos(th) * dx + math.sin(th) * dy,
                      -math.sin(th) * dx + math.cos(th) * dy]
            np.testing.assert_allclose(block[:2], expect, rtol=1e-6)
        else:
            np.testing.assert_array_equal(block, np.zeros(4, np.float32))


def test_link_drops_on_the_step_the_follower_crosses_the_range():
    """follower_0 drives straight away from the parked leader through the 5 m circle (about
    0.02 m a step): the link is up exactly while the distance is at most 5 m."""
    cfg = parked(5.0, followers=[dict(l=1.0, beta=0.0, initial_pose=[3.9, 0.0, 0.0])],
                 max_cycles=200)
    env = parallel_env(scenario=cfg)
    env.reset(seed=0)
    states = []
    for _ in range(120):
        _, _, _, _, infos = env.step({F0: np.ones(2, np.float32)})
        dist = math.hypot(*(infos[F0]["pose"][:2] - infos[F0]["leader_pose"][:2]))
        assert infos[F0]["comms"] is (dist <= 5.0), dist
        states.append(infos[F0]["comms"])
    assert states[0] and not states[-1]
    flips = sum(a != b for a, b in zip(states, states[1:], strict=False))
    assert flips == 1
