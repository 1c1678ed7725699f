"""One robot's row of the World's batched facts (``World.states``, ``scans``, ``readout``),
for tests that look at a single robot by name."""

from __future__ import annotations

import numpy as np

from formation_marl.core.robot import wheel_speeds
from formation_marl.sim.world import COLLISION_KINDS, World


def row(w: World, name: str) -> int:
    return w.names.index(name)


def pose(w: World, name: str) -> np.ndarray:
    """``(x, y, theta)`` of robot ``name`` (a copy)."""
    return w.states().poses[row(w, name)].copy()


def velocity(w: World, name: str) -> np.ndarray:
    """``(v, w)`` of robot ``name`` (a copy)."""
    return w.states().velocities[row(w, name)].copy()


def scan(w: World, name: str) -> np.ndarray:
    """Range-finder reading of follower ``name`` (a copy)."""
    return w.scans()[w.followers.index(name)].copy()


def fact(w: World, field: str, name: str):
    """``World.readout()``'s ``field`` of robot ``name``."""
    return getattr(w.readout(), field)[row(w, name)]


def contacts(w: World, name: str) -> dict[str, int]:
    """Contacts begun since reset per kind of robot ``name``."""
    return dict(zip(COLLISION_KINDS, fact(w, "contacts", name), strict=True))


def wheels(w: World, name: str) -> np.ndarray:
    """Wheel speeds ``(right, left)`` (rad/s) of robot ``name``: eq. (2) of its velocity."""
    return wheel_speeds(*velocity(w, name), w.params)
