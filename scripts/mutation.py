#!/usr/bin/env python3
"""Mutation testing of formation-marl with mutmut 3, one target module at a time.

Not part of CI (CPU-heavy: minutes to an hour per module on this 2-core machine). Usage::

    python scripts/mutation.py --list                  # the targets and their test files
    python scripts/mutation.py core.angles metrics     # run two targets
    python scripts/mutation.py core                    # every core.* target, one after another
    python scripts/mutation.py --summary               # table of the last results
    python scripts/mutation.py --survivors metrics     # after adding tests: re-run survivors
    python scripts/mutation.py --survivors --resume core.tracking  # ... and finish an
                                                       # interrupted run's unchecked mutants
    python scripts/mutation.py env --only "*_read_world*"   # a partial pass (name globs)
    python scripts/mutation.py --source envs/formation_env.py \\
        --tests tests/test_rewards.py tests/test_env_behaviour.py --name env   # ad hoc target

Why a staging copy: ``pyproject.toml`` maps ``envs/``, ``baselines/``, ``train/`` and
``configs/`` to ``formation_marl.*``, and mutmut 3 imports the mutated package from its own
``mutants/`` copy of the source folder. So each target gets a staging folder
(``out/mutation/<name>/``, git-ignored) holding the *installed* layout (``formation_marl/``
with those four folders inside it) plus ``tests/``; mutmut mutates that copy and the tests
import it (mutmut puts its ``mutants/`` first on ``sys.path``; the editable install's finder
comes after the path finder, so it cannot supply the unmutated code). The worktree is never
modified.

Each run runs only the target's fast test files (``-m "not slow"``); mutmut records which
tests reach each function and runs only those for that function's mutants (``-x``). Results
go to ``out/mutation/<name>/report.json`` and ``report.md`` (every mutant that was not
killed, with its diff); ``--summary`` prints the killed fraction per target. Killed fraction =
killed (incl. timeouts) / all mutants; "no tests" mutants (no selected test reaches the
function) count as not killed.

Requires mutmut 3 (``pip install "mutmut>=3.10,<4"``; the script offers to install it with
``--install``). ``-j`` sets mutmut's ``--max-children`` (default 1: the cores are shared).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
#: folders mapped into formation_marl by pyproject's [tool.setuptools.package-dir]
MAPPED = ("envs", "baselines", "train", "configs")
MUTMUT_SPEC = "mutmut>=3.10,<4"

#: name -> (sources as installed-layout paths, fast test files). Edit this table when modules
#: move (e.g. after the env restructure); missing test files are skipped with a warning.
TARGETS: dict[str, tuple[list[str], list[str]]] = {
    "core.angles": (["formation_marl/core/angles.py"],
                    ["tests/test_angles.py", "tests/test_formation.py"]),
    "core.apfm": (["formation_marl/core/apfm.py"], ["tests/test_apfm.py"]),
    "core.controllers": (["formation_marl/core/controllers.py"],
                         ["tests/test_controllers.py", "tests/test_controllers_batched.py",
                          "tests/test_tracking.py"]),
    "core.formation": (["formation_marl/core/formation.py"],
                       ["tests/test_formation.py", "tests/test_env_behaviour.py"]),
    "core.goacm": (["formation_marl/core/goacm.py"],
                   ["tests/test_goacm.py", "tests/test_goacm_circles.py",
                    "tests/test_goacm_edges.py",
                    "tests/test_goacm_properties.py", "tests/test_expert.py"]),
    "core.robot": (["formation_marl/core/robot.py"],
                   ["tests/test_robot.py", "tests/test_robot_closed_forms.py",
                    "tests/test_controllers.py", "tests/test_controllers_batched.py",
                    "tests/test_tracking.py"]),
    "core.sensing": (["formation_marl/core/sensing.py"],
                     ["tests/test_sensing.py", "tests/test_sensing_edges.py",
                      "tests/test_scan_motion.py", "tests/test_goacm.py",
                      "tests/test_goacm_properties.py", "tests/test_apfm.py"]),
    "core.tracking": (["formation_marl/core/tracking.py"], ["tests/test_tracking.py"]),
    "core.trajectories": (["formation_marl/core/trajectories.py"],
                          ["tests/test_trajectories.py", "tests/test_controllers.py",
                           "tests/test_world_fastpaths.py"]),
    "metrics": (["formation_marl/evaluation/metrics.py"],
                ["tests/test_metrics.py", "tests/test_metrics_aggregates.py",
                 "tests/test_metrics_edges.py"]),
    # the env's task: observations, rewards, episode end (envs/task.py since the restructure)
    "env": (["formation_marl/envs/task.py"],
            ["tests/test_rewards.py", "tests/test_comms_range.py", "tests/test_env_observations.py",
             "tests/test_env_behaviour.py", "tests/test_env_api.py", "tests/test_env_docs.py",
             "tests/test_task_spec.py", "tests/test_task_edges.py"]),
    # the expert's perception and decision code
    "expert": (["formation_marl/baselines/expert.py"],
               ["tests/test_expert.py", "tests/test_expert_switches.py",
                "tests/test_expert_mutants.py"]),
    # the expert's switchable safety layer (a velocity-obstacle filter on (v, w))
    "safety": (["formation_marl/baselines/safety.py"],
               ["tests/test_safety.py", "tests/test_safety_filter.py"]),
}

#: tests left out of a target's mutation runs (``--deselect``): the closed-loop tracking runs
#: (2-26 s each; 40 s of the 46 s that every surviving controllers / robot mutant cost) on
#: the shared 2-core machine. The unit tests of the same files, ``test_controllers*`` and
#: ``test_robot*`` stay; the tracking runs themselves remain in CI.
SLOW_TRACKING = [f"tests/test_tracking.py::{t}" for t in (
    "test_controllers_doc_divergence_table", "test_default_loop_bounded_with_disturbance_3nm",
    "test_default_loop_converges_without_disturbance", "test_v2_non_increasing_paper_law_small_dt",
    "test_track_command_writes_outputs", "test_robust_default_stable_where_paper_law_is_not")]
DESELECT: dict[str, list[str]] = {"core.controllers": SLOW_TRACKING, "core.robot": SLOW_TRACKING}

# every core target also runs the mutation-found edge cases of tests/test_core_edges.py
for _name, (_src, _tests) in TARGETS.items():
    if _name.startswith("core."):
        _tests.append("tests/test_core_edges.py")

STATUS_KILLED = {"killed", "timeout"}
#: copied beside the package and tests (and into mutmut's mutants/ by also_copy)
EXTRA_FILES = ("docs", "README.md", "configs")


def installed_path(repo_path: str) -> str:
    """``envs/x.py`` -> ``formation_marl/envs/x.py`` (the layout the tests import)."""
    first = repo_path.split("/", 1)[0]
    return f"formation_marl/{repo_path}" if first in MAPPED else repo_path


def copy_layout(dest: Path) -> Path:
    """A fresh ``dest`` holding the installed layout (``formation_marl/`` with the mapped
    folders inside it) and a copy of ``tests/``."""
    if dest.exists():
        shutil.rmtree(dest)
    dest.mkdir(parents=True)
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc")
    shutil.copytree(ROOT / "formation_marl", dest / "formation_marl", ignore=ignore)
    for folder in MAPPED:
        if not (dest / "formation_marl" / folder).exists():
            shutil.copytree(ROOT / folder, dest / "formation_marl" / folder, ignore=ignore)
    shutil.copytree(ROOT / "tests", dest / "tests", ignore=ignore)
    for extra in EXTRA_FILES:  # read by some tests (docs tables, README examples)
        src = ROOT / extra
        if src.is_dir():
            shutil.copytree(src, dest / extra, ignore=ignore)
        elif src.exists():
            shutil.copy2(src, dest / extra)
    return dest


def pytest_section() -> str:
    """pyproject's ``[tool.pytest.ini_options]`` section (markers, addopts)."""
    return _pytest_section(ROOT / "pyproject.toml")


