"""PPO training throughput: formation_v0 (this project) against SB3 + SuperSuit on PettingZoo's
waterworld_v4, timed side by side on the same machine (issue #12).

Both sides run SB3 PPO with the SAME hyperparameters (the ``--config`` training config's
``n_steps``, ``batch_size``, ``n_epochs``, ``net_arch``, number of slots), one torch thread,
one process, for ``--steps`` agent steps, and report SB3's fps: agent steps / wall time of
``model.learn`` (rollouts + updates). Rounds alternate (waterworld, formation, waterworld,
...) so that the machine's drifting speed hits both alike; the ratio of each round and their
range are printed, with /proc/loadavg.

The waterworld side needs another interpreter (PettingZoo 1.24 with sisl, pymunk 6, SuperSuit,
stable-baselines3, torch), e.g.::

    python3 -m venv ww-sb3 && ww-sb3/bin/pip install torch==2.13.0 && \\
        ww-sb3/bin/pip install "pettingzoo==1.24.3" "pymunk<7" "numpy<2" scipy supersuit \\
        stable-baselines3
    python scripts/bench_train.py --waterworld ww-sb3/bin/python --steps 65536 --rounds 3

``--n-workers N`` additionally times formation_v0 with N env worker processes.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

WATERWORLD_PPO = r"""
import json, sys, time
import torch
torch.set_num_threads(1)
import supersuit as ss
from pettingzoo.sisl import waterworld_v4
from stable_baselines3 import PPO
steps, copies, n_steps, batch, epochs, arch = json.loads(sys.argv[1])
env = waterworld_v4.parallel_env()
env.reset(seed=0)
env = ss.pettingzoo_env_to_vec_env_v1(env)
env = ss.concat_vec_envs_v1(env, copies, num_cpus=0, base_class="stable_baselines3")
model = PPO("MlpPolicy", env, n_steps=n_steps, batch_size=batch, n_epochs=epochs,
            policy_kwargs={"net_arch": arch}, device="cpu", verbose=0)
t = time.perf_counter()
model.learn(total_timesteps=steps)
dt = time.perf_counter() - t
print(json.dumps({"fps": model.num_timesteps / dt, "steps": model.num_timesteps,
                  "slots": env.num_envs, "seconds": dt}))
"""

FORMATION_PPO = r"""
import json, sys, tempfile
from formation_marl.train.config import load_train_config, with_overrides
from formation_marl.train.ppo import train
cfg_name, steps, workers, out = json.loads(sys.argv[1])
cfg = with_overrides(load_train_config(cfg_name), total_timesteps=steps, n_workers=workers,
                     checkpoint_every=0, tensorboard=False, eval_episodes=0,
                     progress_bar=False, validation={"episodes": 0})
if __name__ == "__main__":
    train(cfg, out)
    run = json.load(open(out + "/run.json"))
    print(json.dumps({"fps": run["fps"], "steps": run["trained_timesteps"],
                      "slots": run["n_slots"], "seconds": run["learn_time_s"]}))
"""


def _run(cmd: list[str]) -> dict:
    proc = subprocess.run(cmd, capture_output=True, text=True, env={**os.environ,
                                                                    "OMP_NUM_THREADS": "1"})
    if proc.returncode != 0:
        raise SystemExit(f"benchmark child failed ({' '.join(cmd[:2])} ...):\n{proc.stderr}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--waterworld", metavar="PYTHON", required=True,
                   help="interpreter with PettingZoo 1.24 (sisl), SuperSuit, SB3, torch")
    p.add_argument("--config", default="ppo_clutter", help="formation training config")
    p.add_argument("--steps", type=int, default=65_536, help="agent steps per timed run")
    p.add_argument("--rounds", type=int, default=3)
    p.add_argument("--n-workers", type=int, default=0, metavar="N",
                   help="also time formation_v0 with N env worker processes")
    args = p.parse_args(argv)
    from formation_marl.train.config import load_train_config

    cfg = load_train_config(args.config)
    probe = __import__("formation_marl.train.ppo", fromlist=["make_env_fn"]).make_env_fn(cfg)()
    n_followers = len(probe.possible_agents)
    probe.close()
    slots = cfg.n_envs * n_followers
    # waterworld_v4 has 2 pursuers: as many copies as give the same number of slots
    ww_copies = max(slots // 2, 1)
    print(f"PPO n_steps={cfg.n_steps} batch={cfg.batch_size} epochs={cfg.n_epochs} "
          f"net={list(cfg.net_arch)}; formation_v0 {args.config}: {cfg.n_envs} copies x "
          f"{n_followers} followers = {slots} slots; waterworld_v4: {ww_copies} copies x 2 "
          f"pursuers; {args.steps} agent steps per run, 1 torch thread", flush=True)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(args.rounds):
            load = os.getloadavg()
            ww = _run([args.waterworld, "-c", WATERWORLD_PPO, json.dumps(
                [args.steps, ww_copies, cfg.n_steps, cfg.batch_size, cfg.n_epochs,
                 list(cfg.net_arch)])])
            fm = _run([sys.executable, "-c", FORMATION_PPO, json.dumps(
                [args.config, args.steps, 1, f"{tmp}/r{k}"])])
            row = {"round": k, "loadavg": [round(x, 2) for x in load],
                   "waterworld_fps": round(ww["fps"]), "formation_fps": round(fm["fps"]),
                   "ratio": fm["fps"] / ww["fps"]}
            if args.n_workers > 1:
                mw = _run([sys.executable, "-c", FORMATION_PPO, json.dumps(
                    [args.config, args.steps, args.n_workers, f"{tmp}/w{k}"])])
                row["formation_fps_workers"] = round(mw["fps"])
            rows.append(row)
            print(json.dumps(row), flush=True)
    ratios = sorted(r["ratio"] for r in rows)
    print(f"formation_v0 / waterworld_v4 SB3 PPO fps: min {ratios[0]:.2f}x, median "
          f"{ratios[len(ratios) // 2]:.2f}x, max {ratios[-1]:.2f}x over {len(rows)} rounds "
          f"(target >= 3x); {time.strftime('%Y-%m-%d %H:%M')}")
    if args.n_workers > 1:
        gain = sorted(r["formation_fps_workers"] / r["formation_fps"] for r in rows)
        print(f"--n-workers {args.n_workers} / 1: min {gain[0]:.2f}x, max {gain[-1]:.2f}x")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
