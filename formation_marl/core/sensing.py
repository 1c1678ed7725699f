"""Measured range-finder model (paper Section 2.3, Fig. 3): rays -> intersection sets.

Input convention (the sensor of the simulator): per robot, ``ranges`` (n,) in m where the
value ``max_range`` (``r_d``) means "no hit", measured along known BODY-frame ray ``angles``
(n,) in rad (x forward, y left, counter-clockwise positive) sorted ascending.

Clockwise numbering (paper: "A_1 ... A_n are numbered in a clockwise direction"). Within an
:class:`Intersections` set, ``A_1`` is the counter-clockwise-most hit and each next point is the
next hit met when sweeping CLOCKWISE (decreasing body angle) through the occupied sector; ``A_n``
is the clockwise-most hit. For a set that straddles the back of the robot (angles near +-pi)
the sweep is continuous through +-pi, so stored (wrapped) angles decrease except for one jump of
+2 pi. Formally (:func:`clockwise_order`): for a limited field of view the sweep starts at the
left edge of the view (the largest ray angle), so ``A_1`` is the leftmost hit and ``A_n`` the
rightmost one; for a 360-degree view it starts just clockwise of the LARGEST empty angular gap
between the hits. When the robot sees an obstacle in front, ``A_1`` is on its left, ``A_n`` on
its right.

Grouping. Consecutive hit rays (neighbours in the ray list; for a 360-degree field of view also
the last and first ray) belong to the same obstacle when their hit points are closer than a gap
threshold. The default threshold for the pair ``(i, i+1)`` is::

    gap_factor * max(r_i, r_{i+1}) * 2 sin(|dphi| / 2) + gap_floor

i.e. ``gap_factor`` times the chord between the two rays at the larger range. A flat surface
seen at incidence angle ``psi`` from its normal produces a spacing of about
``r dphi / cos(psi)``, so ``gap_factor = 3`` keeps surfaces up to ~70 degrees of incidence in one
group while separating obstacles whose gap is wider than ~3 ray spacings. A no-hit ray between
two hits always splits. Pass ``gap`` (m) to use one absolute threshold instead.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from formation_marl.core.angles import TWO_PI, body_to_world, wrap_angle

#: ranges >= max_range * (1 - NO_HIT_RTOL) count as "no hit".
NO_HIT_RTOL = 1e-9


def _wrap_array(angles_rad) -> np.ndarray:
    """``wrap_angle`` on an array (always a fresh 1-D float array)."""
    return np.atleast_1d(np.array(wrap_angle(np.asarray(angles_rad, dtype=float)), dtype=float))


def clockwise_order(angles_rad, start_angle: float | None = None) -> np.ndarray:
    """Index order of ``angles_rad`` (rad) for a clockwise sweep (decreasing angle).

    ``start_angle`` (rad) given: the sweep starts there and goes clockwise, i.e. the order of
    increasing ``(start_angle - phi) mod 2 pi`` (use the left edge of a limited field of view,
    the largest ray angle). ``None`` (360-degree field of view): the sweep starts at the
    counter-clockwise end of the occupied sector, i.e. at the hit just clockwise of the LARGEST
    empty angular gap between hits. Ties between equally large gaps pick the first in
    ascending-angle order (deterministic).
    """
    a = _wrap_array(angles_rad)
    n = a.size
    if n <= 1:
        return np.arange(n)
    if start_angle is not None:
        key = np.mod(float(start_angle) - a, TWO_PI)
        key[np.isclose(key, TWO_PI, rtol=0.0, atol=1e-12)] = 0.0
        return np.argsort(key, kind="stable")
    asc = np.argsort(a, kind="stable")
    s = a[asc]
    gaps = np.diff(np.concatenate([s, [s[0] + TWO_PI]]))  # CCW gap after sorted[k]
    k = int(np.argmax(gaps))  # empty sector from sorted[k] (CCW) to sorted[k+1]
    # clockwise sweep: sorted[k], sorted[k-1], ..., sorted[k+1]
    idx = [(k - j) % n for j in range(n)]
    return asc[idx]


@dataclass(frozen=True, eq=False)
class Intersections:
    """Intersections ``A_1..A_n`` of the measured lines with obstacle surfaces (Section 2.3).

    All arrays are ordered CLOCKWISE (module docstring): index 0 is ``A_1``, index -1 is
    ``A_n``. Body frame of the measuring robot (robot at the origin, heading along +x).

    Attributes:
        points: (n, 2) body-frame points ``A_i`` (m).
        ranges: (n,) lengths ``r_OA_i`` (m).
        angles: (n,) body-frame angles ``phi_i`` of the measured lines ``OA_i`` (rad, wrapped).
        ray_indices: (n,) index of the sensor ray of each point (-1 if unknown).
        groups: (n,) obstacle group id of each point (all equal for one obstacle; merged sets
            from :func:`formation_marl.core.goacm.merge_intersections` keep the ids so that
            GOACM never joins points of two different obstacles into one surface line).
    """

    points: np.ndarray
    ranges: np.ndarray
    angles: np.ndarray
    ray_indices: np.ndarray = field(default=None)  # type: ignore[assignment]
    groups: np.ndarray = field(default=None)  # type: ignore[assignment]

    def __post_init__(self) -> None:
        pts = np.asarray(self.points, dtype=float).reshape(-1, 2)
        rng = np.asarray(self.ranges, dtype=float).reshape(-1)
        ang = _wrap_array(self.angles).reshape(-1)
        n = pts.shape[0]
        if n == 0:
            raise ValueError("Intersections: needs at least one point (n >= 1)")
        if rng.shape != (n,) or ang.shape != (n,):
            raise ValueError(f"Intersections: points {pts.shape}, ranges {rng.shape} and "
                             f"angles {ang.shape} must describe the same n points")
        for name, arr in (("points", pts), ("ranges", rng), ("angles", ang)):
            if not np.all(np.isfinite(arr)):
                raise ValueError(f"Intersections.{name}: all values must be finite")
        if np.any(rng < 0):
            raise ValueError("Intersections.ranges: must be >= 0 m")
        ri = (np.full(n, -1, dtype=int) if self.ray_indices is None
              else np.asarray(self.ray_indices, dtype=int).reshape(-1))
        gr = (np.zeros(n, dtype=int) if self.groups is None
              else np.asarray(self.groups, dtype=int).reshape(-1))
        if ri.shape != (n,) or gr.shape != (n,):
            raise ValueError("Intersections: ray_indices and groups must have n entries")
        for name, arr in (("points", pts), ("ranges", rng), ("angles", ang),
                          ("ray_indices", ri), ("groups", gr)):
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)

    @classmethod
    def from_polar(cls, ranges, angles, ray_indices=None, groups=None, order: bool = True,
                   start_angle: float | None = None) -> Intersections:
        """Build from ranges (m) and body angles (rad); ``order=True`` sorts them clockwise
        (:func:`clockwise_order` with ``start_angle``)."""
        rng = np.asarray(ranges, dtype=float).reshape(-1)
        ang = np.atleast_1d(np.asarray(angles, dtype=float)).reshape(-1)
        if rng.shape != ang.shape:
            raise ValueError(f"ranges {rng.shape} and angles {ang.shape} must match")
        ri = None if ray_indices is None else np.asarray(ray_indices, dtype=int).reshape(-1)
        gr = None if groups is None else np.asarray(groups, dtype=int).reshape(-1)
        if order:
            idx = clockwise_order(ang, start_angle)
            rng, ang = rng[idx], ang[idx]
            ri = None if ri is None else ri[idx]
            gr = None if gr is None else gr[idx]
        pts = np.stack([rng * np.cos(ang), rng * np.sin(ang)], axis=-1)
        return cls(pts, rng, ang, ri, gr)

    @property
    def n(self) -> int:
        """Number of intersections ``n``."""
        return int(self.points.shape[0])

    def index(self, use: str) -> int:
        """Array index of ``A_1`` (``use="first"``) or ``A_n`` (``use="last"``)."""
        if use == "first":
            return 0
        if use == "last":
            return self.n - 1
        raise ValueError(f"use: {use!r} is not one of ['first', 'last']")

    def reversed_mirror(self) -> Intersections:
        """The scene reflected ``y -> -y`` and renumbered clockwise (order reversed)."""
        return Intersections(self.points[::-1] * np.array([1.0, -1.0]), self.ranges[::-1],
                             -self.angles[::-1], self.ray_indices[::-1], self.groups[::-1])

    def to_world(self, pose) -> np.ndarray:
        """(n, 2) world coordinates of ``A_i`` for the robot pose ``(x, y, theta)``."""
        return body_to_world(self.points, pose)


def _check_scan(ranges, angles, max_range: float) -> tuple[np.ndarray, np.ndarray]:
    rng = np.asarray(ranges, dtype=float).reshape(-1)
    ang = np.asarray(angles, dtype=float).reshape(-1)
    if rng.shape != ang.shape:
        raise ValueError(f"ranges {rng.shape} and angles {ang.shape} must have the same shape")
    if not (math.isfinite(max_range) and max_range > 0):
        raise ValueError(f"max_range: {max_range!r} must be a finite value > 0 m")
    if np.any(np.isnan(rng)):
        raise ValueError("ranges: NaN reading (the sensor reports max_range for no hit)")
    if np.any(rng < 0):
        raise ValueError("ranges: negative reading; allowed range [0, max_range]")
    if not np.all(np.isfinite(ang)):
        raise ValueError("angles: all ray angles must be finite")
    if ang.size > 1 and np.any(np.diff(ang) <= 0):
        raise ValueError("angles: ray angles must be strictly ascending (body frame, rad)")
    return rng, ang


def is_full_circle(angles) -> bool:
    """True if the rays cover 360 degrees: the wrap-around step last -> first (through +-pi) is
    no larger than 1.5 times the largest regular ray spacing."""
    ang = np.asarray(angles, dtype=float).reshape(-1)
    if ang.size < 3:
        return False
    span_gap = TWO_PI - (ang[-1] - ang[0])
    return bool(span_gap > 0 and span_gap <= 1.5 * float(np.max(np.diff(ang))) + 1e-12)


class ScanGeometry:
    """The ray layout of one range finder, precomputed for grouping many scans at once.

    Args:
        angles: (n,) body-frame ray angles (rad), strictly ascending.
        max_range: sensor range ``r_d`` (m).
        gap, gap_factor, gap_floor, full_circle: the grouping rule of :func:`group_hits`.
        bridge: also link two hits separated by exactly ONE no-hit ray when their points are
            closer than the rule's threshold for two ray spacings (a dropped ray inside one
            obstacle, Section 2.3 sensor faults); 0 = a no-hit ray always splits.
    """

    def __init__(self, angles, max_range: float, gap: float | None = None, *,
                 gap_factor: float = 3.0, gap_floor: float = 1e-3,
                 full_circle: bool | None = None, bridge: int = 0) -> None:
        _, ang = _check_scan(np.zeros(np.size(angles)), angles, max_range)
        if gap is not None and not (math.isfinite(gap) and gap > 0):
            raise ValueError(f"gap: {gap!r} must be a finite value > 0 m")
        if not (math.isfinite(gap_factor) and gap_factor > 0):
            raise ValueError(f"gap_factor: {gap_factor!r} must be > 0")
        if bridge not in (0, 1):
            raise ValueError(f"bridge: {bridge!r} is not one of [0, 1]")
        self.angles = ang
        self.n = ang.size
        self.max_range = float(max_range)
        self.no_hit = self.max_range * (1.0 - NO_HIT_RTOL)
        self.full_circle = bool(is_full_circle(ang) if full_circle is None else full_circle)
        self.cos, self.sin = np.cos(ang), np.sin(ang)
        self.gap, self.gap_factor, self.gap_floor, self.bridge = gap, gap_factor, gap_floor, bridge
        n = self.n
        self._next = (np.arange(n) + 1) % n
        self._next2 = (np.arange(n) + 2) % n
        # chord factor 2 sin(|dphi| / 2) between ray i and i+1 (i+2); 0 where no neighbour
        self._chord1 = 2.0 * np.sin(np.abs(wrap_angle(ang[self._next] - ang)) / 2.0)
        self._chord2 = 2.0 * np.sin(np.abs(wrap_angle(ang[self._next2] - ang)) / 2.0)
        self._has1 = np.ones(n, dtype=bool)
        self._has2 = np.ones(n, dtype=bool)
        if not self.full_circle:
            self._has1[-1:] = False
            self._has2[-2:] = False
        if n < 2:
            self._has1[:] = False
        if n < 3:
            self._has2[:] = False

    def points(self, ranges) -> tuple[np.ndarray, np.ndarray]:
        """Body-frame hit coordinates ``(x, y)``, each ``(..., n)`` (m)."""
        r = np.asarray(ranges, dtype=float)
        return r * self.cos, r * self.sin

    def _linked(self, r, x, y, hit, nxt, chord, has) -> np.ndarray:
        d = np.hypot(x[..., nxt] - x, y[..., nxt] - y)
        if self.gap is not None:
            thr = self.gap
        else:
            thr = self.gap_factor * np.maximum(r, r[..., nxt]) * chord + self.gap_floor
        return hit & hit[..., nxt] & (d < thr) & has

    def labels(self, ranges, x=None, y=None) -> np.ndarray:
        """Obstacle label of every ray, ``(..., n)`` int: -1 for no hit, else ``0, 1, ...`` per
        scan (row), one label per group of linked hits (the rule of :func:`group_hits`; with
        ``bridge`` a single no-hit ray inside a group does not split it). Labels are numbered
        in ascending ray order; a group through the wrap-around of a 360-degree view has the
        label of its part at the last rays."""
        r = np.asarray(ranges, dtype=float)
        if x is None or y is None:
            x, y = self.points(r)
        hit = np.isfinite(r) & (r < self.no_hit)
        link = self._linked(r, x, y, hit, self._next, self._chord1, self._has1)
        into = np.roll(link, 1, axis=-1)            # ray i is linked from ray i-1
        if self.bridge:
            two = self._linked(r, x, y, hit, self._next2, self._chord2, self._has2)
            two &= ~hit[..., self._next]             # only across one no-hit ray
            into |= np.roll(two, 2, axis=-1)
            link |= two                              # for the wrap-around test below
        start = hit & ~into
        lab = np.cumsum(start, axis=-1) - 1
        # a run through the wrap-around: the hits before the first start of a row continue
        # its last group (a row linked all around has no start: one group, label 0)
        if self.full_circle:
            last = np.maximum(lab[..., -1:], 0)
            lab = np.where(lab < 0, last, lab)
        return np.where(hit, lab, -1)


def group_hits(ranges, angles, max_range: float, gap: float | None = None, *,
               gap_factor: float = 3.0, gap_floor: float = 1e-3,
               full_circle: bool | None = None, bridge: int = 0) -> list[Intersections]:
    """Split one scan into per-obstacle :class:`Intersections` (Section 2.3).

    Args:
        ranges: (n,) measured ranges (m); ``max_range`` (or more, or +inf) means no hit.
        angles: (n,) body-frame ray angles (rad), strictly ascending.
        max_range: sensor range ``r_d`` (m).
        gap: absolute grouping threshold (m); ``None`` uses the ray-spacing rule of the module
            docstring with ``gap_factor`` and ``gap_floor`` (m).
        full_circle: whether the last and first ray are neighbours (360-degree field of view);
            ``None`` detects it with :func:`is_full_circle`.
        bridge: 1 links hits across one no-hit ray (see :class:`ScanGeometry`).

    Returns:
        One :class:`Intersections` per obstacle, each numbered clockwise, with ``groups`` set to
        the list position; the list is ordered clockwise by each group's ``A_1`` with the same
        rule as inside a group: from the left edge of a limited field of view (the largest ray
        angle), or after the largest empty gap for 360 degrees. Empty if nothing is hit.
    """
    rng, ang = _check_scan(ranges, angles, max_range)
    geo = ScanGeometry(ang, max_range, gap, gap_factor=gap_factor, gap_floor=gap_floor,
                       full_circle=full_circle, bridge=bridge)
    lab = geo.labels(rng)
    if not np.any(lab >= 0):
        return []
    start = None if geo.full_circle else float(ang[-1])
    groups = [Intersections.from_polar(rng[r], ang[r], ray_indices=r, start_angle=start)
              for r in (np.flatnonzero(lab == k) for k in range(int(lab.max()) + 1))]
    order = clockwise_order([g.angles[0] for g in groups], start)
    out = []
    for gid, k in enumerate(order):
        g = groups[k]
        out.append(Intersections(g.points, g.ranges, g.angles, g.ray_indices,
                                 np.full(g.n, gid, dtype=int)))
    return out


def min_range(ranges, max_range: float | None = None) -> float:
    """``r_m``: the minimum measured length (m) of Section 3.2 block (A).

    Returns ``max_range`` (or +inf when it is not given) for an empty scan. Raises on NaN.
    """
    rng = np.asarray(ranges, dtype=float).reshape(-1)
    if np.any(np.isnan(rng)):
        raise ValueError("ranges: NaN reading")
    if rng.size == 0:
        return float("inf") if max_range is None else float(max_range)
    r = float(np.min(rng))
    return r if max_range is None else min(r, float(max_range))
