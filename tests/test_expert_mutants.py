"""Edges of the expert's perception and decision code (``baselines/expert.py``) that mutation
testing found untested (docs/testing.md, ``expert`` target).

Every scene is built by hand (world poses, circles, exact ray casting through ``expert_obs``)
and every expected value comes from that geometry or from a numerical integration, never from
the expert's own formulas: the team rule's "same obstacle" test with a neighbour that is
displaced AND rotated, the tolerance as the distance between the two robots' closest sensed
points, the encounter memory's side, the formation waypoint ahead on an arc, the safety
layer's hold-back timer after a reset.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from expert_obs import DT, RAY_ANGLES, cast, make_obs, make_spec, to_body, wheel_speeds

from formation_marl.baselines.expert import (
    PAPER_PURE,
    ExpertConfig,
    ExpertPolicy,
    _future_waypoint,
    _way_gap2,
)

AHEAD = (2.0, 0.0, 0.0)
#: shells measured from the hull with the full margin (0.55 m from the centre): robots a few
#: decimetres from an obstacle all start GOACM (the scene of the 3.1.4 test in test_expert.py)
TEAM = dict(shell_margin=0.2, static_safe_factor=1.0)


def wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def world_hits(circles, pose):
    """World coordinates of the sensed points of a robot at ``pose`` (our own ray cast)."""
    r = cast(circles, pose=pose)
    keep = r < 1.5
    ang = np.asarray(RAY_ANGLES)[keep] + pose[2]
    return np.stack([pose[0] + r[keep] * np.cos(ang), pose[1] + r[keep] * np.sin(ang)], -1)


def team_obs(specs, poses, circles, E_q=None, present=True, ranges=None):
    """Observations of followers at world ``poses`` seeing world ``circles``; each neighbour
    row is the other's pose in the robot's body frame (``present = 0``: four zeros, as the env
    writes a neighbour out of range). ``ranges``: optional per-agent override."""
    out = {}
    for a, spec in specs.items():
        rows = []
        for n in spec.neighbours:
            if present:
                d = to_body((poses[n][0] - poses[a][0], poses[n][1] - poses[a][1]), poses[a][2])
                rows.append((d[0], d[1], wrap(poses[n][2] - poses[a][2]), 1.0))
            else:
                rows.append((0.0, 0.0, 0.0, 0.0))
        r = (ranges or {}).get(a)
        r = cast(circles, pose=poses[a]) if r is None else r
        out[a] = make_obs(spec, ranges=r, E_q=(E_q or {}).get(a, AHEAD), neighbours=rows)
    return out


def pair_specs(neighbours=True):
    return {"a": make_spec("a", neighbours=("b",) if neighbours else ()),
            "b": make_spec("b", neighbours=("a",) if neighbours else ())}


def decide(specs, obs, **cfg):
    """One period of one expert for all of ``specs``: the diagnostics per agent."""
    pol = ExpertPolicy(specs, ExpertConfig(**{**TEAM, **cfg}))
    pol.act(obs)
    return pol.diagnostics()


def alone(specs, obs, **cfg):
    """Each follower planned by an expert of its own (no team rule)."""
    out = {}
    for a in specs:
        out[a] = decide({a: make_spec(a)}, {a: obs[a][: make_spec(a).obs_size]}, **cfg)[a]
    return out


# --------------------------------------------------------------------------- 3.1.4 team rule
#: a at the origin heading east; b 1.2 m ahead-left of it, heading -2.75 rad (back toward
#: a, so its body frame is rotated and displaced in x and y, and the direction from the two
#: robots to the obstacle is not b's heading); the circle between them, in both shells
ROTATED = {"a": (0.0, 0.0, 0.0), "b": (0.95, 0.75, -2.75)}
SHARED = (0.55, 0.3, 0.15)
E_ROTATED = {"a": (1.6, 0.9, 0.5), "b": (1.48, 0.23, 0.15)}


def test_team_rule_recognises_a_displaced_rotated_neighbour_seeing_the_same_circle():
    """Both followers start GOACM on one circle; the neighbour row puts the other's hits in
    the robot's frame only through the full 2-D transform (translation in x and y, rotation by
    the heading difference). Case 3 then gives them opposite intersections: the one on the
    left of the line from their midpoint to the obstacle takes A_1 (our own cross product),
    the other A_n."""
    specs = pair_specs()
    obs = team_obs(specs, ROTATED, [SHARED], E_q=E_ROTATED)
    solo = alone(specs, obs)
    assert solo["a"]["avoiding"] and solo["b"]["avoiding"]
    d = decide(specs, obs)
    assert d["a"]["team_case"] == 3 and d["b"]["team_case"] == 3
    mid = 0.5 * (np.array(ROTATED["a"][:2]) + np.array(ROTATED["b"][:2]))
    u = np.array(SHARED[:2]) - mid
    rel = np.array(ROTATED["a"][:2]) - np.array(ROTATED["b"][:2])
    a_left = u[0] * rel[1] - u[1] * rel[0] > 0
    assert d["a"]["intersection"] == ("first" if a_left else "last")
    assert d["b"]["intersection"] == ("last" if a_left else "first")


def test_same_obstacle_tolerance_is_the_distance_between_the_closest_sensed_points():
    """``same_obstacle_tol`` (m): the two robots avoid the same obstacle when some sensed
    point of one comes within the tolerance of one of the other (both put in one frame). The
    closest pair is computed here from our own ray cast in the world frame; 10 % above it the
    team rule applies, 10 % below it does not."""
    specs = pair_specs()
    obs = team_obs(specs, ROTATED, [SHARED], E_q=E_ROTATED)
    pa, pb = world_hits([SHARED], ROTATED["a"]), world_hits([SHARED], ROTATED["b"])
    closest = float(np.min(np.hypot(pa[:, None, 0] - pb[None, :, 0],
                                    pa[:, None, 1] - pb[None, :, 1])))
    assert 0.05 < closest < 0.3
    assert decide(specs, obs, same_obstacle_tol=1.1 * closest)["a"]["team_case"] == 3
    d = decide(specs, obs, same_obstacle_tol=0.9 * closest)
    assert d["a"]["team_case"] == 1 and d["b"]["team_case"] == 1


@pytest.mark.parametrize("b_pose, b_circle", [
    ((1.6, 0.45, 0.0), (2.05, 0.35, 0.15)),     # the other obstacle far ahead in x
    ((0.1, 1.6, 0.3), (0.6, 1.75, 0.15)),       # ... far to the left in y
])
def test_followers_avoiding_different_obstacles_keep_their_own_choices(b_pose, b_circle):
    """Two followers in radio contact, each in the shell of its own circle, the circles
    > 1 m apart: not the same obstacle, so each keeps its own 3.1.1 choice (team case 1),
    exactly as an expert planning it alone."""
    specs = pair_specs()
    poses = {"a": (0.0, 0.0, 0.0), "b": b_pose}
    ranges = {"a": cast([(0.45, -0.1, 0.15)], pose=poses["a"]),
              "b": cast([b_circle], pose=poses["b"])}
    obs = team_obs(specs, poses, [], ranges=ranges)
    solo = alone(specs, obs)
    d = decide(specs, obs)
    for a in ("a", "b"):
        assert solo[a]["avoiding"] and d[a]["avoiding"]
        assert d[a]["team_case"] == 1 and d[a]["intersection"] == solo[a]["intersection"]


def test_team_rule_needs_the_neighbour_in_radio_range_and_listed():
    """The shared-circle scene with the neighbour rows marked absent (``present = 0``, zeros)
    or with followers that do not list each other as neighbours: no team rule, each keeps its
    own choice."""
    for specs, present in ((pair_specs(), False), (pair_specs(neighbours=False), True)):
        obs = team_obs(specs, ROTATED, [SHARED], E_q=E_ROTATED, present=present)
        solo = alone(specs, obs)
        d = decide(specs, obs)
        for a in ("a", "b"):
            assert d[a]["avoiding"] and d[a]["team_case"] == 1
            assert d[a]["intersection"] == solo[a]["intersection"]


def test_a_neighbour_avoiding_with_nothing_in_view_is_not_the_same_obstacle():
    """Period 1: only b is in the shell of the circle and starts GOACM. Period 2: b's scan is
    empty (it still avoids: its held waypoint), a now starts on the circle: b has no sensed
    points to compare, so a takes its own choice (case 1)."""
    specs = pair_specs()
    pol = ExpertPolicy(specs, ExpertConfig(**TEAM))
    far = {"a": (-0.9, 0.0, 0.0), "b": ROTATED["b"]}
    pol.act(team_obs(specs, far, [SHARED], E_q=E_ROTATED))
    d = pol.diagnostics()
    assert d["b"]["avoiding"] and not d["a"]["avoiding"]
    obs = team_obs(specs, ROTATED, [SHARED], E_q=E_ROTATED,
                   ranges={"b": np.full(len(RAY_ANGLES), 1.5)})
    pol.act(obs)
    d = pol.diagnostics()
    own = alone({"a": specs["a"]}, {"a": obs["a"]})["a"]
    assert d["a"]["avoiding"] and d["a"]["team_case"] == 1
    assert d["a"]["intersection"] == own["intersection"]


def test_team_rule_case_2_next_to_a_team_mate_already_avoiding():
    """Period 1: only b is in the shell of the shared circle and starts GOACM. Period 2: a
    reaches the shell too while b still avoids it: case 2 (b already runs GOACM), a takes the
    intersection on its side of b (left of the line from their midpoint to the obstacle:
    A_1), without forcing b."""
    specs = pair_specs()
    pol = ExpertPolicy(specs, ExpertConfig(**TEAM))
    far = {"a": (-0.9, 0.0, 0.0), "b": ROTATED["b"]}
    pol.act(team_obs(specs, far, [SHARED], E_q=E_ROTATED))
    b_side = pol.diagnostics()["b"]["intersection"]
    assert b_side is not None and not pol.diagnostics()["a"]["avoiding"]
    pol.act(team_obs(specs, ROTATED, [SHARED], E_q=E_ROTATED))
    d = pol.diagnostics()
    mid = 0.5 * (np.array(ROTATED["a"][:2]) + np.array(ROTATED["b"][:2]))
    u = np.array(SHARED[:2]) - mid
    rel = np.array(ROTATED["a"][:2]) - np.array(ROTATED["b"][:2])
    a_left = u[0] * rel[1] - u[1] * rel[0] > 0
    assert d["a"]["team_case"] == 2 and d["a"]["intersection"] == ("first" if a_left else "last")
    assert d["b"]["intersection"] == b_side


def test_leader_mask_follows_the_waypoint_heading():
    """The leader-masking scene of test_expert_switches with a formation waypoint heading of
    -0.6 rad: eq. (8) puts the leader at ``P_w + l (cos, sin)(beta + theta_E)``; placed there
    it is masked, so the plan is the one of the obstacle alone."""
    spec = make_spec()
    leader, th = (0.75, 0.45), -0.6
    a = spec.beta + th
    E_q = (leader[0] - spec.l * math.cos(a), leader[1] - spec.l * math.sin(a), th)
    obstacle = (0.45, -0.12, 0.12)
    with_leader = make_obs(spec, ranges=cast([obstacle, (*leader, 0.2)]), E_q=E_q,
                           wheel=(5.0, 5.0))
    alone_obs = make_obs(spec, ranges=cast([obstacle]), E_q=E_q, wheel=(5.0, 5.0))
    ref = decide({"follower_0": spec}, {"follower_0": alone_obs}, shell_margin=None,
                 static_safe_factor=0.75)["follower_0"]
    masked = decide({"follower_0": spec}, {"follower_0": with_leader}, shell_margin=None,
                    static_safe_factor=0.75)["follower_0"]
    unmasked = decide({"follower_0": spec}, {"follower_0": with_leader}, shell_margin=None,
                      static_safe_factor=0.75, ignore_leader=False)["follower_0"]
    assert ref["avoiding"] and masked["avoiding"]
    np.testing.assert_allclose(masked["goacm_waypoint"], ref["goacm_waypoint"], atol=1e-9)
    assert np.hypot(*(unmasked["goacm_waypoint"][:2] - ref["goacm_waypoint"][:2])) > 0.05


# --------------------------------------------------------------------------- encounter memory
def test_encounter_memory_keeps_the_side_of_an_obstacle_released_moments_ago():
    """A circle slightly right of the way (3.1.1: A_1, pass left) is avoided, drops out of
    view for one period (release), and reappears at the same place slightly LEFT of the way
    (3.1.1 alone: A_n). Within ``encounter_memory_s`` it is the same encounter and the robot
    keeps passing on the left; with the memory off it switches sides."""
    spec = make_spec()
    seq = [make_obs(spec, ranges=cast([(0.45, -0.1, 0.15)]), E_q=AHEAD),
           make_obs(spec, E_q=AHEAD),
           make_obs(spec, ranges=cast([(0.45, 0.1, 0.15)]), E_q=AHEAD)]

    def sides(cfg):
        pol = ExpertPolicy({"follower_0": spec}, cfg)
        out = []
        for o in seq:
            pol.act({"follower_0": o})
            out.append(pol.diagnostics()["follower_0"]["intersection"])
        return out

    assert sides(ExpertConfig()) == ["first", None, "first"]
    assert sides(ExpertConfig(encounter_memory_s=0.0)) == ["first", None, "last"]


def _sides(cfg, seq):
    pol = ExpertPolicy({"follower_0": make_spec()}, cfg)
    out = []
    for o in seq:
        pol.act({"follower_0": o})
        d = pol.diagnostics()["follower_0"]
        out.append(d["intersection"] if d["avoiding"] else d["reason"])
    return out


def test_a_static_obstacle_keeps_its_side_for_the_whole_manoeuvre():
    """The circle right of the way (A_1), then, while the robot still avoids it, seen left of
    the way (3.1.1 alone would now take A_n): the side chosen first is kept."""
    spec = make_spec()
    right = make_obs(spec, ranges=cast([(0.45, -0.1, 0.15)]), E_q=AHEAD)
    left = make_obs(spec, ranges=cast([(0.45, 0.1, 0.15)]), E_q=AHEAD)
    assert _sides(ExpertConfig(), [left]) == ["last"]
    assert _sides(ExpertConfig(), [right, left, left]) == ["first"] * 3


@pytest.mark.parametrize("hidden, kept", [(12, True), (20, False)])
def test_encounter_memory_lasts_encounter_memory_s(hidden, kept):
    """The scene above with the circle out of view for ``hidden`` periods: 0.24 s after the
    release it is still the same encounter (``encounter_memory_s = 0.3``), 0.4 s after it
    a new one (3.1.1 alone: A_n)."""
    spec = make_spec()
    seq = ([make_obs(spec, ranges=cast([(0.45, -0.1, 0.15)]), E_q=AHEAD)]
           + [make_obs(spec, E_q=AHEAD)] * hidden
           + [make_obs(spec, ranges=cast([(0.45, 0.1, 0.15)]), E_q=AHEAD)])
    last = _sides(ExpertConfig(encounter_memory_s=0.3), seq)[-1]
    assert last == ("first" if kept else "last")


def test_a_recent_encounter_restarts_only_while_the_obstacle_is_in_the_way():
    """Released moments ago, the circle reappears next to a formation waypoint that now lies
    0.25-0.4 m beyond it (not in the way: a waypoint on or next to the obstacle cannot be
    reached around it anyway): the same encounter does not restart (``moving_away``), while
    a robot without the memory starts GOACM as usual."""
    spec = make_spec()
    near_wp = (0.7, 0.0, 0.0)
    seq = [make_obs(spec, ranges=cast([(0.45, -0.1, 0.15)]), E_q=AHEAD),
           make_obs(spec, E_q=AHEAD),
           make_obs(spec, ranges=cast([(0.45, 0.1, 0.15)]), E_q=near_wp, v_w=0.0)]
    assert _sides(ExpertConfig(), seq) == ["first", "nothing_sensed", "moving_away"]
    assert _sides(ExpertConfig(encounter_memory_s=0.0), seq)[-1] == "last"


def test_a_running_avoidance_continues_while_the_papers_case_1_holds():
    """Avoiding a circle at bearing -40 deg (passing it on the left, A_1), the formation
    waypoint moves to the front-left so that the straight way to it no longer passes the
    circle: GOACM keeps running while ``|phi_wd|`` (from A_1 to the waypoint, our own ray cast)
    is below pi/2, and is released (``way_clear``) once it is above."""
    spec = make_spec()
    circle = (0.5 * math.cos(-0.7), 0.5 * math.sin(-0.7), 0.15)
    hits = world_hits([circle], (0.0, 0.0, 0.0))
    anchor = float(np.max(np.arctan2(hits[:, 1], hits[:, 0])))   # A_1: the left edge
    start = make_obs(spec, ranges=cast([circle]), E_q=AHEAD)
    for turn, keeps in ((math.radians(85.0), True), (math.radians(100.0), False)):
        # 3 m away: the projection of every hit on the way stays under its first 2 %
        wp = (3.0 * math.cos(anchor + turn), 3.0 * math.sin(anchor + turn))
        phi = math.atan2(wp[1], wp[0]) - anchor
        assert (math.pi / 3 < phi < math.pi / 2) if keeps else phi > math.pi / 2
        moved = make_obs(spec, ranges=cast([circle]), E_q=(*wp, 0.0), v_w=0.0)
        out = _sides(ExpertConfig(), [start, moved])
        assert out == (["first", "first"] if keeps else ["first", "way_clear"])


def test_an_avoiding_robot_keeps_goacm_within_the_release_band_while_blocked():
    """A circle on the ray at -11.25 deg (so the shortest range is the true surface distance
    ``d - 0.15``) ahead of the robot, first 0.31 m away (inside the 0.5 m static shell: GOACM
    starts), then 0.55 m (outside the shell but within ``release_margin`` = 0.1 m of it and in
    the straight way: kept, reason ``in_the_way``), then 0.65 m (beyond the band: released)."""
    spec = make_spec()
    b = -math.pi / 16
    seq = [make_obs(spec, ranges=cast([(d * math.cos(b), d * math.sin(b), 0.15)]), E_q=AHEAD)
           for d in (0.46, 0.70, 0.80)]
    pol = ExpertPolicy({"follower_0": spec}, ExpertConfig())
    out = []
    for o in seq:
        pol.act({"follower_0": o})
        d = pol.diagnostics()["follower_0"]
        out.append((d["avoiding"], d["reason"], round(d["r_m"], 6)))
    assert out == [(True, "in_shell", 0.31), (True, "in_the_way", 0.55),
                   (False, "outside_shell", 0.65)]


def test_hold_keeps_the_waypoint_also_when_the_obstacle_leaves_the_shell_in_view():
    """``hold_max_s = 0.4``: after the circle moved beyond the release band (still sensed,
    reason ``outside_shell``) the resting robot keeps tracking its last GOACM waypoint (ahead
    of it, never reached) for 0.4 s, i.e. 20 periods."""
    spec = make_spec()
    seq = [make_obs(spec, ranges=cast([(0.46, -0.1, 0.15)]), E_q=AHEAD)]
    seq += [make_obs(spec, ranges=cast([(0.95, -0.15, 0.12)]), E_q=AHEAD)] * 30
    pol = ExpertPolicy({"follower_0": spec}, ExpertConfig(hold_max_s=0.4))
    flags = []
    for o in seq:
        pol.act({"follower_0": o})
        flags.append(pol.diagnostics()["follower_0"]["avoiding"])
    assert flags[0] and abs(int(np.sum(flags[1:])) - 0.4 / DT) <= 1 and not flags[-1]


def test_release_confirmation_concerns_only_a_release():
    """With ``release_confirm_s`` on, ``release_pending`` is the reason of an avoiding robot
    whose release condition holds, never of one that starts GOACM or is not avoiding."""
    spec = make_spec()
    cfg = ExpertConfig(release_confirm_s=0.5)
    inside = make_obs(spec, ranges=cast([(0.46, -0.1, 0.15)]), E_q=AHEAD)
    outside = make_obs(spec, ranges=cast([(0.95, -0.15, 0.12)]), E_q=AHEAD)
    for seq, reasons in (([inside], ["in_shell"]), ([outside], ["outside_shell"]),
                         ([inside, outside], ["in_shell", "release_pending"])):
        pol = ExpertPolicy({"follower_0": spec}, cfg)
        got = []
        for o in seq:
            pol.act({"follower_0": o})
            got.append(pol.diagnostics()["follower_0"]["reason"])
        assert got == reasons


def test_an_avoidance_that_turns_by_more_than_max_turn_is_given_up():
    """The robot turns in place at 1.5 rad/s with the circle (and the formation waypoint)
    fixed in its body frame, as if it circled the obstacle: the encounter ends (reason
    ``orbit``) in the period in which the odometry heading has changed by more than
    ``max_turn`` since it started, ``max_turn / (w dt)`` periods later."""
    spec = make_spec()
    w = 1.5
    o = make_obs(spec, ranges=cast([(0.45, -0.1, 0.15)]), E_q=AHEAD, wheel=wheel_speeds(0.0, w))
    for max_turn in (1.0, 1.6):
        reasons = _sides(ExpertConfig(max_turn=max_turn), [o] * 70)
        assert reasons[0] == "first"
        k = reasons.index("orbit")
        assert all(r == "first" for r in reasons[:k])
        assert abs(k - max_turn / (w * DT)) <= 1.5
    assert "orbit" not in _sides(ExpertConfig(), [o] * 70)   # 1.5 pi: not within 2.1 rad


# --------------------------------------------------------------------------- look-ahead arc
def _integrated(E, v, w, T, n=2000):
    """RK4 of x' = v cos(th), y' = v sin(th), th' = w from the pose ``E`` for ``T`` s."""
    s = np.array(E, dtype=float)
    h = T / n

    def f(q):
        return np.array([v * math.cos(q[2]), v * math.sin(q[2]), w])

    for _ in range(n):
        k1 = f(s)
        k2 = f(s + 0.5 * h * k1)
        k3 = f(s + 0.5 * h * k2)
        k4 = f(s + h * k3)
        s = s + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    return s[:2]


