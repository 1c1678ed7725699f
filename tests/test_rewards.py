"""The rewards PPO learns from, in steps that really intrude into the shell and really collide.

Every expected value here comes from the geometry of a hand-built world (obstacle centre and
radius, box faces, wall lines, the follower's pose, ``r_p``), never from the env's reward code
nor from ``min_clearance``: the shell of radius ``r_p`` is centred on M, the axle midpoint, so an
obstacle whose surface is ``d`` metres from M intrudes ``max(0, r_p - d)`` metres (docstring of
:class:`~formation_marl.envs.formation_env.FormationEnv`). Non-default weights, ``r_p`` and
``body_radius`` keep the terms apart (a swapped weight or a forgotten hull radius changes the
numbers).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import world_facts as wf

from formation_marl.configio import from_mapping
from formation_marl.envs.formation_v0 import parallel_env
from formation_marl.sim.config import ScenarioConfig

F0, F1 = "follower_0", "follower_1"
BODY_R = 0.15  # hull radius (m): not the 0.2 default
R_P = 0.5  # protected shell (m): not the 0.35 default
WEIGHTS = dict(formation=0.3, collision=7.0, intrusion=2.5, effort=0.011)
OBSTACLE = (1.2, 0.0, 0.25)  # circle (x, y, radius) straight ahead of follower_0
LEADER = (4.0, 0.0)  # a parked leader (heading 0)
L, BETA = 1.0, math.pi / 2  # desired formation: l, beta


def world(**kw) -> ScenarioConfig:
    """follower_0 at the origin facing +x, a circle ahead, the leader parked behind it."""
    cx, cy, rad = OBSTACLE
    data = dict(
        name="shell",
        robot=dict(body_radius=BODY_R),
        leader=dict(trajectory=dict(kind="static", x0=LEADER[0], y0=LEADER[1])),
        followers=[dict(l=L, beta=BETA, initial_pose=[0.0, 0.0, 0.0], r_p=R_P, r_s=R_P)],
        obstacles=[dict(shape="circle", position=[cx, cy], radius=rad)],
        sensor=dict(n_rays=8), max_cycles=400, reward=WEIGHTS)
    data.update(kw)
    return from_mapping(ScenarioConfig, data)


def shell_term(d_m: float) -> float:
    """Intrusion term of a surface ``d_m`` metres from M: the depth inside the shell / r_p."""
    return -max(0.0, R_P - d_m) / R_P


def formation_term(pose) -> float:
    """Closed form for the parked leader at (X, 0), heading 0, beta = +pi/2 and a follower on
    the x axis behind it: the leader is seen at bearing 0 (e_b = -pi/2), at distance X - x."""
    x, y = pose[0], pose[1]
    assert abs(y) < 1e-9 and x < LEADER[0]  # the closed form's premise
    return -(abs(LEADER[0] - x - L) + L * math.pi / 2)


def effort_term(action) -> float:
    a = np.clip(np.asarray(action, dtype=float), -1.0, 1.0)  # tau = a tau_max
    return -(a[0] ** 2 + a[1] ** 2) / 2.0


def circle_gap(pose, circle=OBSTACLE) -> float:
    """Distance (m) from M to the circle's surface."""
    cx, cy, rad = circle
    return math.hypot(pose[0] - cx, pose[1] - cy) - rad


def drive_in_and_back(env, forward=(0.8, 0.8), back=(-0.6, -0.6), n_in=70, n_out=40):
    """Drive follower_0 into the obstacle, push against it, then reverse out.

    Returns one row per step: (action, reward, infos[F0], pose before the step)."""
    _, infos = env.reset(seed=0)
    rows = []
    for k in range(n_in + n_out):
        before = infos[F0]["pose"]
        a = np.array(forward if k < n_in else back, dtype=np.float32)
        _, rewards, _, _, infos = env.step({F0: a})
        rows.append((a, rewards[F0], infos[F0], before))
    return rows


SLOP = 0.005  # pymunk's collision slop (m): within it the contact is pymunk's call


def contact(gap_before: float, gap_after: float) -> bool | None:
    """Did a hull moving in a straight line from ``gap_before`` to ``gap_after`` (m, hull to
    surface) touch during the step? ``None`` when it is too close to call."""
    if gap_before < -1e-6 or gap_after < -1e-6:
        return True
    if gap_before > SLOP and gap_after > SLOP:
        return False
    return None


@pytest.fixture  # per test, not per module: mutation testing (scripts/mutation.py)
def episode():  # maps tests to the code they run, and a cached episode runs none
    env = parallel_env(scenario=world())
    return env, drive_in_and_back(env)