def stage(name: str, sources: list[str], tests: list[str], workdir: Path) -> Path:
    """Fresh staging folder for one target: installed layout + tests + mutmut config."""
    dest = copy_layout(workdir / name)
    _write_config(dest, sources, tests, DESELECT.get(name, []))
    return dest


def _write_config(dest: Path, sources: list[str], tests: list[str],
                  deselect: list[str] = ()) -> None:
    def toml_list(items):
        return "[" + ", ".join(json.dumps(i) for i in items) + "]"

    (dest / "pyproject.toml").write_text(
        "[tool.mutmut]\n"
        'source_paths = ["formation_marl"]\n'
        f"only_mutate = {toml_list(sources)}\n"
        f"pytest_add_cli_args_test_selection = {toml_list(tests)}\n"
        f"also_copy = {toml_list(EXTRA_FILES)}\n"
        "pytest_add_cli_args = "
        + toml_list(["-m", "not slow", "-p", "no:cacheprovider",
                     *(arg for node in deselect for arg in ("--deselect", node))]) + "\n"
        "timeout_multiplier = 3.0\n"
        "timeout_constant = 5.0\n\n" + pytest_section(), encoding="utf-8")


def _pytest_section(pyproject: Path) -> str:
    text = pyproject.read_text(encoding="utf-8")
    m = re.search(r"^\[tool\.pytest\.ini_options\]\n(?:(?!^\[).*\n?)*", text, re.M)
    return m.group(0) if m else ""


