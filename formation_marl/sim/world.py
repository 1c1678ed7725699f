"""The simulated world of one episode, in three parts a reader can hold in mind:

* :mod:`formation_marl.sim.physics` (:class:`~formation_marl.sim.physics.Physics`): the
  pymunk space, bodies, substeps with eq. (7)'s wheel forces, the no-slip constraint (3),
  velocity limits, kinematic leader and obstacles, and the robots' state;
* :mod:`formation_marl.sim.sensors` (:class:`~formation_marl.sim.sensors.Sensing`): the range
  finders with their prefilter;
* :mod:`formation_marl.sim.queries` (:class:`~formation_marl.sim.queries.Queries`): contacts,
  clearances and comms.

:class:`World` builds the three (``world.physics``, ``world.sensing``, ``world.queries``; the
last two read the first) and offers each fact of the current step through one accessor,
batched over the robots: :meth:`World.states` (poses, velocities), :meth:`World.scans` (range
readings) and :meth:`World.readout` (clearances, contacts, comms, torques). Each is computed
at most once per step (the scans draw their noise then).

One World is built per episode from a :class:`~formation_marl.sim.config.ScenarioConfig` and
the env's ``numpy.random.Generator`` (a fresh ``pymunk.Space`` each time: cached contact
impulses would otherwise break bit-exact replay). The private pymunk binding
(``pymunk._chipmunk``) is used only through :mod:`formation_marl.sim.fastcalls`.
"""

from __future__ import annotations

from typing import NamedTuple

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
    RobotStates,
)
from formation_marl.sim.queries import NO_OBSTACLE_CLEARANCE, Queries
from formation_marl.sim.sensors import Sensing

__all__ = ["CAT_OBSTACLE", "CAT_ROBOT", "CAT_WALL", "COLLISION_KINDS", "COLLISION_SLOP",
           "NO_OBSTACLE_CLEARANCE", "OBSTACLE_CT", "ROBOT_CT", "WALL_CT", "ObstacleState",
           "Readout", "RobotStates", "World"]


class Readout(NamedTuple):
    """What the World reports of every robot in a step besides its state and scans: lists
    with one Python value per robot, :attr:`World.names` order (leader first)."""

    clearance: list[float]                # m, hull to the nearest obstacle / wall surface
    nearest: list[int]                    # index into World.obstacles, -1 without obstacles
    comms: list[bool]                     # link to the formation leader up (leader: True)
    collided: list[bool]                  # touched anything during the last step
    contacts: list[tuple[int, int, int]]  # contacts begun since reset, per COLLISION_KINDS
    torque: list[tuple[float, float]]     # applied wheel torques (N m, right, left)
    disturbance: list[tuple[float, float]]  # tau_d of eq. (7) (N m, right, left)


class World:
    """The simulated world of one episode (module docstring).

    Attributes: ``physics``, ``sensing``, ``queries`` (the three parts); ``scenario``,
    ``params``, ``names`` (``("leader", "follower_0", ...)``), ``followers``, ``obstacles``
    (:class:`ObstacleState` in config order, updated in place), ``ray_angles`` (body-frame
    ray angles, rad, ascending, ``(n_rays,)``).
    """

    def __init__(self, scenario: ScenarioConfig, rng: np.random.Generator):
        self.physics = physics = Physics(scenario, rng)
        self.queries = Queries(physics)
        self.sensing = Sensing(physics)
        self.scenario = scenario
        self.params = physics.params
        self.names = physics.names
        self.followers = physics.followers
        self.obstacles = physics.obstacles
        self.ray_angles = self.sensing.ray_angles
        self._facts: dict[str, object] = {}  # the current step's states, scans, readout

    @property
    def t(self) -> float:
        """Time since reset (s)."""
        return self.physics.t

    @property
    def step_count(self) -> int:
        """Control periods taken since reset."""
        return self.physics.step_count

    def step(self, torques: dict[str, np.ndarray] | np.ndarray) -> None:
        """Advance one control period (:meth:`Physics.step <formation_marl.sim.physics.
        Physics.step>`: torques per follower, checked before any state changes)."""
        self.physics.step(torques)
        self._facts = {}

    def states(self) -> RobotStates:
        """Poses ``(R, 3)`` and body velocities ``(R, 2)`` of every robot now
        (:class:`~formation_marl.sim.physics.RobotStates`, :attr:`names` order); read-only."""
        facts = self._facts
        if "states" not in facts:
            s = self.physics.states()
            s.poses.flags.writeable = s.velocities.flags.writeable = False
            facts["states"] = s
        return facts["states"]

    def scans(self) -> np.ndarray:
        """Range-finder readings ``(n_followers, n_rays)`` (m, :attr:`followers` order; rays
        at :attr:`ray_angles`), read-only. Noisy scans are drawn once per step, on the first
        call."""
        facts = self._facts
        if "scans" not in facts:
            s = self.sensing.scans()
            s.flags.writeable = False
            facts["scans"] = s
        return facts["scans"]

    def readout(self) -> Readout:
        """The step's :class:`Readout` of every robot."""
        facts = self._facts
        if "readout" not in facts:
            robots = self.physics.robots
            clearance, nearest = self.queries.clearances()
            collided, contacts = self.queries.contacts()
            facts["readout"] = Readout(clearance, nearest, self.queries.comms(), collided,
                                       contacts, [rb.tau_f for rb in robots],
                                       [rb.tau_d_f for rb in robots])
        return facts["readout"]

    def __reduce_ex__(self, protocol):
        raise TypeError("World cannot be pickled or copied: it owns a pymunk space and direct C "
                        "handles into it (sim/fastcalls.py); build another World from the same "
                        "scenario and seed instead: World(scenario, np.random.default_rng(seed))")

    def __deepcopy__(self, memo):
        return self.__reduce_ex__(0)