def expected_collision(info, before, gap=circle_gap) -> bool | None:
    return contact(gap(before) - BODY_R, gap(info["pose"]) - BODY_R)


def test_the_episode_really_enters_the_shell_and_touches(episode):
    env, rows = episode
    gaps = [circle_gap(info["pose"]) for _, _, info, _ in rows]
    assert gaps[0] > R_P  # starts outside the shell
    assert min(gaps) < BODY_R - 1e-3  # hull overlaps the obstacle: a real contact
    assert sum(g < BODY_R for g in gaps) >= 20  # pushed against it for many steps
    assert gaps[-1] > R_P  # and backed out of the shell again
    # the pose the geometry reads is the World's, and it stays on the x axis (the closed
    # forms' premise)
    np.testing.assert_array_equal(rows[-1][2]["pose"], wf.pose(env.world, F0))
    assert all(abs(info["pose"][1]) < 1e-9 for _, _, info, _ in rows)


def test_reward_terms_equal_the_geometry_every_step(episode):
    env, rows = episode
    n_shell = n_hit = n_free = 0
    for a, _, info, before in rows:
        d = circle_gap(info["pose"])
        terms = info["reward_terms"]
        assert terms["intrusion"] == pytest.approx(shell_term(d), abs=1e-9)
        assert terms["formation"] == pytest.approx(formation_term(info["pose"]), abs=1e-9)
        assert terms["effort"] == pytest.approx(effort_term(a), rel=1e-6)
        # the hull is a circle of BODY_R on M: overlapping the obstacle means touching it
        touched = expected_collision(info, before)
        if touched is not None:
            assert info["collision"] is touched
            assert terms["collision"] == (-1.0 if touched else 0.0)
            n_hit += touched
            n_free += not touched
        n_shell += d < R_P
    assert n_shell >= 30 and n_hit >= 20 and n_free >= 40


def test_intrusion_grows_as_the_follower_closes_in_and_is_zero_outside(episode):
    _, rows = episode
    approach = [(circle_gap(i["pose"]), i["reward_terms"]["intrusion"]) for _, _, i, _ in
                rows[:35]]
    inside = [(d, t) for d, t in approach if d < R_P]
    outside = [(d, t) for d, t in approach if d >= R_P]
    assert len(inside) >= 5 and len(outside) >= 5
    assert all(t == 0.0 for _, t in outside)
    # strictly more negative the deeper it goes (sign and slope of the term)
    depths = [t for _, t in inside]
    assert all(b < a < 0.0 for a, b in zip(depths, depths[1:], strict=False))


def test_collision_is_a_per_step_flag_not_the_running_count(episode):
    _, rows = episode
    last = rows[-1][2]
    assert last["collisions"] >= 1  # it did collide earlier ...
    assert last["collision"] is False and last["reward_terms"]["collision"] == 0.0  # ... not now


def test_reward_is_the_weighted_sum_of_the_geometric_terms(episode):
    env, rows = episode
    assert dict(env.reward_weights) == WEIGHTS
    w = WEIGHTS
    n = 0
    for a, reward, info, before in rows:
        touched = expected_collision(info, before)
        if touched is None:
            continue
        expect = (w["formation"] * formation_term(info["pose"])
                  + w["collision"] * (-1.0 if touched else 0.0)
                  + w["intrusion"] * shell_term(circle_gap(info["pose"]))
                  + w["effort"] * effort_term(a))
        assert reward == pytest.approx(expect, abs=1e-6)
        n += 1
    assert n >= len(rows) - 4


@pytest.mark.parametrize("term", ["formation", "collision", "intrusion", "effort"])
def test_each_weight_enters_the_sum_on_its_own(term):
    """Only one weight non-zero (and not 1): the reward is that weight times that term."""
    weights = dict.fromkeys(WEIGHTS, 0.0)
    weights[term] = 1.7
    env = parallel_env(scenario=world(reward=weights))
    rows = drive_in_and_back(env, n_in=45, n_out=0)
    seen = 0.0
    for a, reward, info, before in rows:
        touched = expected_collision(info, before)
        if term == "collision" and touched is None:
            continue
        expect = {"formation": formation_term(info["pose"]),
                  "intrusion": shell_term(circle_gap(info["pose"])),
                  "effort": effort_term(a), "collision": -1.0 if touched else 0.0}[term]
        assert reward == pytest.approx(1.7 * expect, abs=1e-6)
        seen += abs(expect)
    assert seen > 1.0  # the term really was non-zero in this episode


