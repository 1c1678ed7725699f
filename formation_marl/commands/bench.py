"""``formation-marl bench``: env throughput against the bare physics floor.

For every (followers, obstacles) cell of the grid (default 2/4/8/16 followers x 10/50/200
obstacles, 32 rays, ``random_clutter`` worlds) it times, with zero torques:

Worlds: :func:`clutter_scenario` (``random_clutter`` topped up with scattered static circles,
since its rejection sampler cannot place 200 obstacles on the followers' paths).

* ``env``: ``formation_v0`` parallel ``step`` (actions checked, World stepped, observations,
  rewards and infos built);
* ``world``: the same :class:`~formation_marl.sim.world.World` calls with no env around them
  (``World.step`` + ``World.scans``);
* ``world+q``: ``world`` plus the World facts the env reads per step (``World.states``: poses,
  velocities; ``World.readout``: comms, torques, clearance, contacts): the env's cost minus its
  own adapter code;
* ``pymunk``: the bare floor of issue #3, the same pymunk substeps (``space.step(h)`` x
  ``substeps``) and the same ray queries (``segment_query_first`` for every ray of every
  follower) through pymunk's API, with no Python physics around;
* ``min``: the least pymunk work the env's step needs: the same substeps (``cpSpaceStep``) and
  only the rays the range finder's prefilter keeps (computed once: the followers of the floor
  world stay put), as direct C calls (:mod:`formation_marl.sim.fastcalls`). ``env / min`` is
  the share of the step spent outside pymunk's C code.

It prints env-steps/s, agent-steps/s (= env-steps/s x followers) and the ratios
``env / world+q`` (the adapter's own overhead), ``env / world``, ``env / pymunk`` and
``env / min`` of the time per step. Timing interleaves the loops and keeps the fastest round of
each (the reference machine's speed drifts by tens of percent within a minute: compare the
ratios, which are measured side by side, rather than absolute numbers from different runs).
``--quick`` runs a small grid briefly.

``--waterworld PYTHON`` measures the issue's reference in the same run: PettingZoo's
``waterworld_v4`` (sisl; 2 pursuers, 30 sensors, zero actions), which PettingZoo 1.28 no longer
ships, run by another interpreter ``PYTHON`` whose environment has it (docs/benchmarks.md shows
how to make one). It is timed right before every cell, the same way (fastest round), and each
cell shows its agent-steps/s as a multiple of that; the targets line then also counts the cells
at >= 5x waterworld_v4. The machine's speed drifts, so this ratio, not the absolute rate, is
the comparable figure across runs.

``--workers N`` adds a second table for the same cells: the aggregate agent-steps/s of the
training VecEnv stepping zero actions over ``--copies`` env copies (default ``2 N``), in-process
(:class:`~formation_marl.train.vec_env.ParallelEnvVecEnv`, one core) against
:class:`~formation_marl.train.subproc_vec_env.SubprocParallelVecEnv` with ``N`` worker
processes, and the speed-up. Worker start-up is not timed.
"""

from __future__ import annotations

import argparse
import math
import subprocess
import time

#: Issue #3 targets: 5x waterworld_v4's ~2,000 agent-steps/s, env within 1.5x of the floor.
TARGET_AGENT_STEPS = 10_000
TARGET_WATERWORLD_RATIO = 5.0
TARGET_FLOOR_RATIO = 1.5

#: ``--waterworld``: the reference timing, run as ``PYTHON -c`` (PettingZoo <= 1.24 with sisl):
#: the default waterworld_v4 parallel env, zero actions, fastest of ``rounds`` rounds of
#: ``steps`` steps after a warm-up; prints its agent-steps/s on the last line.
WATERWORLD_SCRIPT = """
import sys, time
try:
    import numpy as np
    from pettingzoo.sisl import waterworld_v4
except Exception as exc:
    print(f"IMPORT-ERROR {type(exc).__name__}: {exc}")
    sys.exit(3)
rounds, steps = int(sys.argv[1]), int(sys.argv[2])
env = waterworld_v4.parallel_env()
env.reset(seed=0)
zero = {a: np.zeros(2, dtype=np.float32) for a in env.possible_agents}
best = float("inf")
for k in range(rounds + 1):
    t0 = time.perf_counter()
    for _ in range(steps):
        if not env.agents:
            env.reset(seed=0)
        env.step(zero)
    if k:  # round 0 warms up
        best = min(best, (time.perf_counter() - t0) / steps)
print("AGENT-STEPS-PER-S", len(env.possible_agents) / best)
"""

