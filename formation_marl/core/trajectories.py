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

from dataclasses import dataclass

import numpy as np

#: Squared speed (m^2/s^2) below which :meth:`Trajectory.unicycle` reports the path at rest.
REST_SPEED2 = 1e-12


class Trajectory:
    """Base class: subclasses provide position/velocity/acceleration."""

    def position(self, t: float) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    def velocity(self, t: float) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    def acceleration(self, t: float) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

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
        v = self.velocity(t)
        a = self.acceleration(t)
        speed2 = float(v[0] ** 2 + v[1] ** 2)
        if speed2 < REST_SPEED2:
            return 0.0, 0.0
        return float(np.sqrt(speed2)), float((v[0] * a[1] - v[1] * a[0]) / speed2)


@dataclass(frozen=True)
class Stationary(Trajectory):
    x0: float = 0.0
    y0: float = 0.0

    def position(self, t: float) -> np.ndarray:
        return np.array([self.x0, self.y0])

    def velocity(self, t: float) -> np.ndarray:
        return np.zeros(2)

    def acceleration(self, t: float) -> np.ndarray:
        return np.zeros(2)


@dataclass(frozen=True)
class Linear(Trajectory):
    """Constant velocity: ``p(t) = (x0 + vx t, y0 + vy t)`` (eqs. 43-44)."""

    x0: float = 0.0
    y0: float = 0.0
    vx: float = 0.0
    vy: float = 0.0

    def position(self, t: float) -> np.ndarray:
        return np.array([self.x0 + self.vx * t, self.y0 + self.vy * t])

    def velocity(self, t: float) -> np.ndarray:
        return np.array([self.vx, self.vy])

    def acceleration(self, t: float) -> np.ndarray:
        return np.zeros(2)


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

    def _rot(self, v: np.ndarray) -> np.ndarray:
        c, s = np.cos(self.heading), np.sin(self.heading)
        return np.array([c * v[0] - s * v[1], s * v[0] + c * v[1]])

    def position(self, t: float) -> np.ndarray:
        local = np.array([self.vx * t, self.amplitude * np.sin(self.omega * t + self.phase)])
        return self._rot(local) + np.array([self.x0, self.y0])

    def velocity(self, t: float) -> np.ndarray:
        return self._rot(np.array([
            self.vx, self.amplitude * self.omega * np.cos(self.omega * t + self.phase)]))

    def acceleration(self, t: float) -> np.ndarray:
        return self._rot(np.array([
            0.0, -self.amplitude * self.omega ** 2 * np.sin(self.omega * t + self.phase)]))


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

    def _locate(self, t: float) -> tuple[np.ndarray, Segment, float]:
        start = np.array([self.x0, self.y0], dtype=float)
        t = max(float(t), 0.0)
        for i, seg in enumerate(self.segments):
            last = i == len(self.segments) - 1
            if t <= seg.duration or last:
                return start, seg, t
            d = seg.speed * seg.duration + 0.5 * seg.accel * seg.duration ** 2
            start = start + d * np.array([np.cos(seg.heading), np.sin(seg.heading)])
            t -= seg.duration
        raise ValueError("Piecewise trajectory needs at least one segment")

    def position(self, t: float) -> np.ndarray:
        start, seg, tau = self._locate(t)
        d = seg.speed * tau + 0.5 * seg.accel * tau ** 2
        return start + d * np.array([np.cos(seg.heading), np.sin(seg.heading)])

    def velocity(self, t: float) -> np.ndarray:
        _, seg, tau = self._locate(t)
        s = seg.speed + seg.accel * tau
        return s * np.array([np.cos(seg.heading), np.sin(seg.heading)])

    def acceleration(self, t: float) -> np.ndarray:
        _, seg, _ = self._locate(t)
        return seg.accel * np.array([np.cos(seg.heading), np.sin(seg.heading)])


def paper_leader_reference() -> Sinusoid:
    """Eq. (42): ``x0 = 0.38 t``, ``y0 = 1.5 sin(0.18 t)``."""
    return Sinusoid(vx=0.38, amplitude=1.5, omega=0.18)