@pytest.mark.parametrize("E, v, w, T", [
    ((1.0, -0.5, 0.3), 0.4, 0.5, 3.0),
    ((-0.2, 0.7, -2.0), 0.9, -0.8, 1.5),
    ((0.5, 0.5, 1.0), 0.3, 2e-6, 3.0),
    ((0.0, 0.0, -0.4), 0.6, 0.0, 2.0),
    ((0.3, 0.1, 2.5), 0.5, 1e-7, 0.5),
])
def test_future_formation_waypoint_is_the_integrated_arc(E, v, w, T):
    """The formation waypoint ``T`` s ahead along (21)-(23) (speed ``v``, turn rate ``w``)
    equals a fine RK4 integration of the unicycle from the waypoint pose."""
    np.testing.assert_allclose(_future_waypoint(np.array(E), v, w, T), _integrated(E, v, w, T),
                               atol=1e-9)


# --------------------------------------------------------------------------- reset, from_env
def _held_back_scene(spec):
    """Driving at 1 m/s at a circle whose surface is 0.65 m ahead: outside the static shell
    (0.5 m), so GOACM does not start, but the safety layer holds the robot back every period
    (0.8 s at 1 m/s would close the 0.45 m of free space)."""
    return make_obs(spec, ranges=cast([(0.95, 0.0, 0.3)]), E_q=AHEAD,
                    wheel=wheel_speeds(1.0, 0.0))


