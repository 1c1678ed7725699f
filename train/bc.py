"""Imitation warm start: expert demonstrations, behaviour cloning of the PPO actor, DAgger.

``imitation`` 1.0.1 is not used: it pins ``stable-baselines3~=2.2.1`` and
``gymnasium~=0.29`` (pip reports ResolutionImpossible against this project's SB3 2.9 /
gymnasium 1.x), so this is a short torch loop over SB3's own policy object.

Pipeline (:func:`formation_marl.train.ppo.train` with ``imitation.enabled``):

1. :func:`collect_demonstrations` -- whole expert episodes (the ``expert`` policy of
   :mod:`formation_marl.baselines`, one team per episode) on the training env: raw
   observations, the expert's actions (clipped to ``[-1, 1]``), the training rewards and the
   episode boundaries of every follower.
2. :func:`init_normalization` -- VecNormalize's observation statistics from the demonstration
   observations and its return statistics from the demonstration rewards (the same running
   discounted-return update VecNormalize makes), so BC trains on the inputs PPO will see.
3. :func:`behaviour_clone` -- minibatch Adam on the mean squared error between the actor's
   deterministic action and the expert's.
4. :func:`fit_critic` -- the value head regressed on the demonstrations' normalised discounted
   returns, so the first PPO updates start from sensible advantages instead of a constant
   critic that would drag the cloned actor away.
5. the actor's ``log_std`` is set to ``imitation.log_std`` (narrow exploration around the
   cloned behaviour); then PPO fine-tunes.

:func:`dagger` adds rounds of DAgger (Ross et al. 2011): the current policy drives, the expert
labels every visited observation (the expert still sees every step, so its internal state
follows the episode), and the actor is re-cloned on the aggregate.
Every demonstration and DAgger step counts towards the run's environment budget.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = ["CRITIC_PREFIXES", "Demonstrations", "actor_parameters", "behaviour_clone",
           "collect_demonstrations", "critic_parameters", "dagger", "discounted_returns",
           "fit_critic", "init_normalization"]


@dataclass
class Demonstrations:
    """Flat arrays over agent steps; ``episode_ends[k]`` is True on a follower's last step.

    ``trajectories`` lists ``(start, stop)`` row ranges, one per (episode, follower), in the
    order rows were stored (each follower's steps are contiguous)."""

    observations: np.ndarray          # (N, D) float32, raw (unnormalised)
    actions: np.ndarray               # (N, 2) float32 in [-1, 1]
    rewards: np.ndarray               # (N,) float32 training rewards
    terminated: np.ndarray            # (N,) bool: the episode terminated (not truncated) here
    trajectories: list[tuple[int, int]] = field(default_factory=list)

    @property
    def n_steps(self) -> int:
        return int(len(self.observations))

    def extend(self, other: Demonstrations) -> Demonstrations:
        off = self.n_steps
        return Demonstrations(
            np.concatenate([self.observations, other.observations]),
            np.concatenate([self.actions, other.actions]),
            np.concatenate([self.rewards, other.rewards]),
            np.concatenate([self.terminated, other.terminated]),
            self.trajectories + [(a + off, b + off) for a, b in other.trajectories])


def collect_demonstrations(env_fn: Callable[[], Any], seeds: Sequence[int],
                           expert: str = "expert", *,
                           reward_fn: Callable[[float, dict, bool], float] | None = None,
                           driver: Callable[[np.ndarray], np.ndarray] | None = None,
                           policy_factory: Callable | None = None) -> Demonstrations:
    """Expert-labelled episodes, one per seed, on ``env_fn()``.

    :param reward_fn: ``(env reward, env info, terminated) -> training reward`` (default: the
        env's reward; :class:`~formation_marl.train.wrappers.TrainingReward` in training).
    :param driver: ``None`` -- the expert drives (demonstrations); otherwise a function
        ``(n_followers, D) raw observations -> actions`` that drives while the expert only
        labels (DAgger).
    :param policy_factory: ``(name, env, agents) -> policy`` (default ``make_policy``).
    """
    if policy_factory is None:
        from formation_marl.baselines import make_policy as policy_factory
    env = env_fn()
    obs_rows, act_rows, rew_rows, term_rows, trajs = [], [], [], [], []
    try:
        for seed in seeds:
            obs, infos = env.reset(seed=int(seed))
            agents = list(env.possible_agents)
            teacher = policy_factory(expert, env, agents)
            teacher.reset(int(seed))
            per = {a: ([], [], [], []) for a in agents}
            while env.agents:
                label = teacher.act(obs, infos)
                raw = np.stack([np.asarray(obs[a], dtype=np.float32) for a in agents])
                labels = np.stack([np.clip(np.asarray(label[a], dtype=np.float32), -1, 1)
                                   for a in agents])
                executed = labels if driver is None else np.asarray(driver(raw), np.float32)
                obs, rewards, terms, truncs, infos = env.step(
                    {a: executed[j] for j, a in enumerate(agents)})
                for j, a in enumerate(agents):
                    o, u, r, t = per[a]
                    term = bool(terms[a])
                    o.append(raw[j])
                    u.append(labels[j])
                    r.append(float(rewards[a]) if reward_fn is None
                             else reward_fn(float(rewards[a]), infos.get(a, {}), term))
                    t.append(term)
            for a in agents:
                o, u, r, t = per[a]
                start = sum(len(x) for x in obs_rows)
                obs_rows.append(np.asarray(o, np.float32))
                act_rows.append(np.asarray(u, np.float32))
                rew_rows.append(np.asarray(r, np.float32))
                term_rows.append(np.asarray(t, bool))
                trajs.append((start, start + len(o)))
    finally:
        env.close()
    return Demonstrations(np.concatenate(obs_rows), np.concatenate(act_rows),
                          np.concatenate(rew_rows), np.concatenate(term_rows), trajs)


def discounted_returns(rewards: np.ndarray, gamma: float) -> np.ndarray:
    """``G_t = r_t + gamma G_{t+1}`` over one trajectory (no bootstrap after the last step)."""
    out = np.zeros(len(rewards), dtype=np.float64)
    g = 0.0
    for t in range(len(rewards) - 1, -1, -1):
        g = float(rewards[t]) + gamma * g
        out[t] = g
    return out


def init_normalization(vecnormalize: Any, demos: Demonstrations) -> None:
    """Seed ``vecnormalize``'s running statistics from the demonstrations (module docstring):
    observations as a batch, returns with VecNormalize's own update rule (one discounted-return
    accumulator per follower trajectory, updated step by step)."""
    if vecnormalize.norm_obs:
        vecnormalize.obs_rms.update(demos.observations.astype(np.float64))
    if vecnormalize.norm_reward:
        trajs = demos.trajectories
        length = max(b - a for a, b in trajs)
        acc = np.zeros(len(trajs))
        for t in range(length):
            live = [k for k, (a, b) in enumerate(trajs) if a + t < b]
            r = np.array([demos.rewards[trajs[k][0] + t] for k in live], dtype=np.float64)
            acc[live] = acc[live] * vecnormalize.gamma + r
            vecnormalize.ret_rms.update(acc[live])


def _normalized(vecnormalize: Any, obs: np.ndarray) -> np.ndarray:
    return vecnormalize.normalize_obs(obs) if vecnormalize is not None else obs


def _fit(policy: Any, params: list, loss_fn: Callable[[Any], Any], n: int, *, epochs: int,
         batch_size: int, learning_rate: float, seed: int) -> list[float]:
    """Minibatch Adam on ``params`` of ``loss_fn(row indices)``; mean loss of every epoch."""
    import torch

    opt = torch.optim.Adam(params, lr=learning_rate)
    gen = torch.Generator().manual_seed(int(seed))
    losses = []
    policy.set_training_mode(True)
    for _ in range(epochs):
        perm = torch.randperm(n, generator=gen)
        total = 0.0
        for start in range(0, n, batch_size):
            idx = perm[start:start + batch_size]
            loss = loss_fn(idx)
            opt.zero_grad()
            loss.backward()
            opt.step()
            total += float(loss.detach()) * len(idx)
        losses.append(total / n)
    policy.set_training_mode(False)
    return losses


#: parameter-name prefixes of the critic in SB3's ActorCriticPolicy (everything else is the
#: actor: its MLP, ``action_net`` and ``log_std``)
CRITIC_PREFIXES = ("value_net", "mlp_extractor.value_net")


def actor_parameters(policy: Any, *, log_std: bool = True) -> list:
    """The actor's parameters of an SB3 ActorCriticPolicy (``log_std`` optional)."""
    skip = CRITIC_PREFIXES if log_std else (*CRITIC_PREFIXES, "log_std")
    return [p for n, p in policy.named_parameters() if not n.startswith(skip)]


def critic_parameters(policy: Any) -> list:
    """The critic's parameters of an SB3 ActorCriticPolicy."""
    return [p for n, p in policy.named_parameters() if n.startswith(CRITIC_PREFIXES)]


def behaviour_clone(policy: Any, observations: np.ndarray, actions: np.ndarray, *,
                    epochs: int, batch_size: int, learning_rate: float,
                    seed: int = 0) -> list[float]:
    """Fit the actor's deterministic action to ``actions`` (MSE, Adam; actor parameters
    only); observations already normalised as the policy will see them. Returns the mean loss
    of every epoch."""
    import torch

    obs_t = torch.as_tensor(np.asarray(observations, np.float32))
    act_t = torch.as_tensor(np.asarray(actions, np.float32))
    params = actor_parameters(policy, log_std=False)

    def loss(idx):
        return torch.mean((policy.get_distribution(obs_t[idx]).mode() - act_t[idx]) ** 2)

    return _fit(policy, params, loss, len(obs_t), epochs=epochs, batch_size=batch_size,
                learning_rate=learning_rate, seed=seed)


def fit_critic(policy: Any, observations: np.ndarray, targets: np.ndarray, *, epochs: int,
               batch_size: int, learning_rate: float, seed: int = 0) -> list[float]:
    """Regress the value head on ``targets`` (MSE, Adam; critic parameters only)."""
    import torch

    obs_t = torch.as_tensor(np.asarray(observations, np.float32))
    y = torch.as_tensor(np.asarray(targets, np.float32))
    params = critic_parameters(policy)

    def loss(idx):
        return torch.mean((policy.predict_values(obs_t[idx]).flatten() - y[idx]) ** 2)

    return _fit(policy, params, loss, len(obs_t), epochs=epochs, batch_size=batch_size,
                learning_rate=learning_rate, seed=seed + 1)


def critic_targets(vecnormalize: Any, demos: Demonstrations, gamma: float) -> np.ndarray:
    """Discounted returns of the demonstrations' rewards as VecNormalize scales them."""
    rewards = demos.rewards.astype(np.float64)
    if vecnormalize is not None and vecnormalize.norm_reward:
        rewards = vecnormalize.normalize_reward(rewards)
    out = np.zeros(demos.n_steps)
    for a, b in demos.trajectories:
        out[a:b] = discounted_returns(rewards[a:b], gamma)
    return out


def warm_start(policy: Any, vecnormalize: Any, demos: Demonstrations, *, gamma: float,
               epochs: int, critic_epochs: int, batch_size: int, learning_rate: float,
               log_std: float | None, seed: int) -> dict[str, Any]:
    """Steps 3-5 of the module docstring on ``demos`` (normalisation already set)."""
    import torch

    obs = _normalized(vecnormalize, demos.observations)
    bc = behaviour_clone(policy, obs, demos.actions, epochs=epochs, batch_size=batch_size,
                         learning_rate=learning_rate, seed=seed)
    vf = []
    if critic_epochs:
        vf = fit_critic(policy, obs, critic_targets(vecnormalize, demos, gamma),
                        epochs=critic_epochs, batch_size=batch_size,
                        learning_rate=learning_rate, seed=seed)
    if log_std is not None and hasattr(policy, "log_std"):
        with torch.no_grad():
            policy.log_std.fill_(float(log_std))
    return {"bc_loss": bc, "critic_loss": vf}


def dagger(policy: Any, vecnormalize: Any, demos: Demonstrations, env_fn: Callable[[], Any],
           seeds_per_round: Sequence[Sequence[int]], expert: str, *, reward_fn=None,
           epochs: int, batch_size: int, learning_rate: float, seed: int,
           policy_factory: Callable | None = None) -> tuple[Demonstrations, list[dict]]:
    """DAgger rounds after :func:`behaviour_clone` (module docstring); returns the aggregate
    data set and one record per round (``steps``, ``bc_loss``)."""
    import torch

    def drive(raw: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            obs = torch.as_tensor(_normalized(vecnormalize, raw))
            return policy.get_distribution(obs).mode().numpy().clip(-1.0, 1.0)

    rounds = []
    for k, seeds in enumerate(seeds_per_round):
        new = collect_demonstrations(env_fn, seeds, expert, reward_fn=reward_fn, driver=drive,
                                     policy_factory=policy_factory)
        demos = demos.extend(new)
        loss = behaviour_clone(policy, _normalized(vecnormalize, demos.observations),
                               demos.actions, epochs=epochs, batch_size=batch_size,
                               learning_rate=learning_rate, seed=seed + 17 * (k + 1))
        rounds.append({"round": k + 1, "steps": new.n_steps, "bc_loss": loss[-1]})
    return demos, rounds
