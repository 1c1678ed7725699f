"""Behaviour of formation_v0: action checks, observation contents and bounds, infos, rewards,
episode end, seeding. Scenarios are built in code so the geometry (and so closed-form values)
is known exactly."""

from __future__ import annotations

import math
import pickle

import numpy as np
import pytest
import world_facts as wf

from formation_marl.configio import from_mapping
from formation_marl.core.angles import wrap_angle
from formation_marl.envs.formation_env import POS_CLIP_M, REWARD_TERMS, FormationEnv
from formation_marl.envs.formation_v0 import parallel_env
from formation_marl.sim.config import ScenarioConfig

F0, F1 = "follower_0", "follower_1"


def scenario(**kw) -> ScenarioConfig:
    """Section 5.1-like: eq. (42) leader, two followers, a few circles and a moving circle."""
    data = dict(
        name="test",
        followers=[dict(l=1.2, beta=-math.pi / 3, initial_pose=[-1.5, 1.2, 0.0]),
                   dict(l=1.2, beta=math.pi / 3, initial_pose=[-0.5, -2.2, math.pi / 6])],
        obstacles=[dict(shape="circle", position=[3.0, 0.5], radius=0.3),
                   dict(shape="box", position=[5.0, -1.0], size=[0.6, 0.4]),
                   dict(shape="circle", radius=0.25,
                        motion=dict(kind="linear", x0=8.0, y0=3.0, vx=-0.2, vy=-0.3))],
        sensor=dict(n_rays=16),
        max_cycles=60,
    )
    data.update(kw)
    return from_mapping(ScenarioConfig, data)


def random_actions(env, rng):
    return {a: rng.uniform(-1, 1, size=2).astype(np.float32) for a in env.agents}


def zero_actions(env):
    return {a: np.zeros(2, dtype=np.float32) for a in env.agents}


# ---------------------------------------------------------------------- actions
@pytest.mark.parametrize("bad, fragment", [
    (np.array([np.nan, 0.0]), "NaN or inf"),
    (np.array([0.0, np.inf]), "NaN or inf"),
    (np.zeros(3), "shape (3,)"),
    (np.zeros((2, 1)), "shape (2, 1)"),
    ("left", "not numeric"),
])
def test_bad_action_raises_naming_agent_shape_and_range(bad, fragment):
    env = parallel_env(scenario=scenario())
    env.reset(seed=0)
    actions = zero_actions(env)
    actions[F1] = bad
    with pytest.raises(ValueError) as exc:
        env.step(actions)
    msg = str(exc.value)
    assert F1 in msg and fragment in msg and "(2,)" in msg and "[-1, 1]" in msg


def test_missing_and_unknown_agents_raise():
    env = parallel_env(scenario=scenario())
    env.reset(seed=0)
    with pytest.raises(ValueError, match="missing action for agent 'follower_1'"):
        env.step({F0: np.zeros(2)})
    actions = zero_actions(env)
    actions["leader"] = np.zeros(2)
    with pytest.raises(ValueError, match=r"unknown agent\(s\) \['leader'\]"):
        env.step(actions)
    with pytest.raises(ValueError, match="expected a dict"):
        env.step([np.zeros(2), np.zeros(2)])


def test_out_of_range_actions_are_clipped_to_tau_max():
    cfg = scenario()
    a, b = parallel_env(scenario=cfg), parallel_env(scenario=cfg)
    a.reset(seed=3)
    b.reset(seed=3)
    big = {F0: np.array([5.0, -7.0]), F1: np.array([0.5, 30.0])}
    unit = {F0: np.array([1.0, -1.0]), F1: np.array([0.5, 1.0])}
    oa, ra, _, _, ia = a.step(big)
    ob, rb, _, _, ib = b.step(unit)
    tau_max = a.agent_spec(F0).tau_max
    np.testing.assert_array_equal(ia[F0]["torque"], [tau_max, -tau_max])
    np.testing.assert_array_equal(ia[F1]["torque"], [0.5 * tau_max, tau_max])
    for agent in a.possible_agents:
        np.testing.assert_array_equal(oa[agent], ob[agent])
        assert ra[agent] == rb[agent]


