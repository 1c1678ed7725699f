"""The simulated world of one episode, in three parts a reader can hold in mind:

* :mod:`formation_marl.sim.physics` (:class:`~formation_marl.sim.physics.Physics`): the
  pymunk space, bodies, substeps with eq. (7)'s wheel forces, the no-slip constraint (3),
  velocity limits, kinematic leader and obstacles, and the robots' state (poses, velocities,
  torques, the state vector);
* :mod:`formation_marl.sim.sensors` (:class:`~formation_marl.sim.sensors.Sensing`): the range
  finders with their prefilter, and the step's scans;
* :mod:`formation_marl.sim.queries` (:class:`~formation_marl.sim.queries.Queries`): contacts,
  clearances, comms and the followers' per-step readout.

One :class:`World` is built per episode from a :class:`~formation_marl.sim.config.ScenarioConfig`
and the env's ``numpy.random.Generator`` (a fresh ``pymunk.Space`` each time: cached contact
impulses would otherwise break bit-exact replay). The private pymunk binding
(``pymunk._chipmunk``) is used only through :mod:`formation_marl.sim.fastcalls`.
"""

from __future__ import annotations

import numpy as np

from formation_marl.sim.config import ScenarioConfig
from formation_marl.sim.physics import (
    CAT_OBSTACLE,
    CAT_ROBOT,
    CAT_WALL,
    COLLISION_KINDS,
    COLLISION_SLOP,
    OBSTACLE_CT,
    ROBOT_CT,
    WALL_CT,
    ObstacleState,
    Physics,
)
from formation_marl.sim.queries import NO_OBSTACLE_CLEARANCE, FollowerReadout, Queries
from formation_marl.sim.sensors import Sensing

__all__ = ["CAT_OBSTACLE", "CAT_ROBOT", "CAT_WALL", "COLLISION_KINDS", "COLLISION_SLOP",
           "NO_OBSTACLE_CLEARANCE", "OBSTACLE_CT", "ROBOT_CT", "WALL_CT", "FollowerReadout",
           "ObstacleState", "World"]


class World(Queries, Sensing, Physics):
    """The simulated world of one episode: :class:`Physics` plus its sensing and queries.

    Attributes (besides :class:`Physics`'): ``ray_angles``: body-frame ray angles (rad,
    ascending), shape ``(n_rays,)``; ``range_finder``: the shared
    :class:`~formation_marl.sim.sensors.RangeFinder`.
    """

    def __init__(self, scenario: ScenarioConfig, rng: np.random.Generator):
        Physics.__init__(self, scenario, rng)
        self._init_queries()
        self._init_sensing(scenario)

    def __reduce_ex__(self, protocol):
        raise TypeError("World cannot be pickled or copied: it owns a pymunk space and direct C "
                        "handles into it (sim/fastcalls.py); build another World from the same "
                        "scenario and seed instead: World(scenario, np.random.default_rng(seed))")

    def __deepcopy__(self, memo):
        return self.__reduce_ex__(0)
