"""The ``rllib:PATH`` policy (baselines/rllib_policy.py): plain torch, no Ray needed.

Payloads here are built from hand-made torch MLPs with :func:`actor_payload`, the function the
RLlib export uses; tests/test_rllib.py checks the export against a real RLModule.
"""

from __future__ import annotations

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from formation_marl.baselines.rllib_policy import (  # noqa: E402
    EXPORT_FILE,
    RLlibPolicy,
    actor_payload,
)

OBS = 5


def _mlp(seed=0, outputs=2, hidden=8):
    torch.manual_seed(seed)
    return torch.nn.Sequential(torch.nn.Linear(OBS, hidden), torch.nn.Tanh(),
                               torch.nn.Linear(hidden, outputs))


def _payload(seed=0, log_std=(-0.3, 0.2), low=(-1.0, -1.0), high=(1.0, 1.0)):
    free = log_std is not None
    return actor_payload(_mlp(seed, outputs=2 if free else 4), obs_shape=(OBS,),
                         action_low=np.array(low, np.float32),
                         action_high=np.array(high, np.float32),
                         log_std=torch.tensor(log_std) if free else None, log_std_clip=20.0)


def _obs(n=3, seed=1):
    rng = np.random.default_rng(seed)
    return {f"follower_{i}": rng.normal(size=OBS).astype(np.float32) * 3 for i in range(n)}


def test_deterministic_actions_are_rllibs_unsquashed_mean():
    net = _mlp()
    policy = RLlibPolicy(_payload())
    obs = _obs()
    act = policy.act(obs)
    batch = np.stack(list(obs.values()))
    with torch.no_grad():
        mean = net(torch.from_numpy(batch)).numpy()
    low, high = np.float32(-1.0), np.float32(1.0)
    want = np.clip(low + (mean + 1.0) * (high - low) / 2.0, low, high)  # RLlib unsquash_action
    for i, a in enumerate(obs):
        assert act[a].dtype == np.float32 and act[a].shape == (2,)
        np.testing.assert_array_equal(act[a], want[i])
    again = policy.act(obs)                                          # deterministic
    assert all(np.array_equal(act[a], again[a]) for a in obs)
    arr, _ = policy.predict(batch)                                  # SB3-style array API
    np.testing.assert_array_equal(arr, np.stack([act[a] for a in obs]))
    single, _ = policy.predict(batch[1])
    np.testing.assert_array_equal(single, act["follower_1"])


def test_unsquash_maps_to_the_action_bounds():
    policy = RLlibPolicy(_payload(low=(0.0, -2.0), high=(1.0, 2.0)))
    acts = np.stack(list(policy.act(_obs(50)).values()))
    assert np.all(acts[:, 0] >= 0.0) and np.all(acts[:, 0] <= 1.0)
    assert np.all(np.abs(acts[:, 1]) <= 2.0) and np.any(np.abs(acts[:, 1]) > 1.0)


def test_state_dependent_log_std_and_stochastic_mode_is_seeded():
    obs = _obs()
    for log_std in ((-0.3, 0.2), None):
        det = RLlibPolicy(_payload(log_std=log_std)).act(obs)
        sto = RLlibPolicy(_payload(log_std=log_std), deterministic=False)
        sto.reset(seed=4)
        a = sto.act(obs)
        sto.reset(seed=4)
        b = sto.act(obs)
        assert all(np.array_equal(a[k], b[k]) for k in obs)          # seeded
        assert any(not np.array_equal(a[k], det[k]) for k in obs)    # noisy
        sto.reset(seed=5)
        c = sto.act(obs)
        assert any(not np.array_equal(a[k], c[k]) for k in obs)


def test_loads_from_file_and_run_dir_and_answers_for_its_agents(tmp_path):
    torch.save(_payload(), tmp_path / EXPORT_FILE)
    from_dir = RLlibPolicy.load(tmp_path)
    from_file = RLlibPolicy.load(tmp_path / EXPORT_FILE, agents=["follower_2"])
    assert from_dir.path == tmp_path / EXPORT_FILE
    obs = _obs()
    assert list(from_file.act(obs)) == ["follower_2"]
    np.testing.assert_array_equal(from_file.act(obs)["follower_2"], from_dir.act(obs)["follower_2"])
    from formation_marl.baselines import Policy, make_policy

    assert isinstance(from_dir, Policy)
    via_spec = make_policy(f"rllib:{tmp_path}", None, ["follower_0"])
    assert isinstance(via_spec, RLlibPolicy) and via_spec.agents == ("follower_0",)


def test_bad_files_and_inputs_give_clear_errors(tmp_path):
    with pytest.raises(FileNotFoundError, match="does not exist"):
        RLlibPolicy.load(tmp_path / "nope")
    junk = tmp_path / "junk.pt"
    junk.write_bytes(b"not a torch file")
    with pytest.raises(ValueError, match="cannot read"):
        RLlibPolicy.load(junk)
    other = tmp_path / "other.pt"
    torch.save({"weights": torch.zeros(3)}, other)
    with pytest.raises(ValueError, match="is not a 'formation_marl.rllib_actor/1' file"):
        RLlibPolicy.load(other)
    empty = tmp_path / "empty_dir"
    empty.mkdir()
    with pytest.raises(ValueError, match="neither policy.pt nor an RLlib algorithm checkpoint"):
        RLlibPolicy.load(empty)
    bad = _payload()
    bad["layers"][-1][2] = 3
    with pytest.raises(ValueError, match="malformed"):
        RLlibPolicy(bad)
    policy = RLlibPolicy(_payload())
    with pytest.raises(ValueError, match="observation shape"):
        policy.act({"follower_0": np.zeros(3, np.float32)})
    with pytest.raises(ValueError, match=r"non-finite observation for \['follower_1'\]"):
        policy.act({"follower_0": np.zeros(OBS, np.float32),
                    "follower_1": np.full(OBS, np.nan, np.float32)})
    nan = _payload()
    nan["state_dict"]["2.bias"][:] = float("nan")
    with pytest.raises(ValueError, match="non-finite actions"):
        RLlibPolicy(nan).act(_obs())


def test_policy_spec_validation_accepts_rllib_paths():
    from formation_marl.commands.evaluate import check_policy_names

    check_policy_names(["rllib:runs/x", "ppo:runs/x/model.zip", "expert"], ["expert"])
    with pytest.raises(ValueError, match="'rllib:' needs a model path"):
        check_policy_names(["rllib:"], ["expert"])
    with pytest.raises(ValueError, match="rllib:PATH"):
        check_policy_names(["rllib"], ["expert"])