def test_step_before_reset_and_after_end_raise():
    env = parallel_env(scenario=scenario(), max_cycles=2)
    with pytest.raises(RuntimeError, match="reset"):
        env.step({})
    env.reset(seed=0)
    env.step(zero_actions(env))
    _, _, term, trunc, _ = env.step(zero_actions(env))
    assert trunc == {F0: True, F1: True} and term == {F0: False, F1: False}
    assert env.agents == []
    with pytest.raises(RuntimeError, match="episode has ended"):
        env.step({})


# ---------------------------------------------------------------------- observations
def test_observations_float32_inside_finite_space_and_spaces_cached():
    env = parallel_env(scenario=scenario(), max_cycles=40)
    rng = np.random.default_rng(0)
    obs, _ = env.reset(seed=1)
    for agent in env.possible_agents:
        space = env.observation_space(agent)
        assert space is env.observation_space(agent)
        assert env.action_space(agent) is env.action_space(agent)
        assert space.dtype == np.float32
        assert np.all(np.isfinite(space.low)) and np.all(np.isfinite(space.high))
    while env.agents:
        for agent, o in obs.items():
            assert o.dtype == np.float32 and o.shape == env.observation_space(agent).shape
            assert env.observation_space(agent).contains(o)
        obs, *_ = env.step({a: rng.uniform(-3, 3, size=2) for a in env.agents})


def test_initial_observation_closed_form():
    """At t = 0: eq. (8) waypoint in the body frame (eq. (24)), zero wheel speeds, comms up,
    the other follower's relative pose, and the range of a ray hitting a known circle."""
    # follower_0 at (-1.5, 1.2, 0) with a circle of radius 0.3 centred 1.0 m straight ahead
    cfg = scenario(obstacles=[dict(shape="circle", position=[-0.5, 1.2], radius=0.3)])
    env = parallel_env(scenario=cfg)
    obs, infos = env.reset(seed=0)
    sl = env.obs_slices
    spec = env.agent_spec(F0)
    o = obs[F0]
    lead = wf.pose(env.world, "leader")
    th_l = lead[2]
    wp = np.array([lead[0] - 1.2 * math.cos(-math.pi / 3 + th_l),
                   lead[1] - 1.2 * math.sin(-math.pi / 3 + th_l), th_l])
    dx, dy = wp[0] + 1.5, wp[1] - 1.2  # follower_0 heading 0: body frame = world frame
    np.testing.assert_allclose(o[sl["error"]], [dx, dy, wrap_angle(th_l)], atol=1e-6)
    np.testing.assert_allclose(infos[F0]["waypoint"], wp, atol=1e-12)
    np.testing.assert_array_equal(o[sl["wheel_velocity"]], [0.0, 0.0])
    assert o[sl["comms"]][0] == 1.0
    ahead = spec.ray_angles.index(0.0)
    assert o[sl["ranges"]][ahead] == pytest.approx((1.0 - 0.3) / spec.r_d, abs=1e-6)
    behind = spec.ray_angles.index(-math.pi)
    assert o[sl["ranges"]][behind] == 1.0
    # follower_1 at (-0.5, -2.2, pi/6): offset (1.0, -3.4) in follower_0's frame
    np.testing.assert_allclose(o[spec.neighbour_slice(F1)], [1.0, -3.4, math.pi / 6, 1.0],
                               atol=1e-6)
    # and follower_0 seen from follower_1 (rotate by -pi/6)
    c, s = math.cos(math.pi / 6), math.sin(math.pi / 6)
    np.testing.assert_allclose(obs[F1][env.agent_spec(F1).neighbour_slice(F0)],
                               [c * -1.0 + s * 3.4, -s * -1.0 + c * 3.4, -math.pi / 6, 1.0],
                               atol=1e-6)
    # leader v, w of the eq. (42) reference -> waypoint inputs (21)-(23)
    v_l, w_l = wf.velocity(env.world, "leader")
    np.testing.assert_allclose(o[sl["waypoint_velocity"]],
                               [v_l + 1.2 * w_l * math.sin(-math.pi / 3), w_l], atol=1e-6)


