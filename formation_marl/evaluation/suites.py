"""Seeded suites of episodes over the random_clutter task distribution (issue #10).

A suite is a grid of **settings** (random_clutter parameters), **conditions** (sensor and
actuator faults, as scenario overrides) and **policies**, played on a range of world seeds: world
``s`` is ``random_clutter(seed=s, **setting)`` with the condition applied, and the episode (env,
noise, disturbance, policy) is seeded with ``s`` too. Every episode is scored by the project's
own evaluation code (:func:`~formation_marl.evaluation.runner.run_episode`,
:func:`~formation_marl.evaluation.metrics.episode_metrics`); a row of the result table
aggregates one (setting, condition, policy) cell: collision-free episodes (count, rate and the
Wilson 95 % interval), mean formation RMS errors, the avoidance switches and clearances.

Used by ``formation-marl suite`` (:mod:`formation_marl.commands.suite`): ``acceptance`` (issue
#10's table), ``faults`` (one setting under each fault), ``soak`` (random actions on
resampled worlds, :func:`soak`) and ``cost`` (:func:`cost`).
"""

from __future__ import annotations

import dataclasses
import math
import multiprocessing
import os
import time
from collections.abc import Iterable, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass

import numpy as np

__all__ = ["CONDITIONS", "POLICIES", "SETTINGS", "EpisodeScore", "cost", "play", "read_log",
           "run_suite", "scenario_for", "soak", "summarise", "wilson"]

#: The settings of issue #10's table (random_clutter parameters; the rest its defaults).
SETTINGS: dict[str, dict] = {
    "defaults": {},
    "dense": {"difficulty": 0.9, "n_static": 8, "n_moving": 3},
    "line4": {"n_followers": 4, "formation": "line", "difficulty": 0.7},
    "column3": {"n_followers": 3, "formation": "column", "n_moving": 3, "difficulty": 0.7},
}

#: Fault conditions as scenario overrides (issue #10's fault suite): range noise 3 cm std and
#: 3.5 % ray dropout, a wheel-torque disturbance |tau_d| <= 3 N m, a 5 s leader-link loss of
#: every follower (10-15 s), and all of them combined.
CONDITIONS: dict[str, dict] = {
    "clean": {},
    "noise": {"sensor.noise_std": 0.03, "sensor.dropout_prob": 0.035},
    "disturbance": {"disturbance.max_torque": 3.0},
    "noise+disturbance": {"sensor.noise_std": 0.03, "sensor.dropout_prob": 0.035,
                          "disturbance.max_torque": 3.0},
    "comms": {"comms.loss_start_s": 10.0, "comms.loss_end_s": 15.0},
    "combined": {"sensor.noise_std": 0.03, "sensor.dropout_prob": 0.035,
                 "disturbance.max_torque": 3.0, "comms.loss_start_s": 10.0,
                 "comms.loss_end_s": 15.0},
}

#: Policy names of the suites: registry names (``formation_marl.baselines``).
POLICIES = ("expert", "goacm", "apfm")


@dataclass(frozen=True)
class EpisodeScore:
    """One episode's numbers (team level)."""

    setting: str
    condition: str
    policy: str
    seed: int
    collisions: int
    min_clearance_m: float | None
    distance_error_rms_m: float       # mean over followers
    bearing_error_rms_rad: float      # mean over followers
    switches_max_per_obstacle: int
    switches: int
    policy_s: float                   # wall time in the policy's act (s)
    env_s: float                      # wall time in env.step (s)
    steps: int
    followers: int


class _Timed:
    """Wraps a team: wall time spent in ``act`` (policy only, diagnostics excluded)."""

    def __init__(self, team) -> None:
        self.team = team
        self.agents = getattr(team, "agents", ())
        self.seconds = 0.0

    def reset(self, seed=None) -> None:
        self.team.reset(seed)

    def act(self, observations, infos=None):
        t0 = time.perf_counter()
        out = self.team.act(observations, infos)
        self.seconds += time.perf_counter() - t0
        return out

    def diagnostics(self):
        diag = getattr(self.team, "diagnostics", None)
        return diag() if callable(diag) else {}


class _TimedEnv:
    """Wraps an env: wall time spent in ``step``."""

    def __init__(self, env) -> None:
        self.env = env
        self.seconds = 0.0

    def __getattr__(self, name):
        return getattr(self.env, name)

    def step(self, actions):
        t0 = time.perf_counter()
        out = self.env.step(actions)
        self.seconds += time.perf_counter() - t0
        return out


def scenario_for(setting: str, condition: str, seed: int, max_cycles: int | None = None):
    """The world of ``seed`` for ``setting`` under ``condition`` (a ``ScenarioConfig``)."""
    from formation_marl.sim.scenarios import random_clutter

    if setting not in SETTINGS:
        raise ValueError(f"setting: {setting!r} is not one of {sorted(SETTINGS)}")
    if condition not in CONDITIONS:
        raise ValueError(f"condition: {condition!r} is not one of {sorted(CONDITIONS)}")
    sc = random_clutter(seed=int(seed), **SETTINGS[setting])
    over = dict(CONDITIONS[condition])
    if "comms.loss_start_s" in over:
        over["comms.loss_followers"] = list(sc.follower_names)
    if max_cycles is not None:
        over["max_cycles"] = int(max_cycles)
    return sc.with_overrides(**over) if over else sc


