#!/usr/bin/env python3
"""Break the code on purpose, one hand-written break at a time, and check the fast tests
catch each (issue #15). Complements ``scripts/mutation.py``: these are the semantic mistakes
a person makes (a sign, a dropped weight, ``<`` for ``<=``, a reused seed), not mutmut's
token edits.

    python scripts/break_in.py            # every break against its test files
    python scripts/break_in.py --full     # every break against the whole fast tier (slow)
    python scripts/break_in.py -k seed    # the breaks whose name contains "seed"
    python scripts/break_in.py --full --tests-rev main   # were they caught before?

Each break is applied to a staged copy of the installed layout (``out/break_in/``, as in
``scripts/mutation.py``; the worktree is never modified) and ``pytest -m "not slow" -x`` runs
on it. A break whose text no longer occurs in the source (the code moved) is reported as
``stale``: update its entry. Exit status 1 if any break was not caught.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from mutation import ROOT, copy_layout, installed_path, pytest_section  # noqa: E402

TASK = "envs/task.py"
QUERIES = "formation_marl/sim/queries.py"
CONTROLLERS = "formation_marl/core/controllers.py"
FORMATION = "formation_marl/core/formation.py"
METRICS = "formation_marl/evaluation/metrics.py"
PPO = "train/ppo.py"
EXPERT = "baselines/expert.py"
EXPERT_TESTS = ["tests/test_expert_switches.py", "tests/test_expert.py"]
ENV_TESTS = ["tests/test_rewards.py", "tests/test_comms_range.py",
             "tests/test_env_behaviour.py"]
OBS_TESTS = ["tests/test_env_observations.py"]
METRIC_TESTS = ["tests/test_metrics.py", "tests/test_metrics_aggregates.py",
                "tests/test_metrics_edges.py"]

#: (name, file, original text, broken text, test files)
BREAKS: list[tuple[str, str, str, str, list[str]]] = [
    ("intrusion sign flipped", TASK,
     "intrusion = min(0.0, clear + body - r_p) / r_p",
     "intrusion = -min(0.0, clear + body - r_p) / r_p", ENV_TESTS),
    ("intrusion measured from the hull, not from M", TASK,
     "intrusion = min(0.0, clear + body - r_p) / r_p",
     "intrusion = min(0.0, clear - r_p) / r_p", ENV_TESTS),
    ("intrusion not normalised by r_p", TASK,
     "intrusion = min(0.0, clear + body - r_p) / r_p",
     "intrusion = min(0.0, clear + body - r_p)", ENV_TESTS),
    ("collision weight dropped from the sum", TASK,
     "w_f * formation + w_c * collision + w_i * intrusion",
     "w_f * formation + collision + w_i * intrusion", ENV_TESTS),
    ("collision term dropped from the sum", TASK,
     "w_f * formation + w_c * collision + w_i * intrusion",
     "w_f * formation + w_i * intrusion", ENV_TESTS),
    ("intrusion weighted by the collision weight", TASK,
     "w_c * collision + w_i * intrusion", "w_c * collision + w_c * intrusion", ENV_TESTS),
    ("collision flag from the running count", TASK,
     "collision = -1.0 if hit else 0.0",
     "collision = -1.0 if sum(readout.contacts[len(terms) + 1]) else 0.0", ENV_TESTS),
    ("bearing part of the formation term not scaled by l", TASK,
     "formation = -(abs(ed) + l * abs(eb))", "formation = -(abs(ed) + abs(eb))", ENV_TESTS),
    ("truncation one step late", TASK,
     "return terminated, (not terminated) and cycle >= self.max_cycles",
     "return terminated, (not terminated) and cycle > self.max_cycles", ENV_TESTS),
    ("held waypoint overwritten while the link is down", TASK,
     "if comms[i]:  # the leader's message", "if True:  # the leader's message", ENV_TESTS),
    ("body-frame transform rotated the wrong way (error and neighbours)", CONTROLLERS,
     "return c * dx + s * dy, -s * dx + c * dy, ops.wrap(th_w - th)",
     "return c * dx - s * dy, s * dx + c * dy, ops.wrap(th_w - th)", OBS_TESTS),
    ("wheel speeds swapped (left, right)", TASK,
     "wheel = wheel_speed_pair(*vw[i + 1], b, r)",
     "wheel = wheel_speed_pair(*vw[i + 1], b, r)[::-1]", OBS_TESTS),
    ("waypoint speed without the l sin(beta) w term of eqs. (21)-(23)", FORMATION,
     "return leader_v + l * ops.sin(beta) * leader_w, leader_w * 1.0",
     "return leader_v, leader_w * 1.0", OBS_TESTS),
    ("ranges not normalised by r_d", TASK,
     "np.multiply(world.scans(), self._inv_rd,",
     "np.multiply(world.scans(), 1.0,", OBS_TESTS),
    ("neighbour presence at the range boundary: < for <=", TASK,
     "if dx * dx + dy * dy <= r2:", "if dx * dx + dy * dy < r2:",
     ["tests/test_comms_range.py"]),
    ("leader radio range: < for <=", QUERIES,
     "out.append(math.sqrt(dx**2 + dy**2) <= comms.range_m)",
     "out.append(math.sqrt(dx**2 + dy**2) < comms.range_m)", ["tests/test_comms_range.py"]),
    ("clearance from M, hull radius not subtracted", QUERIES,
     "clearance.append(NO_OBSTACLE_CLEARANCE if best == math.inf else best - radius)",
     "clearance.append(NO_OBSTACLE_CLEARANCE if best == math.inf else best)",
     ["tests/test_world_geometry.py", "tests/test_rewards.py"]),
    ("expert: obstacle velocity rotated the wrong way into the body frame", EXPERT,
     "velocities[k] = np.array([cth * v[0] + sth * v[1], -sth * v[0] + cth * v[1]])",
     "velocities[k] = np.array([cth * v[0] - sth * v[1], sth * v[0] + cth * v[1]])",
     EXPERT_TESTS),
    ("expert: leader masking off", EXPERT,
     "if c.ignore_leader and ob.comms:", "if False:", EXPERT_TESTS),
    ("ppo.evaluate samples stochastic actions", PPO,
     "model.predict(batch, deterministic=True)", "model.predict(batch, deterministic=False)",
     ["tests/test_ppo_evaluate.py"]),
    ("ppo.evaluate reuses one seed for every episode", PPO,
     "env.reset(seed=seed + k)", "env.reset(seed=seed)", ["tests/test_ppo_evaluate.py"]),
    ("ppo.evaluate sums instead of averaging over followers", PPO,
     "returns.append(float(np.mean(list(total.values()))))",
     "returns.append(float(np.sum(list(total.values()))))", ["tests/test_ppo_evaluate.py"]),
    ("team regain time: fastest follower instead of slowest", METRICS,
     'regain = (max(v["regain_time_s"] for v in avoided)',
     'regain = (min(v["regain_time_s"] for v in avoided)', METRIC_TESTS),
    ("team least clearance: max instead of min", METRICS,
     '"min_clearance_m": min(clear) if clear else None,',
     '"min_clearance_m": max(clear) if clear else None,', METRIC_TESTS),
    ("team regain time ignores followers that never regained", METRICS,
     "if avoided and all_regained else None)", "if avoided else None)", METRIC_TESTS),
]


def run(name, file, old, new, tests, full: bool, workdir: Path, tests_rev: str | None) -> str:
    dest = copy_layout(workdir)
    if tests_rev:  # the tests of another revision against this source (before / after)
        shutil.rmtree(dest / "tests")
        archive = subprocess.run(["git", "archive", tests_rev, "tests"], cwd=ROOT,
                                 capture_output=True, check=True).stdout
        subprocess.run(["tar", "-x", "-C", str(dest)], input=archive, check=True)
    (dest / "pyproject.toml").write_text(pytest_section(), encoding="utf-8")
    target = dest / installed_path(file)
    text = target.read_text(encoding="utf-8")
    if text.count(old) != 1:
        return f"stale ({text.count(old)} matches of the original text in {file})"
    target.write_text(text.replace(old, new), encoding="utf-8")
    selection = ["tests"] if full else [t for t in tests if (dest / t).exists()]
    env = dict(os.environ, OMP_NUM_THREADS="1")
    env.pop("PYTHONPATH", None)
    proc = subprocess.run([sys.executable, "-m", "pytest", "-m", "not slow", "-x", "-q",
                           "-p", "no:cacheprovider", *selection], cwd=dest, env=env,
                          capture_output=True, text=True)
    if proc.returncode == 0:
        return "NOT CAUGHT"
    failed = [ln.split(" ", 1)[1].split(" - ")[0] for ln in proc.stdout.splitlines()
              if ln.startswith("FAILED ")]
    return "caught by " + (failed[0] if failed else f"pytest exit {proc.returncode}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("-k", default="", help="only the breaks whose name contains this")
    ap.add_argument("--full", action="store_true", help="run the whole fast tier per break")
    ap.add_argument("--workdir", type=Path, default=ROOT / "out" / "break_in")
    ap.add_argument("--tests-rev", help="use tests/ of this git revision (e.g. main)")
    ap.add_argument("--check", action="store_true",
                    help="only check that every break still applies (no tests run)")
    a = ap.parse_args(argv)
    missed = 0
    for name, file, old, new, tests in BREAKS:
        if a.k not in name:
            continue
        if a.check:
            n = (ROOT / file).read_text(encoding="utf-8").count(old)
            missed += n != 1
            print(f"{name:60s} {'applies' if n == 1 else f'stale ({n} matches)'}")
            continue
        started = time.time()
        verdict = run(name, file, old, new, tests, a.full, a.workdir, a.tests_rev)
        missed += verdict.startswith(("NOT", "stale"))
        print(f"{name:60s} {verdict}  ({time.time() - started:.0f} s)", flush=True)
    return 1 if missed else 0


if __name__ == "__main__":
    sys.exit(main())
