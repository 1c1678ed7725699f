"""formation-marl: leader-follower formation control with onboard range sensors.

Layers, one direction (each imports only from the ones before it):

1. ``formation_marl.core``      -- the paper's mathematics, pure numpy.
2. ``formation_marl.sim``       -- the pymunk physics world and range sensors.
3. ``formation_marl.envs``      -- the PettingZoo environment (thin adapter).
4. ``formation_marl.baselines`` -- policies: GOACM expert, APFM, floors, PPO wrappers.
5. ``formation_marl.evaluation``-- metrics, evaluation runs, reports.
6. ``formation_marl.train`` / ``formation_marl.commands`` -- training and the CLI.
"""

__version__ = "0.1.0"

__all__ = ["__version__"]
