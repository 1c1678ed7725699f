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

from formation_marl.core.angles import TWO_PI, body_to_world, wrap_angle, wrap_angles

#: ranges >= max_range * (1 - NO_HIT_RTOL) count as "no hit".
NO_HIT_RTOL = 1e-9


def _wrap_array(angles_rad) -> np.ndarray:
    """``wrap_angle`` on an array (always a fresh, at least 1-D float array)."""
    return np.atleast_1d(wrap_angles(np.asarray(angles_rad, dtype=float)))


def clockwise_order(angles_rad, start_angle: float | None = None) -> np.ndarray:
    """Index order of ``angles_rad`` (rad) for a clockwise sweep (decreasing angle).

    ``start_angle`` (rad) given: the sweep starts there and goes clockwise, i.e. the order of
    increasing ``(start_angle - phi) mod 2 pi`` (use the left edge of a limited field of view,
    the largest ray angle). ``None`` (360-degree field of view): the sweep starts at the
    counter-clockwise end of the occupied sector, i.e. at the hit just clockwise of the LARGEST
    empty angular gap between hits. Ties between equally large gaps pick the first in
    ascending-angle order (deterministic).
    """
    return _clockwise_index(_wrap_array(angles_rad), start_angle)


def _sweep_key(wrapped: np.ndarray, start_angle: float) -> np.ndarray:
    """``(start_angle - phi) mod 2 pi`` of wrapped angles (rad), with values within 1e-12 of
    2 pi counted as 0 (the start ray itself): the sort key of a clockwise sweep from
    ``start_angle``. Elementwise, so a subset's keys are the keys of the whole ray layout."""
    key = np.mod(float(start_angle) - wrapped, TWO_PI)
    key[np.abs(key - TWO_PI) <= 1e-12] = 0.0
    return key


def _clockwise_index(a: np.ndarray, start_angle: float | None,
                     key: np.ndarray | None = None) -> np.ndarray:
    """:func:`clockwise_order` of WRAPPED angles ``a`` (1-D float); ``key``: their
    :func:`_sweep_key` when already known (``start_angle`` given)."""
    n = a.size
    if n <= 1:
        return np.arange(n)
    if start_angle is not None:
        return np.argsort(_sweep_key(a, start_angle) if key is None else key, kind="stable")
    asc = np.argsort(a, kind="stable")
    s = a[asc]
    # the empty sector from sorted[k] (CCW) to sorted[k+1]: the first largest CCW gap after
    # sorted[k], the one through +-pi (after the last) counting last
    gaps = s[1:] - s[:-1]
    k = int(gaps.argmax())
    if s[0] + TWO_PI - s[-1] > gaps[k]:
        k = n - 1
    # clockwise sweep: sorted[k], sorted[k-1], ..., sorted[0], sorted[n-1], ..., sorted[k+1]
    return np.concatenate((asc[k::-1], asc[:k:-1]))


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
            if not np.isfinite(arr).all():
                raise ValueError(f"Intersections.{name}: all values must be finite")
        if (rng < 0).any():
            raise ValueError("Intersections.ranges: must be >= 0 m")
        ri = (np.full(n, -1, dtype=int) if self.ray_indices is None
              else np.asarray(self.ray_indices, dtype=int).reshape(-1))
        gr = (np.zeros(n, dtype=int) if self.groups is None
              else np.asarray(self.groups, dtype=int).reshape(-1))
        if ri.shape != (n,) or gr.shape != (n,):
            raise ValueError("Intersections: ray_indices and groups must have n entries")
        self._freeze(pts, rng, ang, ri, gr)

    def _freeze(self, points, ranges, angles, ray_indices, groups) -> None:
        for name, arr in (("points", points), ("ranges", ranges), ("angles", angles),
                          ("ray_indices", ray_indices), ("groups", groups)):
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)

    @classmethod
    def trusted(cls, points, ranges, angles, ray_indices, groups) -> Intersections:
        """Wrap arrays that are already valid (clockwise, finite, ranges >= 0, angles wrapped;
        e.g. taken from a scan by :meth:`ScanGeometry.clockwise_rays`) without the checks and
        copies of the constructor."""
        self = object.__new__(cls)
        for name, arr in (("points", points), ("ranges", ranges), ("angles", angles),
                          ("ray_indices", ray_indices), ("groups", groups)):
            object.__setattr__(self, name, arr)
        return self

    @classmethod
    def _validated(cls, points, ranges, angles, ray_indices, groups) -> Intersections:
        """What the constructor makes of arrays already in its final form (float ``(n, 2)`` /
        ``(n,)``, finite, ranges >= 0, angles wrapped, int indices; owned by the new set, which
        makes them read-only), without repeating its checks and conversions (the internal
        paths that derive a set from validated data)."""
        self = object.__new__(cls)
        self._freeze(points, ranges, angles, ray_indices, groups)
        return self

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
        return cls(_polar_points(rng, ang), rng, ang, ri, gr)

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