def test_neighbours_out_of_comms_range_are_zero():
    env = parallel_env(scenario=scenario(comms=dict(range_m=2.0)))
    obs, _ = env.reset(seed=0)  # followers are 3.54 m apart
    for agent in env.possible_agents:
        np.testing.assert_array_equal(obs[agent][env.obs_slices["neighbours"]], np.zeros(4))


def test_position_clip_bounds_the_waypoint_error():
    # follower 30 m behind the leader: x_E clipped to +P exactly
    cfg = scenario(followers=[dict(l=1.0, beta=0.0, initial_pose=[-30.0, 0.0, 0.0])],
                   obstacles=[])
    env = parallel_env(scenario=cfg)
    obs, infos = env.reset(seed=0)
    err = obs[F0][env.obs_slices["error"]]
    assert err[0] == np.float32(POS_CLIP_M)
    assert infos[F0]["distance_error"] > 25.0
    assert env.obs_slices["neighbours"].stop - env.obs_slices["neighbours"].start == 0


def test_comms_loss_holds_last_waypoint_message():
    cfg = scenario(comms=dict(loss_start_s=0.2, loss_end_s=0.6, loss_followers=[F0]),
                   max_cycles=40)
    env = parallel_env(scenario=cfg)
    env.reset(seed=0)
    sl = env.obs_slices
    rng = np.random.default_rng(5)
    held = None
    for k in range(1, 40):
        obs, _, _, _, infos = env.step(random_actions(env, rng))
        t = infos[F0]["time"]
        up = not (0.2 <= t + 1e-9 < 0.6)
        assert infos[F0]["comms"] is up and infos[F1]["comms"] is True
        assert obs[F0][sl["comms"]][0] == (1.0 if up else 0.0)
        if up:
            held = (infos[F0]["waypoint"].copy(), obs[F0][sl["waypoint_velocity"]].copy())
        else:
            wp, wpv = held
            np.testing.assert_array_equal(obs[F0][sl["waypoint_velocity"]], wpv)
            q = infos[F0]["pose"]
            c, s = math.cos(q[2]), math.sin(q[2])
            expect = [c * (wp[0] - q[0]) + s * (wp[1] - q[1]),
                      -s * (wp[0] - q[0]) + c * (wp[1] - q[1]), wrap_angle(wp[2] - q[2])]
            np.testing.assert_allclose(obs[F0][sl["error"]], expect, atol=1e-5)
            # the true waypoint keeps moving with the leader
            assert not np.allclose(infos[F0]["waypoint"], wp)
        del k


def test_obs_slices_consistent_with_agent_spec():
    env = parallel_env(scenario=scenario(sensor=dict(n_rays=24, fov_deg=180.0)))
    F = len(env.possible_agents)
    for agent in env.possible_agents:
        spec = env.agent_spec(agent)
        assert dict(spec.obs_slices) == env.obs_slices
        assert spec.obs_size == env.observation_space(agent).shape[0]
        sl = spec.obs_slices
        assert sl["ranges"].stop - sl["ranges"].start == spec.n_rays == 24
        assert sl["neighbours"].stop - sl["neighbours"].start == 4 * (F - 1)
        covered = sorted(i for s in sl.values() for i in range(s.start, s.stop))
        assert covered == list(range(spec.obs_size))  # no gaps, no overlaps
        assert spec.neighbours == tuple(a for a in env.possible_agents if a != agent)
        assert list(spec.ray_angles) == sorted(spec.ray_angles)
        assert spec.ray_angles[0] == pytest.approx(-math.pi / 2)
        assert spec.leader == "leader" and spec.l == 1.2
        assert spec.obstacle_radius == 0.25
        with pytest.raises(TypeError):
            spec.obs_slices["ranges"] = slice(0, 1)
        assert spec.link.leader == spec.leader and spec.link.l == spec.l
        clone = pickle.loads(pickle.dumps(spec))
        assert clone.obs_slices == spec.obs_slices and clone.ray_angles == spec.ray_angles