def play(setting: str, condition: str, policy: str, seed: int,
         max_cycles: int | None = None) -> EpisodeScore:
    """Play and score one episode (see the module docstring)."""
    from formation_marl.baselines.base import make_policy
    from formation_marl.envs import formation_v0
    from formation_marl.evaluation.metrics import episode_metrics
    from formation_marl.evaluation.runner import run_episode

    sc = scenario_for(setting, condition, seed, max_cycles)
    env = _TimedEnv(formation_v0.parallel_env(scenario=sc))
    team = _Timed(make_policy(policy, env.env, env.env.possible_agents))
    rec = run_episode(env, team, seed=int(seed))
    m = episode_metrics(rec)
    agents = list(m["agents"].values())

    def mean(key):
        vals = [a[key] for a in agents if a[key] is not None]
        return float(np.mean(vals)) if vals else 0.0

    return EpisodeScore(
        setting=setting, condition=condition, policy=policy, seed=int(seed),
        collisions=int(m["team"]["collisions"]), min_clearance_m=m["team"]["min_clearance_m"],
        distance_error_rms_m=mean("distance_error_rms_m"),
        bearing_error_rms_rad=mean("bearing_error_rms_rad"),
        switches_max_per_obstacle=int(m["team"]["avoidance_switches_max_per_obstacle"]),
        switches=int(m["team"]["avoidance_switches"]), policy_s=team.seconds,
        env_s=env.seconds, steps=rec.n_steps, followers=len(agents))


def _play_job(job) -> EpisodeScore:
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    return play(*job)


def run_suite(settings: Iterable[str], conditions: Iterable[str], policies: Iterable[str],
              seeds: Iterable[int], jobs: int = 1, max_cycles: int | None = None,
              progress=None) -> list[EpisodeScore]:
    """Every (setting, condition, policy, seed) episode, on ``jobs`` worker processes.

    Seed-major order: every cell of world ``s`` is played before world ``s + 1``, so a run
    stopped early (see ``formation-marl suite --log``) leaves every cell with the same worlds
    (within one world) and every policy compared on the same ones."""
    grid = [(s, c, p, int(k), max_cycles) for k in seeds for s in settings for c in conditions
            for p in policies]
    out: list[EpisodeScore] = []
    if jobs <= 1:
        for job in grid:
            out.append(_play_job(job))
            if progress is not None:
                progress(out[-1])
        return out
    ctx = multiprocessing.get_context("fork" if os.name == "posix" else "spawn")
    with ProcessPoolExecutor(max_workers=jobs, mp_context=ctx) as pool:
        for score in pool.map(_play_job, grid, chunksize=1):
            out.append(score)
            if progress is not None:
                progress(score)
    return out


def read_log(path) -> list[EpisodeScore]:
    """The episodes of a ``formation-marl suite --log`` file (JSON lines, one episode each; a
    torn last line of a run that was stopped is skipped)."""
    import json
    from pathlib import Path

    scores = []
    names = {f.name for f in dataclasses.fields(EpisodeScore)}
    for n, line in enumerate(Path(path).read_text(encoding="utf-8").splitlines(), 1):
        if not line.strip():
            continue
        try:
            row = json.loads(line)
        except json.JSONDecodeError:
            continue
        if not isinstance(row, dict) or set(row) != names:
            raise ValueError(f"{path}: line {n} is not an episode of formation-marl suite "
                             f"(expected the keys {sorted(names)})")
        scores.append(EpisodeScore(**row))
    return scores


