#!/usr/bin/env python3
"""A/B of two versions of the task layer on the same World facts, in one process.

    python scripts/task_ab.py OTHER/envs/task.py [--followers 2 4 8 16] [--obstacles 10]

Loads ``FormationTask`` from OTHER's ``envs/task.py`` beside this tree's, steps one bench
clutter world (zero torques, 30 steps), then checks that both give the same observations,
rewards and infos on that World and times ``FormationTask.step`` alone (CPU time, best of
interleaved rounds of 200 calls; the World is not stepped, so only the task is timed). The
ratio is what to read on a loaded machine; instruction counts (callgrind) are the
load-independent figure (docs/benchmarks.md).
"""

from __future__ import annotations

import argparse
import importlib.util
import time

import numpy as np

from formation_marl.commands.bench import clutter_scenario
from formation_marl.envs import formation_v0
from formation_marl.envs import task as this_task


def load_task(path: str):
    spec = importlib.util.spec_from_file_location("other_task", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def differences(a, b) -> list[str]:
    """Names of the outputs that differ between two tasks' last step."""
    (oa, ia), (ob, ib) = a, b
    out = [] if np.array_equal(oa, ob) else ["obs"]
    for k in ia[0]:
        for x, y in zip(ia, ib, strict=True):
            same = np.array_equal(x[k], y[k]) if isinstance(x[k], np.ndarray) else x[k] == y[k]
            if not same:
                out.append(k)
                break
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("other", help="the other tree's envs/task.py")
    parser.add_argument("--followers", type=int, nargs="+", default=[2, 4, 8, 16])
    parser.add_argument("--obstacles", type=int, default=10)
    parser.add_argument("--rounds", type=int, default=15)
    args = parser.parse_args(argv)
    other = load_task(args.other)
    zero_torque = np.zeros(2, dtype=np.float32)
    for F in args.followers:
        env = formation_v0.parallel_env(scenario=clutter_scenario(F, args.obstacles, 32, seed=0),
                                        max_cycles=100_000)
        env.reset(seed=0)
        for _ in range(30):
            env.step(dict.fromkeys(env.possible_agents, zero_torque))
        world = env.unwrapped.world
        tasks = {"other": other.FormationTask(env.unwrapped.scenario, env.unwrapped._specs),
                 "this": this_task.FormationTask(env.unwrapped.scenario, env.unwrapped._specs)}
        for t in tasks.values():
            t.reset(world)
        steps = {k: t.step(world) for k, t in tasks.items()}
        diff = differences(steps["other"], steps["this"])
        if tasks["other"].rewards != tasks["this"].rewards:
            diff.append("rewards")
        best = dict.fromkeys(tasks, float("inf"))
        for _ in range(args.rounds):
            for k, t in tasks.items():
                t0 = time.process_time()
                for _ in range(200):
                    t.step(world)
                best[k] = min(best[k], (time.process_time() - t0) / 200)
        print(f"followers {F:2d}: task.step other {best['other'] * 1e6:7.1f} us, this "
              f"{best['this'] * 1e6:7.1f} us, this/other {best['this'] / best['other']:.2f}; "
              f"outputs differ: {', '.join(diff) or 'none'}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