DEFAULT_FOLLOWERS = (2, 4, 8, 16)
DEFAULT_OBSTACLES = (10, 50, 200)
QUICK_FOLLOWERS = (2, 8)
QUICK_OBSTACLES = (10, 200)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--quick", action="store_true",
                        help="small grid (2/8 followers x 10/200 obstacles), short timing")
    parser.add_argument("--followers", type=int, nargs="+", default=None,
                        help=f"follower counts (default {' '.join(map(str, DEFAULT_FOLLOWERS))})")
    parser.add_argument("--obstacles", type=int, nargs="+", default=None,
                        help=f"obstacle counts (default {' '.join(map(str, DEFAULT_OBSTACLES))})")
    parser.add_argument("--rays", type=int, default=32, help="range-finder rays (default 32)")
    parser.add_argument("--steps", type=int, default=None,
                        help="timed steps per cell (default 300, --quick 100)")
    parser.add_argument("--seed", type=int, default=0, help="random_clutter / reset seed")
    parser.add_argument("--workers", type=int, default=None,
                        help="also time the training VecEnv with this many worker processes "
                             "against in-process (second table)")
    parser.add_argument("--waterworld", metavar="PYTHON", default=None,
                        help="Python interpreter with PettingZoo <= 1.24 (sisl waterworld_v4): "
                             "time it before every cell and show agent-steps/s as a multiple "
                             "of it (docs/benchmarks.md)")
    parser.add_argument("--copies", type=int, default=None,
                        help="env copies of the --workers table (default 2 x --workers)")


#: random_clutter's rejection sampler places at most about this many obstacles per world.
_CLUTTER_STATIC, _CLUTTER_MOVING = 40, 8