def _polar_points(ranges: np.ndarray, angles: np.ndarray) -> np.ndarray:
    """(n, 2) body-frame points ``r (cos phi, sin phi)`` of ranges (m) and angles (rad)."""
    pts = np.empty(ranges.shape + (2,))
    pts[:, 0] = ranges * np.cos(angles)
    pts[:, 1] = ranges * np.sin(angles)
    return pts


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
            closer than the rule's threshold for ONE ray spacing (a dropped ray inside one
            surface leaves two hits about two spacings apart, within the rule's factor 3;
            two obstacles behind the gap are farther apart); 0 = a no-hit ray always splits.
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
        # per ray, for intersections_of: the wrapped angle, and for a limited field of view the
        # sweep start (the left edge) with every ray's clockwise sort key from there
        self._wrapped = _wrap_array(ang)
        self._start = None if self.full_circle else float(ang[-1])
        self._sweep = None if self._start is None else _sweep_key(self._wrapped, self._start)
        self.gap, self.gap_factor, self.gap_floor, self.bridge = gap, gap_factor, gap_floor, bridge
        n = self.n
        self._next = (np.arange(n) + 1) % n
        self._next2 = (np.arange(n) + 2) % n
        self._prev = (np.arange(n) - 1) % n
        self._prev2 = (np.arange(n) - 2) % n
        # chord factor 2 sin(|dphi| / 2) between ray i and i+1 (i+2); 0 where no neighbour
        self._chord1 = 2.0 * np.sin(np.abs(wrap_angle(ang[self._next] - ang)) / 2.0)
        self._chord2 = self._chord1  # the bridged pair must be as close as adjacent hits
        self._has1 = np.ones(n, dtype=bool)
        self._has2 = np.ones(n, dtype=bool)
        if not self.full_circle:
            self._has1[-1:] = False
            self._has2[-2:] = False
        if n < 2:
            self._has1[:] = False
        if n < 3:
            self._has2[:] = False

    def clockwise_rays(self, rays) -> np.ndarray:
        """The ray indices of one group (ascending) in the clockwise numbering ``A_1..A_n`` of
        :func:`clockwise_order` (for a 360-degree view the sweep starts after the largest
        empty gap, here the largest index gap around the circle)."""
        rays = np.asarray(rays)
        if not self.full_circle or rays.size < 2:
            return rays[::-1]
        if rays.size == self.n:
            return rays[clockwise_order(self.angles[rays])]
        # the empty sector follows rays[k] (counter-clockwise): the first largest index gap,
        # the wrap-around one (after the last ray) counting last
        gaps = rays[1:] - rays[:-1]
        k = int(gaps.argmax())
        if rays[0] + self.n - rays[-1] > gaps[k]:
            k = rays.size - 1
        return np.concatenate((rays[k + 1:], rays[:k + 1]))[::-1]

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
        """Obstacle label of every ray, ``(..., n)`` int: -1 for no hit, else ``0, 1, ..., K-1``
        per scan (row, every value present), one label per group of linked hits (the rule of
        :func:`group_hits`; with ``bridge`` a single no-hit ray inside a group does not split
        it). Labels are numbered
        in ascending ray order; a group through the wrap-around of a 360-degree view has the
        label of its part at the last rays."""
        r = np.asarray(ranges, dtype=float)
        if x is None or y is None:
            x, y = self.points(r)
        hit = np.isfinite(r) & (r < self.no_hit)
        link = self._linked(r, x, y, hit, self._next, self._chord1, self._has1)
        into = link[..., self._prev]                # ray i is linked from ray i-1
        if self.bridge:
            two = self._linked(r, x, y, hit, self._next2, self._chord2, self._has2)
            two &= ~hit[..., self._next]             # only across one no-hit ray
            into |= two[..., self._prev2]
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
    return intersections_of(rng, geo.labels(rng), geo)


