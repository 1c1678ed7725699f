"""Public, non-privileged description of one follower agent of ``formation_v0``.

An :class:`AgentSpec` holds only what the robot itself knows (its own parameters, its sensor,
its formation link and the layout of its observation vector). Policies are built from it
(``docs/architecture.md``, "Env contract"); nothing in it reveals the world state.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from formation_marl.core.formation import FormationLink
from formation_marl.core.robot import RobotParams


class ObsSlices(Mapping):
    """Read-only, picklable mapping ``block name -> slice`` (layout order)."""

    __slots__ = ("_d",)

    def __init__(self, slices: Mapping[str, slice]):
        object.__setattr__(self, "_d", dict(slices))

    def __getitem__(self, key: str) -> slice:
        try:
            return self._d[key]
        except KeyError:
            raise KeyError(f"unknown observation block {key!r}; blocks: {list(self._d)}") from None

    def __iter__(self):
        return iter(self._d)

    def __len__(self) -> int:
        return len(self._d)

    def __setattr__(self, name, value):
        raise AttributeError("ObsSlices is read-only")

    def __reduce__(self):
        return (ObsSlices, (self._d,))

    def __repr__(self) -> str:
        return f"ObsSlices({self._d!r})"


@dataclass(frozen=True, eq=False)
class AgentSpec:
    """What follower ``agent`` knows about itself (SI units).

    Attributes:
        agent: agent name (``"follower_0"``, ...).
        robot: the robot's physical parameters (:class:`~formation_marl.core.robot.RobotParams`).
        dt: control period (s): one env step = one zero-order-hold torque command.
        tau_max: wheel torque limit (N m); the action ``a in [-1, 1]^2`` maps to ``a * tau_max``.
        v_max: the follower's linear velocity constraint (m/s) used by the controllers.
        w_max: the follower's angular velocity constraint (rad/s).
        ray_angles: body-frame range-finder ray angles (rad, ascending, CCW positive).
        r_d: range-finder maximum range (m); a reading of ``r_d`` means "no hit".
        r_p: radius of the protected shell (m), paper Section 3 / Fig. 4.
        r_s: safe-line length (m), paper Section 3.1.1 (``r_s >= r_p``).
        leader: name of this follower's formation leader ``R_{i-1}`` (eq. (8)).
        l: desired leader distance ``l_i0`` (m), eq. (8).
        beta: desired bearing ``beta_i0`` (rad), eq. (8).
        comms_range: radio range (m): the link to the leader / another follower is up when the
            two robots are at most this far apart.
        body_radius: radius of the robot's own circular hull (m).
        obstacle_radius: radius (m) of the moving circular obstacles, or ``None`` if the scenario
            has none. Paper Section 3.1.2 assumes it known ("circle shape with known radius");
            this is a documented sensor assumption, not world state.
        neighbours: the other followers, in the fixed order of the ``neighbours`` observation
            block.
        obs_slices: observation layout, name -> slice into the flat float32 observation
            (see the ``FormationEnv`` docstring table). Read-only mapping.
        obs_size: length of the flat observation vector.
    """

    agent: str
    robot: RobotParams
    dt: float
    tau_max: float
    v_max: float
    w_max: float
    ray_angles: tuple[float, ...]
    r_d: float
    r_p: float
    r_s: float
    leader: str
    l: float
    beta: float
    comms_range: float
    body_radius: float
    obstacle_radius: float | None
    neighbours: tuple[str, ...]
    obs_slices: Mapping[str, slice]
    obs_size: int

    @property
    def n_rays(self) -> int:
        """Number of range-finder rays."""
        return len(self.ray_angles)

    @property
    def ray_angles_array(self) -> np.ndarray:
        """Ray angles as a read-only float64 array (rad)."""
        arr = np.asarray(self.ray_angles, dtype=float)
        arr.flags.writeable = False
        return arr

    @property
    def link(self) -> FormationLink:
        """This follower's eq. (8) formation link ``(leader, l, beta)``."""
        return FormationLink(leader=self.leader, l=self.l, beta=self.beta)

    def neighbour_slice(self, other: str) -> slice:
        """Slice of ``(dx, dy, dtheta, present)`` of follower ``other`` in the observation."""
        if other not in self.neighbours:
            raise KeyError(f"{other!r} is not a neighbour of {self.agent!r}; "
                           f"neighbours: {list(self.neighbours)}")
        start = self.obs_slices["neighbours"].start + 4 * self.neighbours.index(other)
        return slice(start, start + 4)