def test_box_face_and_arena_wall_intrude_by_their_distance_from_m():
    """A box face straight ahead, then (driving the other way) an arena wall."""
    face_x, wall_x = 1.0, -0.6
    cfg = world(obstacles=[dict(shape="box", position=[face_x + 0.2, 0.0], size=[0.4, 2.0])],
                arena=dict(bounds=[wall_x, 5.0, -3.0, 3.0], walls=True))
    env = parallel_env(scenario=cfg)
    rows = drive_in_and_back(env, forward=(0.9, 0.9), back=(-0.9, -0.9), n_in=50, n_out=80)

    def gap(pose):  # the face ahead or the wall behind (y = 0: far from the other walls
        return min(face_x - pose[0], pose[0] - wall_x)  # and from the box corners)

    n_face = n_wall = n_hit = 0
    for _, _, info, before in rows:
        x = info["pose"][0]
        assert info["reward_terms"]["intrusion"] == pytest.approx(shell_term(gap(info["pose"])),
                                                                  abs=1e-9)
        touched = expected_collision(info, before, gap)
        if touched is not None:
            assert info["reward_terms"]["collision"] == (-1.0 if touched else 0.0)
            n_hit += touched
        n_face += face_x - x < BODY_R
        n_wall += x - wall_x < BODY_R
    assert n_face >= 10 and n_wall >= 10 and n_hit >= 20  # both really touched
    assert wf.contacts(env.world, F0)["obstacle"] >= 1
    assert wf.contacts(env.world, F0)["wall"] >= 1


def test_moving_obstacle_intrudes_by_its_current_position():
    """A circle on a straight line (eqs. (43)-(44)) runs into a follower at rest: the shell
    term follows the circle's scripted centre at the time of the observation."""
    cx0, vx, rad = 1.2, -0.5, 0.2
    cfg = world(obstacles=[dict(shape="circle", radius=rad,
                                motion=dict(kind="linear", x0=cx0, y0=0.0, vx=vx, vy=0.0))])
    env = parallel_env(scenario=cfg)
    env.reset(seed=0)
    n_in = n_hit = 0
    for _ in range(120):
        _, _, _, _, infos = env.step({F0: np.zeros(2, np.float32)})
        info = infos[F0]
        d = circle_gap(info["pose"], (cx0 + vx * info["time"], 0.0, rad))
        assert info["reward_terms"]["intrusion"] == pytest.approx(shell_term(d), abs=1e-6)
        if d < BODY_R - 1e-3:
            assert info["reward_terms"]["collision"] == -1.0
            n_hit += 1
        elif d > BODY_R + 0.05:  # the circle moves 0.01 m a step
            assert info["reward_terms"]["collision"] == 0.0
        n_in += d < R_P
    assert n_in >= 20 and n_hit >= 5


def test_touching_another_robot_is_a_collision_but_not_an_intrusion():
    """Two followers driven into each other, no obstacle nor wall: both collide; robots are
    not obstacles, so no shell term; the leader counts as a robot too."""
    cfg = world(followers=[
        dict(l=L, beta=BETA, initial_pose=[0.0, 0.0, 0.0], r_p=R_P, r_s=R_P),
        dict(l=L, beta=BETA, initial_pose=[1.0, 0.0, math.pi], r_p=R_P, r_s=R_P)],
        obstacles=[])
    env = parallel_env(scenario=cfg)
    _, infos = env.reset(seed=0)
    hit = {F0: 0, F1: 0}

    def gap(infos):
        return abs(infos[F1]["pose"][0] - infos[F0]["pose"][0]) - 2 * BODY_R

    for _ in range(40):
        before = gap(infos)
        _, _, _, _, infos = env.step({F0: np.ones(2, np.float32), F1: np.ones(2, np.float32)})
        touched = contact(before, gap(infos))
        for a in (F0, F1):
            assert infos[a]["reward_terms"]["intrusion"] == 0.0
            if touched is not None:
                assert infos[a]["collision"] is touched
                assert infos[a]["reward_terms"]["collision"] == (-1.0 if touched else 0.0)
                hit[a] += touched
    assert hit[F0] >= 10 and hit[F1] >= 10
    assert wf.contacts(env.world, F0)["robot"] >= 1
    # the leader is a robot: follower_0 driven into the parked leader collides with it
    env = parallel_env(scenario=world(obstacles=[]))
    env.reset(seed=0)
    for _ in range(250):
        _, _, _, _, infos = env.step({F0: np.ones(2, np.float32)})
        if infos[F0]["collision"]:
            break
    gap_leader = LEADER[0] - infos[F0]["pose"][0] - 2 * BODY_R
    assert infos[F0]["collision"] is True and gap_leader < SLOP
    assert infos[F0]["reward_terms"]["collision"] == -1.0
    assert infos[F0]["reward_terms"]["intrusion"] == 0.0