def intersections_of(ranges, labels, geometry: ScanGeometry) -> list[Intersections]:
    """The groups of one labelled scan (``ranges`` (n,) m, ``labels`` (n,) from
    :meth:`ScanGeometry.labels`) as :class:`Intersections`, numbered and ordered as
    :func:`group_hits` returns them."""
    rng = np.asarray(ranges, dtype=float)
    lab = np.asarray(labels)
    hit_rays = np.flatnonzero(lab >= 0)
    if not hit_rays.size:
        return []
    hit_r = rng[hit_rays]  # the checks of the Intersections constructor, once for all groups
    if not np.isfinite(hit_r).all():
        raise ValueError("Intersections.points: all values must be finite")
    if (hit_r < 0).any():
        raise ValueError("Intersections.ranges: must be >= 0 m")
    ang, wrapped, start, sweep = (geometry.angles, geometry._wrapped, geometry._start,
                                  geometry._sweep)
    # the rays of each label (ascending), from one stable sort of the labelled rays
    by_label = hit_rays[np.argsort(lab[hit_rays], kind="stable")]
    sorted_lab = lab[by_label]
    bounds = [0, *(np.flatnonzero(sorted_lab[1:] != sorted_lab[:-1]) + 1).tolist(),
              by_label.size]
    rays = []  # per group its rays in clockwise order (Intersections.from_polar's numbering)
    for i, j in zip(bounds[:-1], bounds[1:], strict=True):
        r = by_label[i:j]
        rays.append(r[_clockwise_index(wrapped[r], start, None if sweep is None else sweep[r])])
    # the groups in clockwise order of their A_1, numbered in that order
    order = clockwise_order([wrapped[r[0]] for r in rays], start)
    out = []
    for gid, k in enumerate(order):
        r = rays[k]
        g_rng = rng[r]
        out.append(Intersections._validated(_polar_points(g_rng, ang[r]), g_rng, wrapped[r], r,
                                            np.full(r.size, gid, dtype=int)))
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