def test_held_back_robot_starts_goacm_after_held_back_s_also_after_a_reset():
    spec = make_spec()
    o = _held_back_scene(spec)

    def first_start(pol):
        for k in range(40):
            pol.act({"follower_0": o})
            d = pol.diagnostics()["follower_0"]
            if d["avoiding"]:
                return k
            assert d["safety_active"]
        return None

    pol = ExpertPolicy({"follower_0": spec})
    k0 = first_start(pol)
    assert k0 is not None and abs(k0 * DT - ExpertConfig().held_back_s) <= DT + 1e-9
    pol.reset()
    assert first_start(pol) == k0
    off = ExpertPolicy({"follower_0": spec}, ExpertConfig(held_back_s=10.0))
    assert first_start(off) is None


def test_reset_without_the_safety_layer():
    """The paper-pure expert (no safety layer) resets and then acts like a fresh one."""
    spec = make_spec()
    seq = [make_obs(spec, ranges=cast([(0.5, 0.05 * k - 0.2, 0.15)]), E_q=AHEAD,
                    wheel=(4.0, 5.0)) for k in range(6)]
    pol = ExpertPolicy({"follower_0": spec}, PAPER_PURE)
    first = [pol.act({"follower_0": o})["follower_0"].copy() for o in seq]
    pol.reset(0)
    again = [pol.act({"follower_0": o})["follower_0"].copy() for o in seq]
    for a, b in zip(first, again, strict=True):
        assert np.array_equal(a, b)