def wilson(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """Wilson score interval of a proportion ``k / n`` (95 % by default)."""
    if n == 0:
        return (0.0, 1.0)
    p = k / n
    den = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return (max(0.0, centre - half), min(1.0, centre + half))


def summarise(scores: Sequence[EpisodeScore]) -> list[dict]:
    """One row per (setting, condition, policy): collision-free count / rate / Wilson interval,
    mean RMS distance and bearing errors, switch statistics (the largest count per
    obstacle, episodes with <= 2 per obstacle, the mean switches per episode), clearances,
    costs."""
    cells: dict[tuple, list[EpisodeScore]] = {}
    for s in scores:
        cells.setdefault((s.setting, s.condition, s.policy), []).append(s)
    rows = []
    for (setting, condition, policy), group in cells.items():
        n = len(group)
        free = sum(g.collisions == 0 for g in group)
        lo, hi = wilson(free, n)
        clear = [g.min_clearance_m for g in group if g.min_clearance_m is not None]
        steps = sum(g.steps * g.followers for g in group)
        env_steps = sum(g.steps for g in group)
        rows.append({
            "setting": setting, "condition": condition, "policy": policy, "episodes": n,
            "collision_free": free, "collision_free_rate": free / n,
            "collision_free_ci95": (lo, hi),
            "seeds": (min(g.seed for g in group), max(g.seed for g in group)),
            "distance_error_rms_m": float(np.mean([g.distance_error_rms_m for g in group])),
            "bearing_error_rms_rad": float(np.mean([g.bearing_error_rms_rad for g in group])),
            "switches_max_per_obstacle": int(max(g.switches_max_per_obstacle for g in group)),
            "switches_per_episode": float(np.mean([g.switches for g in group])),
            "episodes_switches_le_2": sum(g.switches_max_per_obstacle <= 2 for g in group),
            "min_clearance_m": min(clear) if clear else None,
            "policy_us_per_follower_step": 1e6 * sum(g.policy_s for g in group) / max(steps, 1),
            "env_us_per_step": 1e6 * sum(g.env_s for g in group) / max(env_steps, 1),
        })
    return rows


def soak(steps: int = 100_000, seed: int = 0, scenario: str = "random_clutter",
         overrides: Mapping | None = None, max_cycles: int = 500) -> dict:
    """Random actions on resampled worlds for ``steps`` env steps: checks no NaN in
    observations / rewards / infos, no tunnelling (a follower's centre never inside an
    obstacle, i.e. clearance above minus the hull radius), no blow-up (speeds within 1.5x
    the limits, positions inside the arena). Returns counts; raises nothing itself."""
    from formation_marl.envs import formation_v0

    env = formation_v0.parallel_env(scenario=scenario, resample_world=True,
                                    max_cycles=max_cycles, **dict(overrides or {}))
    rng = np.random.default_rng(seed)
    counts = {"steps": 0, "episodes": 0, "nan": 0, "tunnelling": 0, "blow_up": 0,
              "min_clearance_m": math.inf, "max_speed_ratio": 0.0}
    obs, infos = env.reset(seed=seed)
    while counts["steps"] < steps:
        if not env.agents:
            counts["episodes"] += 1
            obs, infos = env.reset(seed=int(rng.integers(2 ** 31)))
        actions = {a: rng.uniform(-1.0, 1.0, 2).astype(np.float32) for a in env.agents}
        obs, rewards, term, trunc, infos = env.step(actions)
        counts["steps"] += 1
        sc = env.scenario
        hull = sc.robot.body_radius
        bounds = sc.arena.bounds
        for a, info in infos.items():
            values = [obs[a], np.asarray([rewards[a]]), info["pose"], info["wheel_velocity"]]
            if not all(np.all(np.isfinite(v)) for v in values):
                counts["nan"] += 1
            clear = float(info["min_clearance"])
            counts["min_clearance_m"] = min(counts["min_clearance_m"], clear)
            if clear < -hull:
                counts["tunnelling"] += 1
            spec = env.agent_spec(a)
            wv = np.asarray(info["wheel_velocity"], dtype=float)
            v = 0.5 * spec.robot.r * abs(wv[0] + wv[1])
            ratio = v / spec.v_max
            counts["max_speed_ratio"] = max(counts["max_speed_ratio"], ratio)
            x, y = info["pose"][:2]
            outside = bounds is not None and not (bounds[0] - 1.0 < x < bounds[1] + 1.0
                                                  and bounds[2] - 1.0 < y < bounds[3] + 1.0)
            if ratio > 1.5 or outside:
                counts["blow_up"] += 1
    counts["episodes"] += 1
    return counts


def cost(world: str = "paper_static", setting: str | None = None, steps: int = 400,
         rounds: int = 5, seed: int = 0) -> dict:
    """The expert's ``act`` cost per follower step beside the env's own ``step``, timed in the
    same loop: ``rounds`` rounds of ``steps`` periods of one episode (world ``seed`` of
    ``setting`` for ``random_clutter``), the fastest round of each kept (the machine's speed
    drifts; the ratio is the comparable figure). ``diagnostics()`` is timed separately."""
    from formation_marl.baselines.base import make_policy
    from formation_marl.envs import formation_v0

    if world == "random_clutter":
        sc = scenario_for(setting or "defaults", "clean", seed)
    else:
        from formation_marl.sim.scenarios import load_scenario

        sc = load_scenario(world)
    env = formation_v0.parallel_env(scenario=sc, max_cycles=10 ** 9)
    pol = make_policy("expert", env, env.possible_agents)
    obs, _ = env.reset(seed=seed)
    pol.reset(seed)
    best = {"act": math.inf, "env": math.inf, "diag": math.inf}
    for _ in range(rounds):
        t_act = t_env = t_diag = 0.0
        for _ in range(steps):
            t0 = time.perf_counter()
            actions = pol.act(obs)
            t1 = time.perf_counter()
            pol.diagnostics()
            t2 = time.perf_counter()
            obs, *_ = env.step(actions)
            t3 = time.perf_counter()
            t_act += t1 - t0
            t_diag += t2 - t1
            t_env += t3 - t2
        best["act"] = min(best["act"], t_act / steps)
        best["env"] = min(best["env"], t_env / steps)
        best["diag"] = min(best["diag"], t_diag / steps)
    n = len(env.possible_agents)
    return {"followers": n, "policy_us_per_follower_step": 1e6 * best["act"] / n,
            "env_us_per_step": 1e6 * best["env"],
            "ratio": best["act"] / n / best["env"], "diagnostics_us": 1e6 * best["diag"]}