def mutmut(args: list[str], cwd: Path, log=None) -> subprocess.CompletedProcess:
    env = dict(os.environ, OMP_NUM_THREADS="1", MKL_NUM_THREADS="1", PYTHONHASHSEED="0")
    env.pop("PYTHONPATH", None)
    return subprocess.run([sys.executable, "-m", "mutmut", *args], cwd=cwd, env=env,
                          stdout=log or subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


#: run in the staging folder: every mutant's status, and the diff of each one not killed
_RESULTS_SNIPPET = """
import json, sys
import mutmut.__main__ as mm
out = {}
for path in mm.walk_mutatable_files():
    data = mm.SourceFileMutationData(path=path)
    data.load()
    for key, code in data.exit_code_by_key.items():
        status = mm.status_by_exit_code[code]
        out[key] = {"status": status}
        if status not in KILLED and status != "not checked":
            out[key]["diff"] = mm.get_diff_for_mutant(key, path=path)
json.dump(out, sys.stdout)
"""


def results(dest: Path) -> dict[str, dict]:
    """mutant -> {"status", "diff" (not killed only)}, from mutmut's stored results (one
    process: ``mutmut show`` per mutant costs a second each)."""
    code = f"KILLED = {sorted(STATUS_KILLED)!r}\n" + _RESULTS_SNIPPET
    env = dict(os.environ)
    env.pop("PYTHONPATH", None)
    proc = subprocess.run([sys.executable, "-c", code], cwd=dest, env=env, text=True,
                          capture_output=True)
    if proc.returncode != 0:
        raise SystemExit(f"reading mutmut results in {dest} failed:\n{proc.stderr[-3000:]}")
    return json.loads(proc.stdout)


def run_target(name: str, sources: list[str], tests: list[str], workdir: Path,
               jobs: int, survivors_only: bool = False, only: list[str] | None = None,
               resume: bool = False) -> dict:
    """Mutate ``sources`` against ``tests`` and write the report. ``survivors_only``: keep
    the previous staging folder and its results, refresh its tests and re-run only the
    mutants not killed last time (after adding tests; the sources must be unchanged);
    with ``resume`` also the mutants an interrupted run left "not checked".
    ``only``: mutant-name globs (e.g. ``*FormationEnv*_read_world*``): a partial first pass;
    the other mutants stay "not checked" and are left out of the counts."""
    sources = [installed_path(s) for s in sources]
    missing = [s for s in sources if not (ROOT / _repo_path(s)).exists()]
    if missing:
        raise SystemExit(f"{name}: source file(s) not found: {missing} (edit TARGETS)")
    present = [t for t in tests if (ROOT / t).exists()]
    for t in sorted(set(tests) - set(present)):
        print(f"  warning: {name}: test file {t} not found, skipped", flush=True)
    if not present:
        raise SystemExit(f"{name}: none of its test files exist: {tests}")
    dest = workdir / name
    rerun: list[str] = []
    if survivors_only:
        rerun = _previous_survivors(dest, sources, resume)
        if not rerun:
            print(f"== {name}: no survivors to re-run", flush=True)
            return json.loads((dest / "report.json").read_text(encoding="utf-8"))
        shutil.rmtree(dest / "tests")
        shutil.copytree(ROOT / "tests", dest / "tests",
                        ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
        _write_config(dest, sources, present, DESELECT.get(name, []))
        (dest / "mutants" / "mutmut-stats.json").unlink(missing_ok=True)  # new tests: re-map
        what = "surviving or unchecked" if resume else "surviving"
        print(f"== {name}: re-running {len(rerun)} {what} mutants against {len(present)} "
              f"test file(s) (staging {dest})", flush=True)
    else:
        dest = stage(name, sources, present, workdir)
        rerun = list(only or [])
        print(f"== {name}: mutating {', '.join(sources)} against {len(present)} test file(s) "
              f"(staging {dest}){' only ' + ' '.join(rerun) if rerun else ''}", flush=True)
    started = time.time()
    with open(dest / "mutmut.log", "a" if rerun else "w", encoding="utf-8") as log:
        proc = mutmut(["run", "--max-children", str(jobs), *rerun], dest, log)
    wall = time.time() - started
    res = results(dest) if proc.returncode == 0 else {}
    if not res:
        tail = (dest / "mutmut.log").read_text(encoding="utf-8", errors="replace")[-3000:]
        raise SystemExit(f"{name}: mutmut run failed (exit {proc.returncode}); log tail:\n{tail}")
    unchecked = [m for m, r in res.items() if r["status"] == "not checked"]
    for m in unchecked:
        del res[m]
    counts: dict[str, int] = {}
    for r in res.values():
        counts[r["status"]] = counts.get(r["status"], 0) + 1
    killed = sum(n for st, n in counts.items() if st in STATUS_KILLED)
    survivors = {m: r for m, r in sorted(res.items(), key=lambda kv: _mutant_key(kv[0]))
                 if r["status"] not in STATUS_KILLED}
    report = {"target": name, "sources": sources, "tests": present, "total": len(res),
              "killed": killed, "killed_frac": killed / len(res), "counts": counts,
              "wall_s": round(wall, 1), "commit": _commit(), "only": only or None,
              "not_checked": len(unchecked), "survivors": survivors}
    (dest / "report.json").write_text(json.dumps(report, indent=1) + "\n", encoding="utf-8")
    (dest / "report.md").write_text(_markdown(report), encoding="utf-8")
    print(f"   {killed}/{len(res)} killed ({100 * killed / len(res):.1f} %), {counts}, "
          f"{wall:.0f} s; survivors in {dest / 'report.md'}", flush=True)
    return report


def _previous_survivors(dest: Path, sources: list[str], resume: bool = False) -> list[str]:
    if not (dest / "mutants").is_dir():
        raise SystemExit(f"--survivors: no previous run in {dest}; run the target first")
    for s in sources:
        if (dest / s).read_bytes() != (ROOT / _repo_path(s)).read_bytes():
            raise SystemExit(f"--survivors: {s} changed since the last run (mutant numbers "
                             "would not match); run the target again in full")
    skip = STATUS_KILLED if resume else STATUS_KILLED | {"not checked"}
    return [m for m, r in results(dest).items() if r["status"] not in skip]


def _repo_path(installed: str) -> str:
    parts = installed.split("/")
    if len(parts) > 2 and parts[0] == "formation_marl" and parts[1] in MAPPED:
        return "/".join(parts[1:])
    return installed


def _mutant_key(name: str):
    base, _, n = name.rpartition("__mutmut_")
    return base, int(n)


def _commit() -> str | None:
    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, text=True,
                              capture_output=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return None


def _markdown(r: dict) -> str:
    lines = [f"# Mutation report: {r['target']}", "",
             f"commit {r['commit']}; sources {', '.join(r['sources'])}; tests "
             f"{', '.join(r['tests'])}", "",
             f"**{r['killed']} / {r['total']} killed ({100 * r['killed_frac']:.1f} %)**; "
             f"counts {r['counts']}; {r['wall_s']} s", ""]
    for m, s in r["survivors"].items():
        lines += [f"## {m}: {s['status']}", "", "```diff", s["diff"], "```", ""]
    return "\n".join(lines)


def summary(workdir: Path) -> None:
    rows = []
    for p in sorted(workdir.glob("*/report.json")):
        r = json.loads(p.read_text(encoding="utf-8"))
        rows.append(r)
    if not rows:
        print(f"no reports under {workdir}")
        return
    print("| target | killed | total | killed % | not killed (by status) | commit |")
    print("|---|---|---|---|---|---|")
    for r in rows:
        rest = {k: v for k, v in r["counts"].items() if k not in STATUS_KILLED}
        print(f"| {r['target']} | {r['killed']} | {r['total']} | {100 * r['killed_frac']:.1f} |"
              f" {rest or '-'} | {r['commit']} |")


def ensure_mutmut(install: bool) -> None:
    try:
        import mutmut  # noqa: F401
    except ImportError:
        if not install:
            raise SystemExit(f"mutmut is not installed: pip install \"{MUTMUT_SPEC}\" "
                             "(or rerun with --install)") from None
        subprocess.run([sys.executable, "-m", "pip", "install", "-q", MUTMUT_SPEC], check=True)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("targets", nargs="*", help="target names or prefixes (see --list)")
    ap.add_argument("--list", action="store_true", help="list the targets and exit")
    ap.add_argument("--summary", action="store_true", help="table of the stored reports")
    ap.add_argument("--source", nargs="+", help="ad hoc target: source file(s) to mutate")
    ap.add_argument("--tests", nargs="+", help="ad hoc target: its fast test files")
    ap.add_argument("--name", default="adhoc", help="ad hoc target name")
    ap.add_argument("-j", "--jobs", type=int, default=1, help="mutmut --max-children")
    ap.add_argument("--workdir", type=Path, default=ROOT / "out" / "mutation")
    ap.add_argument("--install", action="store_true", help=f"pip install {MUTMUT_SPEC}")
    ap.add_argument("--only", nargs="+", metavar="GLOB",
                    help="only the mutants whose names match (partial first pass)")
    ap.add_argument("--survivors", action="store_true",
                    help="re-run only the mutants the last run of each target did not kill")
    ap.add_argument("--resume", action="store_true",
                    help="with --survivors: also run the mutants an interrupted run left "
                         "'not checked' (finish a partial run with the current tests)")
    a = ap.parse_args(argv)
    if a.resume and not a.survivors:
        ap.error("--resume needs --survivors")
    if a.list:
        for name, (src, tests) in TARGETS.items():
            print(f"{name}: {', '.join(src)}\n    tests: {' '.join(tests)}")
        return 0
    if a.summary:
        summary(a.workdir)
        return 0
    jobs = []
    if a.source:
        if not a.tests:
            ap.error("--source needs --tests")
        jobs.append((a.name, a.source, a.tests))
    for t in a.targets:
        chosen = [n for n in TARGETS if n == t or n.startswith(t + ".")]
        if not chosen:
            ap.error(f"unknown target {t!r}; choose from {list(TARGETS)}")
        jobs += [(n, *TARGETS[n]) for n in chosen]
    if not jobs:
        ap.error("name at least one target (or --list / --summary / --source)")
    ensure_mutmut(a.install)
    for name, src, tests in jobs:
        run_target(name, src, tests, a.workdir, a.jobs, survivors_only=a.survivors,
                   resume=a.resume, only=a.only)
    summary(a.workdir)
    return 0


if __name__ == "__main__":
    sys.exit(main())