def test_from_env_uses_the_envs_agent_specs_and_the_given_config():
    from formation_marl.envs import formation_v0

    env = formation_v0.parallel_env(scenario="paper_static")
    agents = env.possible_agents
    cfg = ExpertConfig(epsilon=0.2)
    pol = ExpertPolicy.from_env(env, agents, cfg)
    assert pol.config is cfg and list(pol.agents) == list(agents)
    assert all(pol.specs[a] == env.agent_spec(a) for a in agents)
    assert ExpertPolicy.from_env(env, agents).config == ExpertConfig()


# --------------------------------------------------------------------------- 3.1.3 cluster
def _closest(c1, c2, pose=(0.0, 0.0, 0.0)):
    p, q = world_hits([c1], pose), world_hits([c2], pose)
    return float(np.min(np.hypot(p[:, None, 0] - q[None, :, 0], p[:, None, 1] - q[None, :, 1])))


def _plan(circles, **cfg):
    """One period of a fresh expert with the default shells (static: 0.5 m from the centre)."""
    pol = ExpertPolicy({"follower_0": make_spec()}, ExpertConfig(**cfg))
    pol.act({"follower_0": make_obs(make_spec(), ranges=cast(circles), E_q=AHEAD)})
    return pol.diagnostics()["follower_0"]


