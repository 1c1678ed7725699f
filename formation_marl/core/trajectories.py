"""Scripted reference trajectories (pure numpy): the leader's eq. (42) and moving obstacles.

Every trajectory maps time ``t`` (s) to a planar state with analytic derivatives:

* ``position(t)`` -> (x, y) in m
* ``velocity(t)`` -> (xdot, ydot) in m/s
* ``acceleration(t)`` -> (xddot, yddot) in m/s^2
* ``pose(t)`` -> (x, y, theta): theta is the direction of travel (rad)
* ``unicycle(t)`` -> (v, w): forward speed (m/s) and turn rate (rad/s) of a unicycle following
  the path, ``v = |pdot|``, ``w = (xdot yddot - ydot xddot) / |pdot|^2``.

Kinds (all used by the paper):

* :class:`Sinusoid` -- ``x = x0 + vx t``, ``y = y0 + A sin(omega t + phase)``; eq. (42) is
  ``Sinusoid(vx=0.38, amplitude=1.5, omega=0.18)``.
* :class:`Linear`   -- ``p = p0 + v t``; eqs. (43)-(44).
* :class:`Piecewise` -- straight segments with a constant acceleration each, joined by
  in-place reversals of direction (the Fig. 31 obstacle that turns 180 degrees and accelerates).
* :class:`Stationary` -- a fixed point.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

#: Squared speed (m^2/s^2) below which :meth:`Trajectory.unicycle` reports the path at rest.
REST_SPEED2 = 1e-12


class Trajectory:
    """Base class. Subclasses provide ``position_xy``, ``velocity_xy`` and ``acceleration_xy``
    (``t`` in s -> a pair of Python floats, written with :mod:`math`: the World evaluates every
    kinematic body several times per control period); the array methods and ``unicycle``
    follow from them."""

    def position_xy(self, t: float) -> tuple[float, float]:  # pragma: no cover - abstract
        raise NotImplementedError

    def velocity_xy(self, t: float) -> tuple[float, float]:  # pragma: no cover - abstract
        raise NotImplementedError

    def acceleration_xy(self, t: float) -> tuple[float, float]:  # pragma: no cover - abstract
        raise NotImplementedError

    def position(self, t: float) -> np.ndarray:
        return np.array(self.position_xy(t))

    def velocity(self, t: float) -> np.ndarray:
        return np.array(self.velocity_xy(t))

    def acceleration(self, t: float) -> np.ndarray:
        return np.array(self.acceleration_xy(t))

    def pose(self, t: float) -> np.ndarray:
        """(x, y, theta) with theta the direction of travel (kept from t=0 direction if at rest)."""
        p = self.position(t)
        v = self.velocity(t)
        if float(np.hypot(v[0], v[1])) < 1e-9:
            v = self.velocity(t + 1e-3)
        theta = float(np.arctan2(v[1], v[0])) if np.hypot(v[0], v[1]) > 1e-9 else 0.0
        return np.array([p[0], p[1], theta])

    def unicycle(self, t: float) -> tuple[float, float]:
        """(v, w): speed along the path (m/s) and turn rate (rad/s)."""
        vx, vy = self.velocity_xy(t)
        ax, ay = self.acceleration_xy(t)
        speed2 = vx ** 2 + vy ** 2
        if speed2 < REST_SPEED2:
            return 0.0, 0.0
        return math.sqrt(speed2), (vx * ay - vy * ax) / speed2


@dataclass(frozen=True)
class Stationary(Trajectory):
    x0: float = 0.0
    y0: float = 0.0

    def position_xy(self, t: float) -> tuple[float, float]:
        return self.x0, self.y0

    def velocity_xy(self, t: float) -> tuple[float, float]:
        return 0.0, 0.0

    def acceleration_xy(self, t: float) -> tuple[float, float]:
        return 0.0, 0.0


@dataclass(frozen=True)
class Linear(Trajectory):
    """Constant velocity: ``p(t) = (x0 + vx t, y0 + vy t)`` (eqs. 43-44)."""

    x0: float = 0.0
    y0: float = 0.0
    vx: float = 0.0
    vy: float = 0.0

    def position_xy(self, t: float) -> tuple[float, float]:
        return self.x0 + self.vx * t, self.y0 + self.vy * t

    def velocity_xy(self, t: float) -> tuple[float, float]:
        return self.vx, self.vy

    def acceleration_xy(self, t: float) -> tuple[float, float]:
        return 0.0, 0.0


@dataclass(frozen=True)
class Sinusoid(Trajectory):
    """``x = x0 + vx t``, ``y = y0 + amplitude sin(omega t + phase)`` (eq. 42 with defaults).

    Optionally rotated by ``heading`` (rad) about (x0, y0), so obstacles can oscillate across
    any direction.
    """

    vx: float = 0.38
    amplitude: float = 1.5
    omega: float = 0.18
    x0: float = 0.0
    y0: float = 0.0
    phase: float = 0.0
    heading: float = 0.0

    @cached_property
    def _cos_sin(self) -> tuple[float, float]:
        return math.cos(self.heading), math.sin(self.heading)

    def _rot(self, lx: float, ly: float) -> tuple[float, float]:
        c, s = self._cos_sin
        return c * lx - s * ly, s * lx + c * ly

    def position_xy(self, t: float) -> tuple[float, float]:
        x, y = self._rot(self.vx * t, self.amplitude * math.sin(self.omega * t + self.phase))
        return x + self.x0, y + self.y0

    def velocity_xy(self, t: float) -> tuple[float, float]:
        return self._rot(self.vx,
                         self.amplitude * self.omega * math.cos(self.omega * t + self.phase))

    def acceleration_xy(self, t: float) -> tuple[float, float]:
        return self._rot(0.0, -self.amplitude * self.omega ** 2
                         * math.sin(self.omega * t + self.phase))


@dataclass(frozen=True)
class Segment:
    """One piece of a :class:`Piecewise` path: from its start point, move along ``heading``
    (rad) with initial speed ``speed`` (m/s) and constant ``accel`` (m/s^2) for ``duration`` s."""

    duration: float
    heading: float
    speed: float
    accel: float = 0.0


@dataclass(frozen=True)
class Piecewise(Trajectory):
    """Straight segments joined end to end; the last one continues past its duration.

    A 180-degree turn is two consecutive segments with opposite headings (the obstacle stops
    and reverses at the joint when the first segment's final speed is zero, or reverses
    instantly otherwise).
    """

    x0: float
    y0: float
    segments: tuple[Segment, ...]

    @cached_property
    def _pieces(self) -> tuple[tuple[float, ...], ...]:
        """Per segment ``(duration, speed, accel, cos heading, sin heading, start x, start y)``."""
        if not self.segments:
            raise ValueError("Piecewise trajectory needs at least one segment")
        out, x, y = [], float(self.x0), float(self.y0)
        for seg in self.segments:
            ch, sh = math.cos(seg.heading), math.sin(seg.heading)
            out.append((seg.duration, seg.speed, seg.accel, ch, sh, x, y))
            d = seg.speed * seg.duration + 0.5 * seg.accel * seg.duration ** 2
            x, y = x + d * ch, y + d * sh
        return tuple(out)

    def _locate(self, t: float) -> tuple[tuple[float, ...], float]:
        """The segment containing ``t`` and the time into it."""
        pieces = self._pieces
        t = max(float(t), 0.0)
        last = len(pieces) - 1
        for i, piece in enumerate(pieces):
            if t <= piece[0] or i == last:
                return piece, t
            t -= piece[0]
        raise AssertionError  # unreachable: the last piece always matches

    def position_xy(self, t: float) -> tuple[float, float]:
        (_, speed, accel, ch, sh, x, y), tau = self._locate(t)
        d = speed * tau + 0.5 * accel * tau ** 2
        return x + d * ch, y + d * sh

    def velocity_xy(self, t: float) -> tuple[float, float]:
        (_, speed, accel, ch, sh, _, _), tau = self._locate(t)
        v = speed + accel * tau
        return v * ch, v * sh

    def acceleration_xy(self, t: float) -> tuple[float, float]:
        (_, _, accel, ch, sh, _, _), _ = self._locate(t)
        return accel * ch, accel * sh


def paper_leader_reference() -> Sinusoid:
    """Eq. (42): ``x0 = 0.38 t``, ``y0 = 1.5 sin(0.18 t)``."""
    return Sinusoid(vx=0.38, amplitude=1.5, omega=0.18)
