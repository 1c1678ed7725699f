"""Deterministic episodes of a shared follower policy on several worlds at once.

Used for validation during training (best-model selection) and for quick acceptance checks.
The official per-episode scoring lives in :mod:`formation_marl.evaluation` (same definitions:
an episode is collision-free iff no follower touched anything; the distance RMS of a follower
is the root mean square of its ``distance_error`` over the episode's steps).

All episodes are stepped in lockstep so one policy call serves every live follower of every
episode (one batched forward instead of one per env step).

Best-model selection ranks by ONE scalar, :func:`episode_score` averaged over the validation
episodes: an episode scores ``min(1, rms_target / rms)`` if no follower touched anything and
0 otherwise (``rms``: the episode's distance RMS, mean over followers). It is 1 only for an
episode that is collision-free AND tracks within ``rms_target``; a collision costs the whole
episode; a follower that stays out of everyone's way but does not follow (standing still,
hanging back: several metres RMS) is collision-free yet scores ``rms_target / rms``, a small
fraction. So the score cannot be won by not moving, which ranking by collision-free rate
first could (docs/training.md, "Best-model selection").
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

__all__ = ["episode_score", "run_episodes", "summarize_episodes"]

PolicyFn = Callable[[np.ndarray], np.ndarray]


def run_episodes(policy_fn: PolicyFn, env_fn: Callable[[], Any], seeds: Sequence[int],
                 max_cycles: int | None = None) -> list[dict[str, Any]]:
    """Play one episode per seed (``reset(seed=s)``) with ``policy_fn`` for every follower.

    :param policy_fn: ``(n, obs_dim) float32 raw observations -> (n, 2) actions``.
    :param env_fn: factory of a fresh formation env (e.g. ``GeneratedWorlds(pool=None)``, where
        the seed names the world).
    :param max_cycles: stop after this many steps (``None``: the env ends the episode).
    :return: per episode ``{"seed", "steps", "collided", "collisions", "distance_rms"
        (per follower list; ``None`` if the env's infos have no ``distance_error``), "return"
        (mean over followers of the env's summed reward)}``.
    """
    envs = [env_fn() for _ in seeds]
    try:
        obs = []
        for env, s in zip(envs, seeds, strict=True):
            o, _ = env.reset(seed=int(s))
            obs.append(o)
        agents = [list(env.possible_agents) for env in envs]
        n = len(envs)
        live = [True] * n
        steps = [0] * n
        sq = [np.zeros(len(a)) for a in agents]
        hits = [np.zeros(len(a), dtype=np.int64) for a in agents]
        ret = [np.zeros(len(a)) for a in agents]
        has_errors = True  # False if the env reports no distance_error (not formation_v0)
        while any(live):
            idx = [i for i in range(n) if live[i]]
            batch = np.stack([obs[i][a] for i in idx for a in agents[i]])
            actions = np.asarray(policy_fn(batch), dtype=np.float32)
            k = 0
            for i in idx:
                act = {}
                for a in agents[i]:
                    act[a] = actions[k]
                    k += 1
                o, rewards, terms, truncs, infos = envs[i].step(act)
                obs[i] = o
                steps[i] += 1
                for j, a in enumerate(agents[i]):
                    info = infos.get(a, {})
                    e = info.get("distance_error")
                    if e is None:
                        has_errors = False
                    else:
                        sq[i][j] += float(e) * float(e)
                    hits[i][j] += bool(info.get("collision", False))
                    ret[i][j] += float(rewards[a])
                if not envs[i].agents or (max_cycles is not None and steps[i] >= max_cycles):
                    live[i] = False
    finally:
        for env in envs:
            env.close()
    out = []
    for i, s in enumerate(seeds):
        m = max(steps[i], 1)
        out.append({"seed": int(s), "steps": steps[i], "collided": bool(hits[i].sum() > 0),
                    "collisions": int(hits[i].sum()),
                    "distance_rms": np.sqrt(sq[i] / m).tolist() if has_errors else None,
                    "return": float(ret[i].mean())})
    return out


def episode_score(episode: dict[str, Any], rms_target: float) -> float:
    """Validation score of one episode of :func:`run_episodes` (module docstring): 0 if it
    collided, else ``min(1, rms_target / rms)`` with ``rms`` the mean over followers of the
    distance RMS (1 for an env without distance errors)."""
    if not rms_target > 0.0:
        raise ValueError(f"rms_target: {rms_target!r} must be > 0 (m)")
    if episode["collided"]:
        return 0.0
    if episode["distance_rms"] is None:
        return 1.0
    rms = float(np.mean(episode["distance_rms"]))
    return 1.0 if rms <= rms_target else rms_target / rms


def summarize_episodes(episodes: Sequence[dict[str, Any]],
                       rms_target: float | None = None) -> dict[str, Any]:
    """``collision_free`` (fraction of episodes), ``distance_rms`` (mean over episodes and
    followers; ``None`` without distance errors), ``mean_return``, ``mean_length``,
    ``episodes``; with ``rms_target`` (m) also ``score`` (mean :func:`episode_score`) and
    ``rms_target``."""
    if not episodes:
        raise ValueError("episodes: need at least one episode to summarize")
    rms = [np.mean(e["distance_rms"]) for e in episodes if e["distance_rms"] is not None]
    out = {"episodes": len(episodes),
           "collision_free": float(np.mean([not e["collided"] for e in episodes])),
           "distance_rms": float(np.mean(rms)) if rms else None,
           "mean_return": float(np.mean([e["return"] for e in episodes])),
           "mean_length": float(np.mean([e["steps"] for e in episodes]))}
    if rms_target is not None:
        out["score"] = float(np.mean([episode_score(e, rms_target) for e in episodes]))
        out["rms_target"] = float(rms_target)
    return out