# ---------------------------------------------------------------------- infos and rewards
INFO_TYPES = {
    "distance_error": float, "bearing_error": float, "min_clearance": float, "collision": bool,
    "collisions": int, "path_length": float, "comms": bool, "reward_terms": dict,
    "pose": np.ndarray, "waypoint": np.ndarray, "wheel_velocity": np.ndarray,
    "torque": np.ndarray, "time": float, "nearest_obstacle": int, "leader_pose": np.ndarray,
}
INFO_SHAPES = {"pose": (3,), "waypoint": (3,), "wheel_velocity": (2,), "torque": (2,),
               "leader_pose": (3,)}


def test_infos_keys_types_and_consistency():
    env = parallel_env(scenario=scenario(), max_cycles=30)
    rng = np.random.default_rng(1)
    _, infos = env.reset(seed=2)
    path = dict.fromkeys(env.possible_agents, 0.0)
    prev = {a: infos[a]["pose"] for a in env.possible_agents}
    step = 0
    while True:
        for agent in env.possible_agents:
            info = infos[agent]
            assert set(info) == set(INFO_TYPES)
            for key, tp in INFO_TYPES.items():
                assert type(info[key]) is tp, (key, type(info[key]))
            for key, shape in INFO_SHAPES.items():
                assert info[key].shape == shape and np.all(np.isfinite(info[key]))
            assert set(info["reward_terms"]) == set(REWARD_TERMS)
            assert info["time"] == pytest.approx(step * env.dt)
            np.testing.assert_array_equal(info["leader_pose"], wf.pose(env.world, "leader"))
            path[agent] += float(np.hypot(*(info["pose"][:2] - prev[agent][:2])))
            prev[agent] = info["pose"]
            assert info["path_length"] == pytest.approx(path[agent], rel=1e-12, abs=1e-12)
            assert info["nearest_obstacle"] in range(len(env.world.obstacles))
        if not env.agents:
            break
        _, _, _, _, infos = env.step(random_actions(env, rng))
        step += 1


def test_reward_is_weighted_sum_of_terms_and_terms_closed_form():
    weights = dict(formation=0.7, collision=3.0, intrusion=2.0, effort=0.05)
    env = parallel_env(scenario=scenario(reward=weights))
    assert dict(env.reward_weights) == weights
    env.reset(seed=0)
    rng = np.random.default_rng(2)
    for _ in range(20):
        actions = random_actions(env, rng)
        _, rewards, _, _, infos = env.step(actions)
        for agent in env.possible_agents:
            terms = infos[agent]["reward_terms"]
            assert rewards[agent] == pytest.approx(sum(weights[k] * terms[k] for k in terms),
                                                   rel=1e-12, abs=1e-12)
            a = actions[agent].astype(float)
            assert terms["effort"] == pytest.approx(-(a[0] ** 2 + a[1] ** 2) / 2, rel=1e-6)
            spec = env.agent_spec(agent)
            e_d, e_b = infos[agent]["distance_error"], infos[agent]["bearing_error"]
            assert terms["formation"] == pytest.approx(-(abs(e_d) + spec.l * abs(e_b)))
            c_m = infos[agent]["min_clearance"] + spec.body_radius
            assert terms["intrusion"] == pytest.approx(min(0.0, c_m - spec.r_p) / spec.r_p)
            assert terms["collision"] == (-1.0 if infos[agent]["collision"] else 0.0)


def _crash_scenario(terminate: bool) -> ScenarioConfig:
    # follower_0 faces a box whose face is 0.40 m ahead of its centre; full forward torque
    return from_mapping(ScenarioConfig, dict(
        name="crash",
        followers=[dict(l=1.2, beta=-math.pi / 3, initial_pose=[-1.5, 1.2, 0.0]),
                   dict(l=1.2, beta=math.pi / 3, initial_pose=[-0.5, -2.2, 0.0])],
        obstacles=[dict(shape="box", position=[-0.95, 1.2], size=[0.3, 2.0])],
        sensor=dict(n_rays=8), max_cycles=200, terminate_on_collision=terminate))


