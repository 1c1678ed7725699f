"""Layer rule: formation_marl.core is pure numpy (docs/architecture.md)."""

import pkgutil
import subprocess
import sys

import formation_marl.core

FORBIDDEN = ("pymunk", "gymnasium", "pettingzoo", "torch", "stable_baselines3", "pygame",
             "yaml", "matplotlib")


def core_modules() -> list[str]:
    return sorted(f"formation_marl.core.{m.name}"
                  for m in pkgutil.iter_modules(formation_marl.core.__path__))


def test_core_has_the_paper_modules():
    mods = core_modules()
    for name in ("angles", "formation", "sensing", "goacm", "apfm"):
        assert f"formation_marl.core.{name}" in mods


def test_core_imports_no_heavy_frameworks():
    mods = core_modules()
    code = (
        "import importlib, json, sys\n"
        f"for m in {mods!r}:\n"
        "    importlib.import_module(m)\n"
        f"print(json.dumps([n for n in {FORBIDDEN!r} if n in sys.modules]))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]", f"core imported {out.stdout.strip()}"
