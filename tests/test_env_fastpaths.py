"""The step path of formation_v0 (envs/formation_env.py, envs/task.py): actions, outputs.

The env reads the common action (a float ndarray of shape (2,)) without ``np.asarray``, and
builds observations and infos from a few per-step arrays. These tests pin the same bits as
the general action path, the same errors, and outputs a caller can keep (no aliasing across
steps or between agents)."""

from __future__ import annotations

import numpy as np
import pytest
import world_facts as wf

from formation_marl.commands.bench import clutter_scenario
from formation_marl.envs.formation_env import FormationEnv

ARRAY_INFOS = ("pose", "waypoint", "wheel_velocity", "torque", "leader_pose")


def make_env(n_followers: int = 2, **kw) -> FormationEnv:
    env = FormationEnv(scenario=clutter_scenario(n_followers, 10, 8, seed=0), **kw)
    env.reset(seed=4)
    return env


def step_bytes(out) -> bytes:
    """Every returned value of one step as bytes (arrays with dtype, scalars by repr)."""
    parts = []

    def feed(x):
        if isinstance(x, dict):
            for k in sorted(x):
                parts.append(str(k).encode())
                feed(x[k])
        elif isinstance(x, np.ndarray):
            parts.append(str(x.dtype).encode() + x.tobytes())
        else:
            parts.append(repr(x).encode())

    for d in out:
        feed(d)
    return b"".join(parts)


@pytest.mark.parametrize("convert", [
    lambda a: a.astype(np.float64),
    lambda a: [float(v) for v in a],  # general path (np.asarray)
    lambda a: tuple(np.float32(v) for v in a),  # general path, numpy scalars
    lambda a: a.astype(np.float64)[::-1][::-1],  # strided-view round trip: same values
    lambda a: np.asfortranarray(a.astype(">f4")),  # non-native byte order float32
])
def test_fast_action_path_gives_the_bits_of_the_general_path(convert):
    ref, env = make_env(3), make_env(3)
    rng = np.random.default_rng(0)
    for _ in range(25):
        # out-of-range values exercise the clip; -0.0 its sign handling
        acts = {a: (rng.uniform(-1.6, 1.6, 2) * (rng.random() < 0.9)).astype(np.float32)
                for a in ref.agents}
        acts[ref.agents[0]][0] = -0.0
        out_ref = ref.step(acts)
        out = env.step({a: convert(v) for a, v in acts.items()})
        assert step_bytes(out) == step_bytes(out_ref)


def test_float16_and_integer_actions_read_exactly():
    ref, env = make_env(), make_env()
    for vals in ([0.5, -0.25], [1, -1], [3, 0]):  # exactly representable in float16
        out_ref = ref.step({a: np.array(vals, dtype=np.float64) for a in ref.agents})
        out = env.step({a: np.array(vals, dtype=np.float16 if isinstance(vals[0], float)
                                    else np.int64) for a in env.agents})
        assert step_bytes(out) == step_bytes(out_ref)
    np.testing.assert_array_equal(np.array(wf.fact(env.world, "torque", env.agents[0])),
                                  [env.agent_spec(env.agents[0]).tau_max, 0.0])


def test_non_finite_action_reported_after_every_shape_check():
    env = make_env(3)
    a0, a1, a2 = env.agents
    ok = np.zeros(2, dtype=np.float32)
    # a NaN on a0 and a wrong shape on a2: the shape error wins (as with the general path)
    with pytest.raises(ValueError, match=rf"actions\['{a2}'\]: shape \(3,\)"):
        env.step({a0: np.array([np.nan, 0.0], np.float32), a1: ok, a2: np.zeros(3)})
    # several non-finite agents: the first in possible_agents order is named
    with pytest.raises(ValueError, match=rf"actions\['{a1}'\]: .* contains NaN or inf"):
        env.step({a0: ok, a1: np.array([0.0, -np.inf]), a2: [np.nan, 0.0]})
    # nothing was stepped by the rejected calls
    assert env.world.step_count == 0


@pytest.mark.filterwarnings("ignore::PendingDeprecationWarning")
def test_ndarray_subclass_goes_through_the_general_path():
    env = make_env()
    acts = {a: np.zeros(2, dtype=np.float32) for a in env.agents}
    acts[env.agents[1]] = np.matrix([0.1, 0.2])  # shape (1, 2): rejected, not read as (2,)
    with pytest.raises(ValueError, match=r"shape \(1, 2\)"):
        env.step(acts)


@pytest.mark.parametrize("n_followers", [2, 7])
def test_outputs_kept_by_a_caller_never_change_and_agents_share_no_memory(n_followers):
    env = make_env(n_followers)
    rng = np.random.default_rng(1)
    kept = []
    for _ in range(4):
        acts = {a: rng.uniform(-1, 1, 2).astype(np.float32) for a in env.agents}
        obs, rewards, _, _, infos = env.step(acts)
        arrays = [*obs.values()] + [info[k] for info in infos.values() for k in ARRAY_INFOS]
        for i, x in enumerate(arrays):
            for y in arrays[i + 1:]:
                assert not np.shares_memory(x, y)
        for x, _ in kept:
            for y in arrays:
                assert not np.shares_memory(x, y)
        kept += [(x, x.copy()) for x in arrays]
        state = env.state()
        assert not any(np.shares_memory(state, x) for x, _ in kept)
    for x, snapshot in kept:
        np.testing.assert_array_equal(x, snapshot)


@pytest.mark.parametrize("n_followers", [2, 7])
def test_infos_arrays_match_the_world_accessors(n_followers):
    env = make_env(n_followers)
    _, _, _, _, infos = env.step({a: np.full(2, 0.3, np.float32) for a in env.agents})
    world = env.world
    for a, info in infos.items():
        np.testing.assert_array_equal(info["pose"], wf.pose(world, a))
        np.testing.assert_array_equal(info["leader_pose"], wf.pose(world, "leader"))
        np.testing.assert_array_equal(info["torque"], np.array(wf.fact(world, "torque", a)))
        np.testing.assert_allclose(info["wheel_velocity"], wf.wheels(world, a),
                                   rtol=1e-12, atol=1e-12)
        for k in ARRAY_INFOS:
            assert info[k].dtype == np.float64 and info[k].ndim == 1
        assert info["min_clearance"] == wf.fact(world, "clearance", a)
        assert info["collisions"] == sum(wf.fact(world, "contacts", a))
        assert info["nearest_obstacle"] == wf.fact(world, "nearest", a)


def test_nan_observation_raises_naming_the_agent_and_inf_is_clipped(monkeypatch):
    env = make_env(3)
    acts = {a: np.zeros(2, dtype=np.float32) for a in env.agents}
    real_scans = env.world.scans

    def scans_with(value, row):
        def scans():
            out = real_scans().copy()
            out[row, 2] = value
            return out
        return scans

    monkeypatch.setattr(env.world, "scans", scans_with(np.inf, 1))
    obs, *_ = env.step(acts)  # +inf is clipped into the bound, as np.clip would
    assert obs[env.agents[1]][env.obs_slices["ranges"]][2] == 1.0
    monkeypatch.setattr(env.world, "scans", scans_with(np.nan, 2))
    with pytest.raises(FloatingPointError, match=f"non-finite observation for '{env.agents[2]}'"):
        env.step(acts)