def _drive_f0_forward(env):
    return {F0: np.array([1.0, 1.0], dtype=np.float32), F1: np.zeros(2, dtype=np.float32)}


def test_termination_on_collision_when_enabled():
    env = parallel_env(scenario=_crash_scenario(True))
    env.reset(seed=0)
    for _ in range(200):
        _, rewards, term, trunc, infos = env.step(_drive_f0_forward(env))
        if any(term.values()):
            break
    else:
        pytest.fail("follower_0 never hit the box")
    assert term == {F0: True, F1: True} and trunc == {F0: False, F1: False}
    assert all(type(v) is bool for v in (*term.values(), *trunc.values()))
    assert env.agents == []
    assert infos[F0]["collision"] is True and infos[F0]["collisions"] >= 1
    assert infos[F0]["reward_terms"]["collision"] == -1.0
    assert infos[F1]["collision"] is False


def test_no_termination_on_collision_when_disabled():
    env = parallel_env(scenario=_crash_scenario(False), max_cycles=120)
    env.reset(seed=0)
    hits = 0
    while env.agents:
        _, _, term, trunc, infos = env.step(_drive_f0_forward(env))
        hits += infos[F0]["collision"]
        assert not any(term.values())
    assert hits > 0 and infos[F0]["collisions"] >= 1 and all(trunc.values())


# ---------------------------------------------------------------------- state, seeding
def test_state_is_concatenated_observations_and_time():
    env = parallel_env(scenario=scenario(), max_cycles=10)
    obs, _ = env.reset(seed=0)
    for k in range(10):
        s = env.state()
        assert env.state_space.contains(s)
        np.testing.assert_array_equal(
            s, np.concatenate([*(obs[a] for a in env.possible_agents), [k / 10]]).astype(
                np.float32))
        obs, *_ = env.step(zero_actions(env))


def _rollout(env, seed, steps=25):
    rng = np.random.default_rng(123)
    out = [env.reset(seed=seed)]
    for _ in range(steps):
        if not env.agents:
            break
        out.append(env.step(random_actions(env, rng)))
    return out


def _assert_same(x, y):
    if isinstance(x, dict):
        assert x.keys() == y.keys()
        for k in x:
            _assert_same(x[k], y[k])
    elif isinstance(x, (tuple, list)):
        assert len(x) == len(y)
        for a, b in zip(x, y, strict=True):
            _assert_same(a, b)
    elif isinstance(x, np.ndarray):
        assert x.dtype == y.dtype
        np.testing.assert_array_equal(x, y)
    else:
        assert x == y and type(x) is type(y)


def test_same_seed_same_episode_bit_for_bit_with_randomness_on():
    cfg = scenario(disturbance=dict(max_torque=3.0), sensor=dict(n_rays=16, noise_std=0.01),
                   seed_jitter=0.2, seed_jitter_theta=0.1)
    a, b = FormationEnv(scenario=cfg), FormationEnv(scenario=cfg)
    _assert_same(_rollout(a, 7), _rollout(b, 7))
    # and a different seed gives a different episode
    c = _rollout(FormationEnv(scenario=cfg), 8)
    assert not np.array_equal(c[0][0][F0], _rollout(a, 7)[0][0][F0])


def test_seeding_uses_no_global_rng():
    cfg = scenario(seed_jitter=0.2, disturbance=dict(max_torque=3.0))
    np.random.seed(0)  # noqa: NPY002 - the legacy global RNG is what must stay untouched
    before = np.random.get_state()[1].copy()  # noqa: NPY002
    a = FormationEnv(scenario=cfg)
    ra = _rollout(a, 11, steps=5)
    np.testing.assert_array_equal(np.random.get_state()[1], before)  # noqa: NPY002
    np.random.seed(99)  # noqa: NPY002 - must not matter
    rb = _rollout(FormationEnv(scenario=cfg), 11, steps=5)
    _assert_same(ra, rb)
    # reset(seed=None) continues each env's own stream deterministically
    a2, b2 = FormationEnv(scenario=cfg), FormationEnv(scenario=cfg)
    a2.reset(seed=5)
    b2.reset(seed=5)
    oa, _ = a2.reset()
    ob, _ = b2.reset()
    _assert_same(oa, ob)