@pytest.mark.parametrize("near, far", [
    ((0.45, -0.25, 0.12), (1.55, 0.05, 0.12)),   # the far circle straight ahead of the near
    ((0.33, -0.4, 0.12), (-0.1, 1.08, 0.12)),    # ... to the left, beside the robot
])
def test_an_obstacle_beyond_the_cluster_gap_does_not_change_the_plan(near, far):
    """A circle in the shell and a second one whose sensed points are 1.1-1.5 m from the
    first one's (our own ray cast): beyond the default gap ``2 r_s`` = 1.0 m, so the plan
    (side, waypoint) is the one of the near circle alone; a gap of 3 m merges them and
    changes it."""
    assert 1.05 < _closest(near, far) < 1.5
    both, only = _plan([near, far]), _plan([near])
    assert both["avoiding"] and only["avoiding"]
    assert both["intersection"] == only["intersection"]
    np.testing.assert_allclose(both["goacm_waypoint"], only["goacm_waypoint"], atol=1e-9)
    merged = _plan([near, far], cluster_gap=3.0)
    assert np.hypot(*(merged["goacm_waypoint"][:2] - only["goacm_waypoint"][:2])) > 0.1


@pytest.mark.parametrize("near, other, side", [
    ((0.5, -0.07, 0.12), (1.21, 0.34, 0.15), "last"),    # the other circle front-left
    ((0.49, 0.35, 0.12), (0.83, -0.62, 0.15), "first"),  # ... front-right
])
def test_obstacles_closer_than_the_cluster_gap_are_passed_on_the_free_side(near, other, side):
    """Two circles whose sensed points come within 0.75-0.85 m of each other (our own ray
    cast; less than ``2 r_s`` = 1.0 m, too narrow to pass between them inside the static
    shell): one cluster, passed on the side away from the other circle, while the near
    circle alone would be passed on the other side, toward it."""
    assert _closest(near, other) < 0.9
    merged, only = _plan([near, other]), _plan([near])
    away = "last" if other[1] > 0 else "first"
    assert side == away and merged["avoiding"] and only["avoiding"]
    assert merged["intersection"] == away and only["intersection"] != away
    assert merged["goacm_waypoint"][1] * other[1] < 0


