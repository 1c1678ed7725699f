"""formation-marl: leader-follower formation control with onboard range sensors.

Layers, one direction (each imports only from the ones before it):

1. ``formation_marl.core``      -- the paper's mathematics, pure numpy.
2. ``formation_marl.sim``       -- the pymunk physics world and range sensors.
3. ``formation_marl.envs``      -- the task (observations, rewards, episode end) and the
   PettingZoo adapter.
4. ``formation_marl.baselines`` -- policies: GOACM expert, APFM, floors, PPO wrappers.
5. ``formation_marl.evaluation``-- metrics, evaluation runs, reports.
6. ``formation_marl.train`` / ``formation_marl.commands`` -- training and the CLI.

Four subpackages live in top-level folders of the source tree (``envs/``, ``baselines/``,
``train/``, ``configs/``) and are mapped under ``formation_marl`` by the installer
(``pyproject.toml`` ``[tool.setuptools.package-dir]``). When this package is imported from a
source checkout (for instance ``python -m formation_marl`` or a script run from the checkout
root, where the checkout's ``formation_marl/`` folder comes first on ``sys.path`` and shadows
the installed package), :class:`_CheckoutSubpackages` maps the same four folders, so the
checkout behaves like the installed package.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

__version__ = "0.1.0"

__all__ = ["__version__"]

#: ``formation_marl.<name>`` -> top-level source folder (pyproject's package-dir mapping).
CHECKOUT_SUBPACKAGES = {"envs": "envs", "baselines": "baselines", "train": "train",
                        "configs": "configs"}


class _CheckoutSubpackages:
    """Meta-path finder of the package-dir-mapped subpackages of a source checkout."""

    def __init__(self, root: Path):
        self.root = root

    def find_spec(self, fullname: str, path=None, target=None):
        parent, _, child = fullname.rpartition(".")
        if parent != __name__ or child not in CHECKOUT_SUBPACKAGES:
            return None
        folder = self.root / CHECKOUT_SUBPACKAGES[child]
        return importlib.util.spec_from_file_location(
            fullname, folder / "__init__.py", submodule_search_locations=[str(folder)])


def _map_checkout_subpackages() -> None:
    here = Path(__file__).resolve().parent
    root = here.parent
    if (here / "envs").is_dir() or not (root / "pyproject.toml").is_file():
        return  # an installed package (the subpackages sit inside it)
    if not all((root / folder / "__init__.py").is_file()
               for folder in CHECKOUT_SUBPACKAGES.values()):
        return
    if not any(isinstance(f, _CheckoutSubpackages) for f in sys.meta_path):
        # first: an editable install of another checkout must not supply these four
        sys.meta_path.insert(0, _CheckoutSubpackages(root))


_map_checkout_subpackages()