def test_constructor_arguments_are_checked():
    with pytest.raises(ValueError, match="render_mode"):
        parallel_env(scenario=scenario(), render_mode="ansi")
    with pytest.raises(ValueError, match="max_cycles"):
        parallel_env(scenario=scenario(), max_cycles=0)
    with pytest.raises(ValueError, match="scenario"):
        parallel_env(scenario=42)
    env = parallel_env(scenario=scenario(), max_cycles=7, terminate_on_collision=True)
    assert env.max_cycles == 7 and env.scenario.terminate_on_collision is True
    assert env.scenario.max_cycles == 7


def test_hot_path_math_agrees_with_core_functions():
    """The env evaluates eqs. (8), (21)-(24) with scalar math; they must equal the reference
    implementations in core.formation / core.controllers (also for a follower chain)."""
    from formation_marl.core.controllers import kinematic_error
    from formation_marl.core.formation import (
        formation_errors,
        formation_waypoint,
        waypoint_velocity,
    )

    cfg = scenario(followers=[
        dict(l=1.2, beta=-math.pi / 3, initial_pose=[-1.5, 1.2, 0.0]),
        dict(l=0.9, beta=2.5, leader="follower_0", initial_pose=[-2.5, 1.0, -3.0]),
        dict(l=1.5, beta=math.pi / 3, initial_pose=[-0.5, -2.2, math.pi / 6])])
    env = parallel_env(scenario=cfg, max_cycles=40)
    obs, infos = env.reset(seed=4)
    rng = np.random.default_rng(9)
    sl = env.obs_slices
    while True:
        world = env.world
        for agent in env.possible_agents:
            spec = env.agent_spec(agent)
            info = infos[agent]
            lead = wf.pose(world, spec.leader)
            np.testing.assert_allclose(info["pose"], wf.pose(world, agent), rtol=0, atol=0)
            np.testing.assert_allclose(info["waypoint"],
                                       formation_waypoint(lead, spec.l, spec.beta),
                                       rtol=1e-12, atol=1e-12)
            e_d, e_b = formation_errors(lead, info["pose"], spec.l, spec.beta)
            assert info["distance_error"] == pytest.approx(e_d, abs=1e-12)
            assert info["bearing_error"] == pytest.approx(e_b, abs=1e-12)
            np.testing.assert_allclose(obs[agent][sl["error"]],
                                       kinematic_error(info["pose"], info["waypoint"]),
                                       rtol=1e-6, atol=1e-5)
            v_l, w_l = wf.velocity(world, spec.leader)
            np.testing.assert_allclose(obs[agent][sl["waypoint_velocity"]],
                                       waypoint_velocity(lead, v_l, w_l, spec.l, spec.beta),
                                       rtol=1e-6, atol=1e-6)
            np.testing.assert_allclose(obs[agent][sl["wheel_velocity"]],
                                       wf.wheels(world, agent), rtol=1e-6, atol=1e-5)
            np.testing.assert_allclose(info["wheel_velocity"], wf.wheels(world, agent),
                                       rtol=1e-12, atol=1e-12)
        if not env.agents:
            break
        obs, _, _, _, infos = env.step(random_actions(env, rng))


@pytest.mark.parametrize("bad", [-1, 1.5, True, "3", np.float64(2.0), -np.int64(4)])
def test_bad_seed_raises_naming_the_seed_and_the_allowed_values(bad):
    env = FormationEnv(scenario=scenario())
    with pytest.raises(ValueError, match=r"reset: seed: .* is not allowed; expected None or an "
                                         r"integer >= 0") as err:
        env.reset(seed=bad)
    assert repr(bad) in str(err.value)
    assert env.world is None and env.agents == []  # nothing was reset


def test_numpy_integer_seeds_equal_python_ints():
    a, b = FormationEnv(scenario=scenario()), FormationEnv(scenario=scenario())
    _assert_same(_rollout(a, 5, steps=3), _rollout(b, np.uint32(5), steps=3))
