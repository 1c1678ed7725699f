#!/usr/bin/env python3
"""Seeded episode hashes of formation_v0, to show a refactor left every episode bit-identical.

    python scripts/episode_hashes.py OUT.json [--cycles N]     # N steps per episode (default:
                                                                # each scenario's own length)
    python scripts/episode_hashes.py NEW.json --compare OLD.json

One SHA-256 per (scenario, policy, seed) over everything an episode returns: observations,
rewards, terminations, truncations, infos and ``env.state()`` after reset and every step.
Cases: every built-in scenario, ``random_clutter`` with ``resample_world``, and ``bench``'s
clutter worlds with 1-12 followers (plus one with sensor noise and one with comms loss and
disturbances); random and expert actions; seeds 0 and 1. Run it on the old and the new code
with the same package versions (hashes depend on pymunk / numpy builds), then ``--compare``;
exit status 1 when any case differs. 200 cycles take ~40 s of CPU, full episodes ~25 min.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
import time

import numpy as np

from formation_marl.baselines.base import RandomPolicy, make_policy
from formation_marl.envs import formation_v0
from formation_marl.sim.scenarios import list_scenarios

CLUTTER = ("clutter:1", "clutter:3", "clutter:7", "clutter:12", "clutter:3:noisy",
           "clutter:4:loss")


def feed(h, x) -> None:
    if isinstance(x, dict):
        for k in sorted(x):
            h.update(str(k).encode())
            feed(h, x[k])
    elif isinstance(x, np.ndarray):
        h.update(str(x.dtype).encode() + str(x.shape).encode() + x.tobytes())
    elif isinstance(x, (list, tuple)):
        for v in x:
            feed(h, v)
    else:
        h.update(repr(x).encode())


def scenario_of(name: str):
    if not name.startswith("clutter"):
        return name
    from formation_marl.commands.bench import clutter_scenario

    _, n, extra = (name.split(":") + [""])[:3]
    cfg = clutter_scenario(int(n), 10, 8, seed=0)
    if extra == "noisy":
        cfg = cfg.with_overrides(sensor=dict(noise_std=0.01, dropout_prob=0.05),
                                 seed_jitter=0.05)
    if extra == "loss":
        cfg = cfg.with_overrides(comms=dict(range_m=1.5, loss_start_s=1.0, loss_end_s=2.0,
                                            loss_followers=["follower_0"]),
                                 disturbance=dict(max_torque=2.0, kind="gaussian"))
    return cfg


def episode(name: str, policy: str, seed: int, cycles: int | None,
            resample: bool = False) -> tuple[str, int]:
    kw = {"scenario": scenario_of(name)}
    if cycles:
        kw["max_cycles"] = cycles
    if resample:
        kw["resample_world"] = True
    env = formation_v0.parallel_env(**kw)
    h = hashlib.sha256()
    obs, infos = env.reset(seed=seed)
    feed(h, obs)
    feed(h, infos)
    feed(h, env.state())
    pol = RandomPolicy(env.possible_agents) if policy == "random" else make_policy(
        policy, env, env.possible_agents)
    pol.reset(seed)
    n = 0
    while env.agents:
        out = env.step(pol.act(obs, infos))
        obs, infos = out[0], out[4]
        for d in out:
            feed(h, d)
        feed(h, env.state())
        n += 1
    return h.hexdigest(), n


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out")
    parser.add_argument("--cycles", type=int, default=None)
    parser.add_argument("--compare", default=None, help="an earlier OUT.json")
    args = parser.parse_args(argv)
    cases = [(s, False) for s in list_scenarios()] + [("random_clutter", True)] + [
        (c, False) for c in CLUTTER]
    res = {}
    for name, resample in cases:
        for policy in ("random", "expert"):
            for seed in (0, 1):
                t0 = time.perf_counter()
                key = f"{name}{'+resample' if resample else ''}/{policy}/{seed}"
                res[key] = episode(name, policy, seed, args.cycles, resample)
                print(key, *res[key], f"{time.perf_counter() - t0:.1f}s", flush=True)
    with open(args.out, "w", encoding="utf-8") as f:
        json.dump(res, f, indent=1, sort_keys=True)
    if args.compare is None:
        return 0
    with open(args.compare, encoding="utf-8") as f:
        old = {k: tuple(v) for k, v in json.load(f).items()}
    differ = sorted(k for k in old.keys() | res.keys() if old.get(k) != res.get(k))
    print(f"{len(res)} cases, {len(differ)} differ: {differ}")
    return 1 if differ else 0


if __name__ == "__main__":
    sys.exit(main())