def surface_gap(point, circle) -> float:
    return math.hypot(point[0] - circle[0], point[1] - circle[1]) - circle[2]


# --------------------------------------------------------------------------- (20) waypoint
@pytest.mark.parametrize("y0", [0.25, -0.25])
def test_dynamic_waypoint_lies_beside_the_anchor_on_the_safe_line_of_the_true_centre(y0):
    """A circle of the known radius drives at the resting robot, beside its heading. Dynamic
    GOACM (15)-(20) picks the extreme hit closer in bearing to the relative velocity (here
    straight ahead; 3.1.2); the waypoint keeps ``r_s`` (dynamic shell: 0.35 + 0.2 m) from it
    along ``A - B`` (``B`` the true centre), and, the robot being inside ``r_s`` of the
    surface, is moved along the surface, AWAY from the robot, to ``|S| = r_s``. All checked
    against our own ray cast and the true centre; ``smooth_s = 0`` (each scan's waypoint).
    The cruise speed is ``v_max``: slowing down next to an approaching obstacle gets the robot
    hit."""
    spec = make_spec(obstacle_radius=0.2)
    pol = ExpertPolicy({"follower_0": spec}, ExpertConfig(smooth_s=0.0))
    r_s = 0.35 + 0.2
    checked = 0
    for k in range(30):
        c = (0.8 - 0.3 * DT * k, y0, 0.2)
        pol.act({"follower_0": make_obs(spec, ranges=cast([c]), E_q=AHEAD)})
        d = pol.diagnostics()["follower_0"]
        if d["mode"] != "goacm_dynamic":
            continue
        hits = world_hits([c], (0.0, 0.0, 0.0))
        bearings = np.arctan2(hits[:, 1], hits[:, 0])
        side = "last" if y0 > 0 else "first"   # the extreme hit nearer to bearing 0
        A = hits[np.argmin(bearings)] if side == "last" else hits[np.argmax(bearings)]
        assert d["intersection"] == side
        S = d["goacm_waypoint"][:2]
        B = np.array(c[:2])
        w = (A - B) / np.hypot(*(A - B))
        assert math.hypot(*S) == pytest.approx(r_s, abs=1e-6)
        assert float((S - A) @ w) == pytest.approx(r_s, abs=1e-4)
        assert float((S - (A + r_s * w)) @ A) > 0.0       # moved away from the robot
        # a moving obstacle: full speed (no clearance cap, though the circle is ahead)
        assert d["cruise_speed"] == spec.v_max
        checked += 1
    assert checked >= 5


@pytest.mark.parametrize("epsilon", [0.5, 0.9])
def test_static_deadlock_turns_the_safe_line_by_epsilon(epsilon):
    """A wall perpendicular to the heading whose left end is straight ahead, 0.33 m away
    (inside the paper's shell r_p = r_s = 0.35 m, ``shell_margin = 0``): A_1 is that end and
    the robot looks along the wall's normal, the deadlock of (11). The safe line leaves A_1
    at ``epsilon`` from A_1O, turned away from the wall: ``S = A_1 + r_s (-cos eps, sin eps)``;
    that point lies within ``r_s`` of the robot, so it slides along the wall direction (+y)
    to ``|S| = r_s``: ``S = (0.33 - r_s cos eps, sqrt(r_s^2 - S_x^2))``."""
    spec = make_spec()
    wall = [((0.33, 0.001), (0.33, -1.2))]
    o = make_obs(spec, ranges=cast(segments=wall), E_q=AHEAD)
    d = decide({"follower_0": spec}, {"follower_0": o}, shell_margin=0.0, epsilon=epsilon)
    d = d["follower_0"]
    r_s = 0.35
    sx = 0.33 - r_s * math.cos(epsilon)
    assert d["avoiding"] and d["intersection"] == "first"
    np.testing.assert_allclose(d["goacm_waypoint"][:2], [sx, math.sqrt(r_s ** 2 - sx ** 2)],
                               atol=1e-6)


