"""The distribution installs non-editably and everything lives under ``formation_marl``."""

from __future__ import annotations

import os
import re
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SUBPACKAGES = [
    "formation_marl.core",
    "formation_marl.sim",
    "formation_marl.envs",
    "formation_marl.baselines",
    "formation_marl.train",
    "formation_marl.evaluation",
    "formation_marl.commands",
    "formation_marl.configs",
]


def test_readme_test_command_is_what_ci_runs():
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    match = re.search(r"### Run the tests\s*```bash\n(.+?)\n```", readme, re.S)
    assert match, "README.md must have a '### Run the tests' section with a bash block"
    command = match.group(1).strip()
    ci = (ROOT / ".ci" / "run").read_text(encoding="utf-8")
    assert command in ci.splitlines(), f"{command!r} is not a line of .ci/run"
    assert "torch==2.13.0" in ci and "torch==2.13.0" in readme


def test_pyproject_packages_cover_every_source_dir():
    """Every directory with an __init__.py under the mapped folders is listed in pyproject."""
    text = (ROOT / "pyproject.toml").read_text(encoding="utf-8")
    mapping = {"envs": "formation_marl.envs", "baselines": "formation_marl.baselines",
               "train": "formation_marl.train", "configs": "formation_marl.configs",
               "formation_marl": "formation_marl"}
    missing = []
    for top, dotted in mapping.items():
        for init in (ROOT / top).rglob("__init__.py"):
            rel = init.parent.relative_to(ROOT / top).parts
            name = ".".join((dotted, *rel))
            if f'"{name}"' not in text:
                missing.append(name)
    assert not missing, f"packages missing from pyproject [tool.setuptools] packages: {missing}"


@pytest.mark.slow
def test_non_editable_install_in_fresh_venv(tmp_path):
    """Build the wheel, install it (no -e) into a brand-new venv, import and run the CLI."""
    wheel_dir = tmp_path / "wheel"
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w",
                    str(wheel_dir), str(ROOT)], check=True, cwd=tmp_path)
    (wheel,) = wheel_dir.glob("formation_marl-*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    tops = {n.split("/")[0] for n in names}
    assert tops <= {"formation_marl", f"{wheel.name.split('-')[0]}-{wheel.name.split('-')[1]}"
                    ".dist-info"}, f"wheel installs top-level names {sorted(tops)}"
    assert any(n.startswith("formation_marl/configs/scenarios/") and n.endswith(".yaml")
               for n in names), "scenario YAML files are not packaged"

    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True)
    vpy = venv / "bin" / "python"
    site = subprocess.run([str(vpy), "-c", "import sysconfig; print(sysconfig.get_paths()"
                           "['purelib'])"], check=True, capture_output=True, text=True
                          ).stdout.strip()
    # Install the wheel with this interpreter's pip into the new venv, no deps...
    subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--target",
                    site, str(wheel)], check=True)
    # ...and let the new venv find the third-party dependencies (after its own site-packages).
    (Path(site) / "_outer_deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")

    code = (
        "import importlib, formation_marl, sys\n"
        f"mods = {SUBPACKAGES!r}\n"
        "for m in mods: importlib.import_module(m)\n"
        f"assert formation_marl.__file__.startswith({site!r}), formation_marl.__file__\n"
        "import importlib.util as u\n"
        "for bad in ('envs', 'baselines', 'train', 'configs'):\n"
        "    spec = u.find_spec(bad)\n"
        f"    assert spec is None or not str(spec.origin).startswith({site!r}), bad\n"
        "from formation_marl.sim.scenarios import list_scenarios\n"
        "assert 'paper_static' in list_scenarios()\n"
        "print('ok')\n"
    )
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH",)}
    out = subprocess.run([str(vpy), "-c", code], cwd=tmp_path, capture_output=True, text=True,
                         env=env)
    assert out.returncode == 0, out.stderr
    cli = subprocess.run([str(vpy), "-m", "formation_marl", "--help"], cwd=tmp_path,
                         capture_output=True, text=True, env=env)
    assert cli.returncode == 0 and "track" in cli.stdout, cli.stderr
    run = subprocess.run([str(vpy), "-m", "formation_marl", "track", "--duration", "2",
                          "--out", str(tmp_path / "track")], cwd=tmp_path,
                         capture_output=True, text=True, env={**env, "MPLBACKEND": "Agg"})
    assert run.returncode == 0, run.stderr
    assert any((tmp_path / "track").iterdir())


def _readme_example() -> str:
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    match = re.search(r"## A short example\s*```python\n(.+?)\n```", readme, re.S)
    assert match, "README.md must have a '## A short example' section with a python block"
    return match.group(1)


# Run from the checkout root as a non-editable install would be: setuptools' editable finder
# (if this venv has one) is removed first, so only the checkout's own folders can supply
# formation_marl.envs etc.
_NO_EDITABLE = ("import sys\n"
                "sys.meta_path[:] = [f for f in sys.meta_path if not\n"
                "                    getattr(f, '__module__', '').startswith('__editable__')]\n")


def test_readme_example_runs_from_the_checkout_root():
    code = _NO_EDITABLE + "import formation_marl\n" + _readme_example()
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True,
                         text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    float(out.stdout.strip().splitlines()[-1])  # prints the final distance error (m)
    check = subprocess.run([sys.executable, "-c", _NO_EDITABLE + (
        "import formation_marl, formation_marl.envs as e, formation_marl.configs as c\n"
        "print(formation_marl.__file__, e.__file__, c.__file__)")],
        cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert check.returncode == 0, check.stderr
    files = check.stdout.split()
    assert files == [str(ROOT / "formation_marl" / "__init__.py"),
                     str(ROOT / "envs" / "__init__.py"), str(ROOT / "configs" / "__init__.py")]


def test_python_dash_m_runs_from_the_checkout_root(tmp_path):
    """``python -m formation_marl evaluate ...`` (it imports the env and the policies)."""
    args = ["formation_marl", "evaluate", "--scenario", "paper_static", "--policy", "zero",
            "--episodes", "1", "--max-cycles", "3", "--out", str(tmp_path / "eval")]
    code = _NO_EDITABLE + (f"import runpy\nsys.argv = {args!r}\n"
                           "runpy.run_module('formation_marl', run_name='__main__')\n")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True,
                         text=True, timeout=300, env={**os.environ, "MPLBACKEND": "Agg"})
    assert out.returncode == 0, out.stderr
    assert (tmp_path / "eval" / "summary.json").is_file()


def test_checkout_mapping_is_pyprojects_package_dir():
    from formation_marl import CHECKOUT_SUBPACKAGES

    text = (ROOT / "pyproject.toml").read_text(encoding="utf-8")
    block = re.search(r"\[tool\.setuptools\.package-dir\]\n(.+?)\n\n", text, re.S).group(1)
    mapping = dict(re.findall(r'"formation_marl\.(\w+)" = "(\w+)"', block))
    assert mapping == CHECKOUT_SUBPACKAGES