def clutter_scenario(n_followers: int, n_obstacles: int, n_rays: int, seed: int = 0):
    """A walled ``random_clutter`` world with exactly ``n_obstacles`` obstacles.

    ``random_clutter`` places up to 40 static + 8 moving obstacles on the followers' paths
    (20 % of the count moving); the rest are static circles (radius 0.05-0.15 m) scattered
    uniformly inside the walls, kept clear of the leader's path and of every robot's start.
    """
    import dataclasses

    import numpy as np

    from formation_marl.sim.config import ObstacleConfig
    from formation_marl.sim.scenarios import nominal_paths, random_clutter

    n_moving = min(n_obstacles // 5, _CLUTTER_MOVING)
    n_static = min(n_obstacles - n_moving, _CLUTTER_STATIC)
    cfg = random_clutter(seed=seed, n_followers=n_followers, n_static=n_static,
                         n_moving=n_moving, size_range=(0.05, 0.15), difficulty=0.3,
                         horizon_s=40.0)
    extra = n_obstacles - len(cfg.obstacles)
    if extra > 0:
        rng = np.random.default_rng(seed + 7919)
        xmin, xmax, ymin, ymax = cfg.arena.bounds
        times = np.linspace(0.0, cfg.max_cycles * cfg.control_dt, 200)
        paths = nominal_paths(cfg, times)
        lead = paths["leader"][:, :2]
        starts = np.array([paths[n][0, :2] for n in paths])
        body = cfg.robot.body_radius
        r_p = max(f.r_p for f in cfg.followers)
        added: list = []
        centres = [o.centre() for o in cfg.obstacles if not o.is_moving]
        for _ in range(100 * extra):
            if len(added) == extra:
                break
            radius = float(rng.uniform(0.05, 0.15))
            c = np.array([rng.uniform(xmin + 0.3, xmax - 0.3), rng.uniform(ymin + 0.3, ymax - 0.3)])
            if np.min(np.hypot(*(lead - c).T)) < radius + body + 0.5:
                continue
            if np.min(np.hypot(*(starts - c).T)) < radius + body + r_p:
                continue
            if centres and np.min(np.hypot(*(np.array(centres) - c).T)) < radius + 0.35:
                continue
            centres.append(c)
            added.append(ObstacleConfig(shape="circle", position=(float(c[0]), float(c[1])),
                                        radius=radius, label="bench clutter"))
        if len(added) < extra:
            raise ValueError(f"bench: could only place {len(cfg.obstacles) + len(added)} of "
                             f"{n_obstacles} obstacles")
        cfg = dataclasses.replace(cfg, obstacles=cfg.obstacles + tuple(added))
    return cfg.with_overrides(**{"sensor.n_rays": n_rays})


#: a timed loop is trusted when the median of its rounds is within this factor of the fastest
#: (the fastest round is what is reported; a larger spread means the machine's load changed
#: during the cell, so two loops' fastest rounds may come from different load and their ratio
#: is not a measurement)
MAX_ROUND_SPREAD = 1.3
#: printed instead of a floor ratio that cannot be trusted (see :func:`floor_verdict`)
UNTRUSTED = "n/a*"


def _time_rounds(fns: dict, steps: int, reps: int = 10, warmup: int = 5) -> dict:
    """Seconds per call of each function in each of ``reps`` rounds (``name -> list``); every
    round times ``steps // reps`` calls of every function in turn (interleaved, so all
    functions see the same load)."""
    for fn in fns.values():
        for _ in range(warmup):
            fn()
    chunk = max(1, steps // reps)
    rounds: dict = {name: [] for name in fns}
    for _ in range(reps):
        for name, fn in fns.items():
            t0 = time.perf_counter()
            for _ in range(chunk):
                fn()
            rounds[name].append((time.perf_counter() - t0) / chunk)
    return rounds


def round_spread(rounds) -> float:
    """Median over fastest round time (1.0 = every round as fast as the best)."""
    ordered = sorted(rounds)
    n = len(ordered)
    median = ordered[n // 2] if n % 2 else 0.5 * (ordered[n // 2 - 1] + ordered[n // 2])
    return median / ordered[0]


def _time_interleaved(fns: dict, steps: int, reps: int = 10, warmup: int = 5) -> dict:
    """Seconds per call of each function: the minimum over the rounds of :func:`_time_rounds`
    (robust to other load on the machine)."""
    return {name: min(r) for name, r in _time_rounds(fns, steps, reps, warmup).items()}


def floor_verdict(cell: dict, max_spread: float = MAX_ROUND_SPREAD) -> str | None:
    """Why the cell's floor ratios (``env/pymunk``, ``env/min``) cannot be trusted, or None.

    Untrustworthy when the rounds of the env or of a floor loop spread by more than
    ``max_spread`` (median / fastest: the load changed during the cell), or when the env looks
    faster than ``min``, which does a strict subset of the env's pymunk work."""
    spreads = cell.get("round_spread", {})
    loose = {k: v for k, v in spreads.items() if k in ("env", "pymunk", "min")
             and v > max_spread}
    if loose:
        worst = max(loose, key=loose.get)
        return (f"the timing rounds of {', '.join(sorted(loose))} spread up to "
                f"{loose[worst]:.2f}x (median / fastest; limit {max_spread:g}x)")
    if cell.get("env_over_min", math.inf) < 1.0:
        return (f"env/min {cell['env_over_min']:.2f} < 1: the env cannot be faster than a "
                "subset of its own pymunk work")
    return None


def waterworld_agent_steps(python: str, steps: int = 100, rounds: int = 5,
                           timeout_s: float = 300.0) -> float:
    """Agent-steps/s of PettingZoo's ``waterworld_v4`` (:data:`WATERWORLD_SCRIPT`) run by the
    interpreter ``python`` now. Raises ``ValueError`` naming ``--waterworld`` when it cannot
    be run or has no ``pettingzoo.sisl.waterworld_v4``."""
    try:
        proc = subprocess.run([python, "-c", WATERWORLD_SCRIPT, str(rounds), str(steps)],
                              capture_output=True, text=True, timeout=timeout_s, check=False)
    except (OSError, subprocess.SubprocessError) as exc:
        raise ValueError(f"--waterworld: cannot run {python!r}: {exc}") from None
    lines = proc.stdout.strip().splitlines()
    last = lines[-1] if lines else ""
    if last.startswith("IMPORT-ERROR"):
        raise ValueError(f"--waterworld: {python!r} has no pettingzoo.sisl.waterworld_v4 "
                         f"({last[len('IMPORT-ERROR '):]}); it needs PettingZoo <= 1.24 with "
                         f"pymunk 6 and numpy < 2 (docs/benchmarks.md)")
    try:
        tag, value = last.split()
        rate = float(value)
        if tag != "AGENT-STEPS-PER-S" or not (math.isfinite(rate) and rate > 0.0):
            raise ValueError
    except ValueError:
        tail = (proc.stderr.strip().splitlines() or ["no output"])[-1]
        raise ValueError(f"--waterworld: {python!r} did not report a rate (exit status "
                         f"{proc.returncode}: {tail})") from None
    return rate


def bench_cell(n_followers: int, n_obstacles: int, n_rays: int = 32, steps: int = 300,
               seed: int = 0) -> dict:
    """Seconds per step of env, world and pymunk floor for one grid cell (see module doc)."""
    import numpy as np
    import pymunk

    from formation_marl.envs.formation_env import FormationEnv
    from formation_marl.sim.world import World

    cfg = clutter_scenario(n_followers, n_obstacles, n_rays, seed)
    n_obs_actual = len(cfg.obstacles)
    cfg = cfg.with_overrides(max_cycles=max(cfg.max_cycles, steps + 100))

    env = FormationEnv(scenario=cfg)
    env.reset(seed=seed)
    zero = {a: np.zeros(2, dtype=np.float32) for a in env.possible_agents}

    world = World(cfg, np.random.default_rng(seed))
    names = world.followers
    ztau = {n: (0.0, 0.0) for n in names}  # the env passes Python float pairs

    def world_step():
        world.step(ztau)
        world.scans()

    qworld = World(cfg, np.random.default_rng(seed))

    def world_queries_step():
        qworld.step(ztau)
        qworld.states()
        qworld.readout()
        qworld.scans()

    floor_world = World(cfg, np.random.default_rng(seed))
    space = floor_world.physics.space
    h = cfg.control_dt / cfg.substeps
    substeps = cfg.substeps
    floor_followers = floor_world.physics.robots[1:]  # the floor needs the bodies
    bodies = [rb.body for rb in floor_followers]
    filters = [pymunk.ShapeFilter(group=rb.group) for rb in floor_followers]
    angles = np.asarray(floor_world.ray_angles, dtype=float)
    R = float(cfg.sensor.max_range)

    def pymunk_step():
        for _ in range(substeps):
            space.step(h)
        query = space.segment_query_first
        for body, filt in zip(bodies, filters, strict=True):
            x, y = body.position
            a = body.angle + angles
            ex, ey = x + R * np.cos(a), y + R * np.sin(a)
            for i in range(len(angles)):
                query((x, y), (float(ex[i]), float(ey[i])), 0.0, filt)

    from formation_marl.sim.fastcalls import CALLS

    min_world = World(cfg, np.random.default_rng(seed))
    min_space = min_world.physics.space
    rays = []  # (caster, start, end) of every ray the prefilter keeps, followers at rest
    sensing = min_world.sensing
    rf = sensing.range_finder
    for rb in min_world.physics.robots[1:]:  # the floor needs the bodies and filters
        x, y = rb.body.position
        a = rb.body.angle
        caster = CALLS.segment_caster(min_space, sensing.ray_filters[rb.index])
        for i in rf.candidate_rays(x, y, a, sensing.ray_circles(rb.index, x, y),
                                   min_world.physics.bounds):
            rays.append((caster, (x, y), (x + R * math.cos(a + angles[i]),
                                          y + R * math.sin(a + angles[i]))))

    min_space_step = CALLS.space_stepper(min_space)  # cpSpaceStep, as the World calls it

    def min_step():
        for _ in range(substeps):
            min_space_step(h)
        for caster, start, end in rays:
            caster(start, end)

    rounds = _time_rounds({"env": lambda: env.step(zero), "world+queries": world_queries_step,
                           "world": world_step, "pymunk": pymunk_step, "min": min_step}, steps)
    t = {name: min(r) for name, r in rounds.items()}
    t_env, t_world, t_pymunk, t_min = t["env"], t["world"], t["pymunk"], t["min"]
    t_query = t["world+queries"]
    return {"followers": n_followers, "obstacles": n_obs_actual, "rays": n_rays,
            "env_s": t_env, "world_queries_s": t_query, "world_s": t_world,
            "pymunk_s": t_pymunk, "env_over_world_queries": t_env / t_query,
            "env_steps_per_s": 1.0 / t_env, "agent_steps_per_s": n_followers / t_env,
            "env_over_world": t_env / t_world, "env_over_pymunk": t_env / t_pymunk,
            "min_s": t_min, "min_rays": len(rays), "env_over_min": t_env / t_min,
            "round_spread": {name: round_spread(r) for name, r in rounds.items()}}


def bench_workers_cell(n_followers: int, n_obstacles: int, n_workers: int, n_copies: int,
                       n_rays: int = 32, steps: int = 300, seed: int = 0) -> dict:
    """Seconds per vector step of the training VecEnv, in-process vs ``n_workers`` processes.

    Both hold ``n_copies`` copies of the cell's env and step zero actions; one vector step is
    ``n_copies * n_followers`` agent steps.
    """
    import functools

    import numpy as np

    from formation_marl.envs.formation_env import FormationEnv
    from formation_marl.train.subproc_vec_env import SubprocParallelVecEnv
    from formation_marl.train.vec_env import ParallelEnvVecEnv

    cfg = clutter_scenario(n_followers, n_obstacles, n_rays, seed)
    n_obs_actual = len(cfg.obstacles)
    cfg = cfg.with_overrides(max_cycles=max(cfg.max_cycles, steps + 100))
    env_fn = functools.partial(FormationEnv, scenario=cfg)
    local = ParallelEnvVecEnv(env_fn, n_copies)
    sub = SubprocParallelVecEnv(env_fn, n_copies, n_workers)
    try:
        for venv in (local, sub):
            venv.seed(seed)
            venv.reset()
        zero = np.zeros((local.num_envs, *local.action_space.shape), dtype=np.float32)
        t = _time_interleaved({"local": lambda: local.step(zero),
                               "workers": lambda: sub.step(zero)}, steps)
    finally:
        sub.close()
        local.close()
    agents = n_copies * n_followers
    return {"followers": n_followers, "obstacles": n_obs_actual, "copies": n_copies,
            "workers": n_workers, "local_s": t["local"], "workers_s": t["workers"],
            "local_agent_steps_per_s": agents / t["local"],
            "workers_agent_steps_per_s": agents / t["workers"],
            "speedup": t["local"] / t["workers"]}


def run(args: argparse.Namespace) -> int:
    followers = args.followers or (QUICK_FOLLOWERS if args.quick else DEFAULT_FOLLOWERS)
    obstacles = args.obstacles or (QUICK_OBSTACLES if args.quick else DEFAULT_OBSTACLES)
    steps = args.steps if args.steps is not None else (100 if args.quick else 300)
    for name, values in (("--followers", followers), ("--obstacles", obstacles)):
        if any(v < (1 if name == "--followers" else 0) for v in values):
            raise ValueError(f"{name}: {list(values)} must be >= "
                             f"{1 if name == '--followers' else 0}")
    if args.rays < 1 or steps < 1:
        raise ValueError(f"--rays {args.rays} and --steps {steps} must be >= 1")
    workers = args.workers
    copies = args.copies if args.copies is not None else 2 * (workers or 1)
    if workers is not None and not 1 <= workers <= 64:
        raise ValueError(f"--workers: {workers} must be in [1, 64]")
    if args.copies is not None and workers is None:
        raise ValueError("--copies: only used with --workers")
    if workers is not None and copies < workers:
        raise ValueError(f"--copies: {copies} must be >= --workers {workers} (each worker "
                         "holds at least one env copy)")
    ww = args.waterworld
    if ww is not None:
        waterworld_agent_steps(ww, steps=5, rounds=1)  # fail fast, before the grid
    print(f"formation_v0 bench: {args.rays} rays, {steps} timed steps per cell, zero torques, "
          f"random_clutter(seed={args.seed})"
          + (f"; waterworld_v4 ({ww}) timed before each cell" if ww else ""))
    header = (f"{'foll':>4} {'obst':>4} {'env step/s':>11} {'agent step/s':>13} "
              f"{'world+q step/s':>15} {'world step/s':>13} {'pymunk step/s':>14} "
              f"{'env/world+q':>11} {'env/world':>9} {'env/pymunk':>10} {'min rays':>8} "
              f"{'env/min':>7}" + (f" {'ww agent/s':>10} {'x ww':>5}" if ww else ""))
    print(header)
    print("-" * len(header))
    rows = []
    for f in followers:
        for o in obstacles:
            ww_rate = waterworld_agent_steps(ww) if ww else None
            r = bench_cell(f, o, args.rays, steps, args.seed)
            if ww_rate is not None:
                r["waterworld_agent_steps_per_s"] = ww_rate
                r["x_waterworld"] = r["agent_steps_per_s"] / ww_rate
            r["floor_untrusted"] = floor_verdict(r)
            rows.append(r)
            bad = r["floor_untrusted"] is not None
            print(f"{r['followers']:>4} {r['obstacles']:>4} {r['env_steps_per_s']:>11.0f} "
                  f"{r['agent_steps_per_s']:>13.0f} {1 / r['world_queries_s']:>15.0f} "
                  f"{1 / r['world_s']:>13.0f} {1 / r['pymunk_s']:>14.0f} "
                  f"{r['env_over_world_queries']:>11.2f} {r['env_over_world']:>9.2f} "
                  + (f"{UNTRUSTED:>10}" if bad else f"{r['env_over_pymunk']:>10.2f}")
                  + f" {r['min_rays']:>8} "
                  + (f"{UNTRUSTED:>7}" if bad else f"{r['env_over_min']:>7.2f}")
                  + (f" {ww_rate:>10.0f} {r['x_waterworld']:>5.1f}" if ww else ""), flush=True)
    trusted = [r for r in rows if r["floor_untrusted"] is None]
    for r in rows:
        if r["floor_untrusted"] is not None:
            print(f"{UNTRUSTED} {r['followers']} followers / {r['obstacles']} obstacles: floor "
                  f"ratios not trustworthy ({r['floor_untrusted']}; measured env/pymunk "
                  f"{r['env_over_pymunk']:.2f}, env/min {r['env_over_min']:.2f}); the machine is "
                  "busy: rerun when it is idle or with more --steps")
    print(f"targets (issue #3): agent-steps/s >= {TARGET_AGENT_STEPS:,} in "
          f"{sum(r['agent_steps_per_s'] >= TARGET_AGENT_STEPS for r in rows)}/{len(rows)} "
          f"cells; env/pymunk <= {TARGET_FLOOR_RATIO} in "
          f"{sum(r['env_over_pymunk'] <= TARGET_FLOOR_RATIO for r in trusted)}/{len(trusted)} "
          "cells with a trustworthy floor"
          + (f" ({len(rows) - len(trusted)} of {len(rows)} not trustworthy)"
             if len(trusted) < len(rows) else "")
          + (f"; agent-steps/s >= {TARGET_WATERWORLD_RATIO:g}x waterworld_v4 (same run) in "
             f"{sum(r['x_waterworld'] >= TARGET_WATERWORLD_RATIO for r in rows)}/{len(rows)} "
             f"cells" if ww else ""))
    if workers is not None:
        _print_workers_table(followers, obstacles, workers, copies, args.rays, steps, args.seed)
    return 0


def _print_workers_table(followers, obstacles, workers: int, copies: int, rays: int,
                         steps: int, seed: int) -> None:
    import os

    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    print()
    print(f"training VecEnv: {copies} env copies, zero actions, in-process vs {workers} worker "
          f"process(es) ({cores} usable cores); aggregate agent steps/s")
    header = (f"{'foll':>4} {'obst':>4} {'copies':>6} {'in-process':>11} "
              f"{f'{workers} workers':>11} {'speed-up':>8}")
    print(header)
    print("-" * len(header))
    for f in followers:
        for o in obstacles:
            r = bench_workers_cell(f, o, workers, copies, rays, steps, seed)
            print(f"{r['followers']:>4} {r['obstacles']:>4} {r['copies']:>6} "
                  f"{r['local_agent_steps_per_s']:>11.0f} "
                  f"{r['workers_agent_steps_per_s']:>11.0f} {r['speedup']:>8.2f}", flush=True)