# --------------------------------------------------------------------------- the way ahead
def _in_the_way(points, target, clear: float, occupied: float) -> bool:
    """The expert's "obstacle in the way" at clearance ``clear``: ``_way_gap2`` (the squared
    gap of the way, computed once per candidate) below ``clear ** 2``."""
    return _way_gap2(points, target, occupied) < clear * clear


def test_in_the_way_against_a_sampled_segment():
    """``_in_the_way`` (the straight way to the look-ahead waypoint passes an obstacle) on
    random point sets against a brute force on a densely sampled segment: some point whose
    nearest sample lies beyond 2 % of the way (and not at its end: a point past the target)
    is within ``clear`` of it, and the target is ``occupied`` or more from every point.
    Cases within 1 mm (or 0.1 % of the way) of a threshold, where the sampling decides, are
    skipped."""
    rng = np.random.default_rng(11)
    s = np.linspace(0.0, 1.0, 20001)
    checked = {True: 0, False: 0}
    for _ in range(300):
        pts = rng.uniform(-1.5, 1.5, size=(int(rng.integers(1, 8)), 2))
        target = rng.uniform(-1.5, 1.5, size=2)
        clear, occupied = rng.uniform(0.05, 0.6, size=2)
        samples = s[:, None] * target[None, :]                                  # (S, 2)
        dist = np.hypot(pts[:, None, 0] - samples[None, :, 0],
                        pts[:, None, 1] - samples[None, :, 1])                  # (m, S)
        nearest = s[np.argmin(dist, axis=1)]
        to_target = np.hypot(*(pts - target).T)
        near_threshold = (np.any(np.abs(dist.min(axis=1) - clear) < 1e-3)
                          or np.any(np.abs(to_target - occupied) < 1e-3)
                          or np.any(np.abs(nearest - 0.02) < 1e-3))
        if near_threshold:
            continue
        expected = bool(to_target.min() >= occupied and np.any(
            (nearest > 0.02) & (nearest < 1.0) & (dist.min(axis=1) < clear)))
        assert _in_the_way(pts, target, clear, occupied) == expected
        checked[expected] += 1
    assert min(checked.values()) >= 30
    assert not _in_the_way(np.array([[0.5, 0.0]]), np.zeros(2), 1.0, 0.1)  # no way at all


# --------------------------------------------------------------------------- closing in
def _from_behind(speed, gap_end, periods=40, **cfg):
    """A circle of the known radius on the robot's -x axis moving at ``speed`` (m/s, + =
    toward the robot) and ending with ``gap_end`` m between its surface and the resting
    robot's hull; the formation waypoint ahead (the paper's Case 1: moving away from it).
    The decision of the last period."""
    spec = make_spec(obstacle_radius=0.2)
    pol = ExpertPolicy({"follower_0": spec}, ExpertConfig(**cfg))
    x_end = -(0.2 + gap_end + 0.2)
    for k in range(periods):
        x = x_end - speed * DT * (periods - 1 - k)
        pol.act({"follower_0": make_obs(spec, ranges=cast([(x, 0.0, 0.2)]), E_q=AHEAD)})
    return pol.diagnostics()["follower_0"]


@pytest.mark.parametrize("speed, gap, horizon, closing", [
    (0.4, 0.3, 2.0, True),     # time to contact 0.75 s
    (0.4, 0.3, 0.0, False),    # the paper's Case 1
    (0.15, 0.33, 2.0, False),  # 2.2 s
    (0.15, 0.33, 3.0, True),
    (-0.3, 0.3, 5.0, False),   # moving away from the robot
])
def test_a_moving_obstacle_closing_in_from_behind_starts_dynamic_goacm(speed, gap, horizon,
                                                                        closing):
    """``closing_horizon_s``: a moving obstacle inside the shell that the paper's Case 1
    would ignore (the formation waypoint lies ahead, away from it) starts dynamic GOACM when
    its time to contact ``gap / closing speed`` (the true gap between surface and hull, the
    true speed) is below the horizon."""
    d = _from_behind(speed, gap, closing_horizon_s=horizon)
    if closing:
        assert d["avoiding"] and d["mode"] == "goacm_dynamic" and d["reason"] == "closing_in"
    else:
        assert not d["avoiding"] and d["reason"] == "moving_away"


# --------------------------------------------------------------------------- act: periods
def test_smoothing_shorter_than_the_period_takes_each_scans_waypoint():
    """``smooth_s`` at or below the control period: the smoothing weight ``dt / smooth_s``
    is capped at 1, so the second scan's waypoint is taken as is (as with ``smooth_s = 0``)."""
    spec = make_spec()
    o1 = make_obs(spec, ranges=cast([(0.5, -0.15, 0.12)]), E_q=AHEAD)
    o2 = make_obs(spec, ranges=cast([(0.5, -0.05, 0.12)]), E_q=AHEAD)

    def second(cfg):
        pol = ExpertPolicy({"follower_0": spec}, cfg)
        for o in (o1, o2):
            pol.act({"follower_0": o})
        return pol.diagnostics()["follower_0"]["goacm_waypoint"]

    raw = second(ExpertConfig(smooth_s=0.0))
    for s in (DT / 2, DT):
        np.testing.assert_allclose(second(ExpertConfig(smooth_s=s)), raw, atol=1e-12)