class ScanMotion:
    """Tracks of the sensed obstacles of ``n`` robots across scans, with the velocity of the
    circular ones (Section 3.1.2: a moving obstacle is a circle of known radius).

    Every period the hit points of each robot are expressed in its odometry frame (dead
    reckoning from its wheel speeds, so its own motion cancels). A group of the current scan
    inherits the track of the last hits (at most ``timeout_s`` old: a dropped ray or a short
    occlusion does not end a track) on the same or a neighbouring ray (the robot turns less
    than a ray spacing per period) within ``gate`` m, else it opens a new track.
    The caller supplies circle-centre candidates per group (``centres`` of :meth:`update`: a
    circle of the known radius fitted to the group's hits, ``confirmed`` when >= 3 hits fit it
    within tolerance). A track follows the centre of its confirmed radius; its velocity is the
    least-squares slope of that centre over the last ``window_s`` seconds (>= 3 centres
    spanning a quarter of the window), in m/s. It is ``moving`` when that speed exceeds
    ``moving_speed`` while the track's circle CONFIDENCE (the exponential average, time
    constant 0.1 s, of "confirmed this period" among its periods with >= 3 hits) is at least
    ``min_confidence``; it stays moving until the speed drops below half of ``moving_speed``
    (hysteresis). The confidence rejects a box corner that happens to fit a small circle in a
    few scans (its centre then slides with the viewpoint). Tracks unseen for ``timeout_s`` are
    dropped. Groups without a centre (walls, boxes, small distant circles) are static.

    Args:
        geometry: the range finder (:class:`ScanGeometry`), shared by the ``n`` robots.
        n: number of robots.
        dt: control period (s).
    """

    def __init__(self, geometry: ScanGeometry, n: int, dt: float, gate: float = 0.15,
                 moving_speed: float = 0.1, timeout_s: float = 0.5, window_s: float = 0.6,
                 min_confidence: float = 0.6) -> None:
        self.geo = geometry
        self.n, self.dt = int(n), float(dt)
        self.gate = float(gate)
        self.moving_speed = float(moving_speed)
        self.timeout = max(1, int(round(timeout_s / dt)))
        self.window = max(3, int(round(window_s / dt)) + 1)
        self.alpha = min(1.0, dt / 0.1)  # circle confidence: 0.1 s time constant
        self.min_confidence = float(min_confidence)
        self.reset()

    def reset(self) -> None:
        R = self.geo.n
        self.k = 0
        self._xy = np.zeros((self.n, R, 2))
        self._track = np.full((self.n, R), -1, dtype=np.int64)
        self._age = np.zeros((self.n, R), dtype=np.int64)
        self._next_id = 0
        self.tracks: list[dict[int, _Track]] = [{} for _ in range(self.n)]
        #: (robot, label) -> the centre candidate used this period (see :meth:`update`)
        self.chosen: dict[tuple[int, int], tuple] = {}

    def update(self, xy_odom, labels, centres=None
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Feed this period's hit points in each robot's odometry frame ``(n, R, 2)`` and their
        group labels ``(n, R)`` (:meth:`ScanGeometry.labels`, -1 = no hit); ``centres`` maps
        ``(robot, label)`` to circle-centre candidates ``(radius, x, y, confirmed, body_xy,
        n_hits)`` (odometry frame; an unconfirmed one, e.g. from 2 hits, is used only by a
        track an earlier confirmed fit of the same radius made circular; the one used is left
        in :attr:`chosen`); only groups with candidates are tracked, the others are static.
        Returns per ray the velocity of its track (odometry frame, m/s, ``(n, R, 2)``; 0 for
        no hit / not moving), whether the track is moving ``(n, R)`` and its id ``(n, R)``
        (-1: no hit or untracked)."""
        R = self.geo.n
        self.chosen = {}
        xy = np.asarray(xy_odom, dtype=float)
        lab = np.asarray(labels)
        hit = lab >= 0
        vel = np.zeros((self.n, R, 2))
        moving = np.zeros((self.n, R), dtype=bool)
        track_now = np.full((self.n, R), -1, dtype=np.int64)
        rows = np.flatnonzero(hit.any(axis=1))
        if rows.size:
            inherit = self._inherit(xy[rows], hit[rows], rows) if self.k else None
            for i, f in enumerate(rows):
                self._update_row(int(f), lab[f], None if inherit is None else inherit[i],
                                 vel[f], moving[f], track_now[f], centres)
        for f in range(self.n):  # forget tracks not seen for timeout periods
            tr = self.tracks[f]
            if tr:
                for tid in [t for t, s in tr.items() if self.k - s.seen > self.timeout]:
                    del tr[tid]
        tracked = track_now >= 0
        self._xy = np.where(tracked[..., None], xy, self._xy)
        self._age = np.where(tracked, 0, self._age + 1)
        self._track = np.where(tracked, track_now,
                               np.where(self._age > self.timeout, -1, self._track))
        self.k += 1
        return vel, moving, track_now

    def _inherit(self, q, hit, rows) -> np.ndarray:
        """Per current hit, the track of the last tracked hit (at most ``timeout`` periods old)
        on the same ray or a neighbouring one within ``gate`` m (the nearest), else -1."""
        p_xy, p_track = self._xy[rows], self._track[rows]
        out = np.full(hit.shape, -1, dtype=np.int64)
        best = np.full(hit.shape, self.gate * self.gate)
        for idx in (None, self.geo._prev, self.geo._next):
            pxy = p_xy if idx is None else p_xy[:, idx]
            ptr = p_track if idx is None else p_track[:, idx]
            d2 = (q[..., 0] - pxy[..., 0]) ** 2 + (q[..., 1] - pxy[..., 1]) ** 2
            take = hit & (ptr >= 0) & (d2 < best)
            out = np.where(take, ptr, out)
            best = np.where(take, d2, best)
        return out

    def _update_row(self, f, lab, inherit, vel, moving, track_now, centres) -> None:
        tracks = self.tracks[f]
        for g in range(int(lab.max()) + 1):  # labels are 0..max (ScanGeometry.labels)
            cands = centres.get((f, g)) if centres else None
            if cands is None:
                continue  # not a circle candidate: static, untracked
            rays = lab == g
            tid = -1
            if inherit is not None:
                ids = inherit[rays]
                ids = ids[ids >= 0]
                if ids.size:
                    tid = int(ids[0]) if ids.size == 1 or ids.min() == ids.max() else \
                        int(np.bincount(ids - ids.min()).argmax() + ids.min())
            if tid < 0 or tid not in tracks or tracks[tid].seen == self.k:
                tid = self._next_id          # new, or a second part of a split track
                self._next_id += 1
                tracks[tid] = _Track(self.window)
            tr = tracks[tid]
            if cands[0][5] >= 3:  # enough hits to test the circle
                ok = 1.0 if any(c[3] for c in cands) else 0.0
                tr.confidence += self.alpha * (ok - tr.confidence)
            cand = tr.pick(cands)
            slope = None
            if cand is not None:
                self.chosen[(f, g)] = cand
                slope = tr.add(self.k, cand[1], cand[2], self.dt)
            tr.seen = self.k
            if slope is not None:
                tr.vx, tr.vy = slope
            speed = math.hypot(tr.vx, tr.vy) if slope is not None else 0.0
            if speed > self.moving_speed and tr.confidence >= self.min_confidence:
                tr.moving = True
            elif speed < 0.5 * self.moving_speed or tr.confidence < 0.5 * self.min_confidence:
                tr.moving = False
            track_now[rays] = tid
            if slope is not None and tr.confidence >= self.min_confidence:
                vel[rays] = (tr.vx, tr.vy)  # also below moving_speed: a slow mover still moves
            if tr.moving:
                moving[rays] = True


class _Track:
    """State of one :class:`ScanMotion` track: its circle, confidence and centre history (a
    ring buffer of ``(period, x, y)``)."""

    __slots__ = ("vx", "vy", "seen", "moving", "radius", "confidence", "_h", "_n", "_i")

    def __init__(self, window: int) -> None:
        self.vx = self.vy = 0.0
        self.seen = -1
        self.moving = False
        self.radius: float | None = None  # circle radius confirmed by a >= 3-point fit
        self.confidence = 0.0
        self._h = np.zeros((window, 3))
        self._n = 0
        self._i = 0

    def pick(self, candidates):
        """The centre candidate ``(radius, x, y, confirmed, ...)`` to track: one of the
        confirmed radius, else the first confirmed one (which confirms the track)."""
        if self.radius is not None:
            for cand in candidates:
                if cand[0] == self.radius:
                    return cand
        for cand in candidates:
            if cand[3]:
                self.radius = cand[0]
                return cand
        return None

    def add(self, k: int, x: float, y: float, dt: float) -> tuple[float, float] | None:
        """Append the centre seen in period ``k``; the least-squares velocity (m/s) of the
        history once it has >= 3 centres spanning a quarter of the window, else None. A gap of
        more than 2 periods restarts the history."""
        h, w = self._h, self._h.shape[0]
        if self._n and k - h[(self._i - 1) % w, 0] > 2:
            self._n = self._i = 0
        h[self._i] = (k, x, y)
        self._i = (self._i + 1) % w
        self._n = min(self._n + 1, w)
        if self._n < 3:
            return None
        rows = h[:self._n]  # (the regression does not depend on the order of the rows)
        t = rows[:, 0]
        if t.max() - t.min() < (w - 1) / 4.0:
            return None
        t = (t - t.mean()) * dt
        den = float(t @ t)
        if den <= 0.0:
            return None
        return float(t @ rows[:, 1]) / den, float(t @ rows[:, 2]) / den