@pytest.mark.parametrize("horizon, closing", [(2.0, True), (1.0, False)])
def test_closing_speed_is_relative_to_the_moving_robot(horizon, closing):
    """The robot drives forward at 0.2 m/s (its wheel speeds) while a circle 0.4 m/s fast
    catches up from behind: in the body frame it closes in at 0.2 m/s. With 0.3 m between
    surface and hull the time to contact is 1.5 s: closing in for a 2 s horizon, not for 1 s
    (the robot's own speed taken three times as large would make it move away)."""
    spec = make_spec(obstacle_radius=0.2)
    pol = ExpertPolicy({"follower_0": spec}, ExpertConfig(closing_horizon_s=horizon))
    n = 40
    for k in range(n):
        x = -0.7 - 0.2 * DT * (n - 1 - k)
        pol.act({"follower_0": make_obs(spec, ranges=cast([(x, 0.0, 0.2)]), E_q=AHEAD,
                                        wheel=wheel_speeds(0.2, 0.0))})
    d = pol.diagnostics()["follower_0"]
    np.testing.assert_allclose(d["nearest_velocity"], [0.4, 0.0], atol=0.02)
    assert (d["reason"] == "closing_in") == closing


def test_nothing_to_plan_without_hits_unless_the_leader_link_is_down():
    """No hit and the leader link up: nothing to plan (no block (A) decision); no hit and the
    link down: block (A) Case 2 decides, and without any hit does not start GOACM."""
    spec = make_spec()
    pol = ExpertPolicy({"follower_0": spec})
    pol.act({"follower_0": make_obs(spec, E_q=AHEAD)})
    assert pol.diagnostics()["follower_0"]["reason"] is None
    pol.act({"follower_0": make_obs(spec, E_q=AHEAD, comms=False)})
    d = pol.diagnostics()["follower_0"]
    assert d["reason"] == "no_comms_nothing_sensed" and not d["avoiding"]


def test_an_agent_missing_from_one_period_keeps_its_avoidance():
    """A team of two; a avoids a circle on the left side (A_1), is missing from the next
    period's observations, and then sees the circle left of its way (3.1.1 alone: A_n): its
    manoeuvre was not ended in its absence, so the side is still latched."""
    specs = {"a": make_spec("a"), "b": make_spec("b")}
    pol = ExpertPolicy(specs, ExpertConfig(encounter_memory_s=0.0))
    right = make_obs(specs["a"], ranges=cast([(0.45, -0.1, 0.15)]), E_q=AHEAD)
    left = make_obs(specs["a"], ranges=cast([(0.45, 0.1, 0.15)]), E_q=AHEAD)
    free = make_obs(specs["b"], E_q=AHEAD)
    pol.act({"a": right, "b": free})
    assert pol.diagnostics()["a"]["intersection"] == "first"
    pol.act({"b": free})
    pol.act({"a": left, "b": free})
    assert pol.diagnostics()["a"]["intersection"] == "first"


def test_a_single_hit_before_the_circle_does_not_stop_the_circle_fits():
    """A thin pole seen by one ray (at -90 deg, a lower ray index than the circle's) and a
    circle of the known radius approaching from the front-left: the pole has too few hits for
    a circle fit, the circle is still fitted and tracked (dynamic GOACM with its velocity)."""
    spec = make_spec(obstacle_radius=0.2)
    pol = ExpertPolicy({"follower_0": spec})
    d = None
    for k in range(25):
        c = (0.75 - 0.3 * DT * k, 0.2, 0.2)
        pol.act({"follower_0": make_obs(spec, ranges=cast([c, (0.0, -0.8, 0.01)]), E_q=AHEAD)})
        d = pol.diagnostics()["follower_0"]
    assert int(np.sum(cast([(0.0, -0.8, 0.01)]) < 1.5)) == 1
    assert d["mode"] == "goacm_dynamic"
    np.testing.assert_allclose(d["obstacle_velocity"], [-0.3, 0.0], atol=0.03)


def test_kinematic_adaptation_runs_in_formation_tracking_only():
    """The (32) estimates ``a_hat`` adapt while the follower tracks its formation waypoint
    (a small tracking error, nothing in view; far from the waypoint they are frozen) and are
    frozen while GOACM runs (its waypoint is not the formation's)."""
    spec = make_spec()
    pol = ExpertPolicy({"follower_0": spec})
    a0 = pol.stack.a_hat.copy()
    for _ in range(5):
        pol.act({"follower_0": make_obs(spec, E_q=(0.1, 0.05, 0.2), wheel=(3.0, 3.0))})
    a1 = pol.stack.a_hat.copy()
    assert not np.allclose(a1, a0, rtol=0, atol=1e-12)
    o = make_obs(spec, ranges=cast([(0.45, -0.1, 0.15)]), E_q=(0.1, 0.05, 0.2), wheel=(3.0, 3.0))
    for _ in range(5):
        pol.act({"follower_0": o})
        assert pol.diagnostics()["follower_0"]["avoiding"]
    np.testing.assert_array_equal(pol.stack.a_hat, a1)
