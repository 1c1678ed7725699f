"""Geometrical Obstacle Avoidance Control Method, GOACM (paper Section 3, eqs. (9)-(20)).

Frames. Everything here is in the BODY frame of the avoiding robot ``R_i``: the robot (the
point ``O_i``; the axle midpoint in this project) is at the origin with heading 0, so
``x_i(t-1) = y_i(t-1) = 0`` in (14) and (20). Returned waypoints are body-frame
``(x, y, theta)``; transform them with :func:`waypoint_to_world` (or
``angles.body_to_world`` for the position and ``theta + pose_theta`` for the heading).

Intersections come from :mod:`formation_marl.core.sensing` and are numbered clockwise
(``A_1`` = counter-clockwise-most, ``A_n`` = clockwise-most hit). ``use="first"`` runs GOACM
on ``A_1`` (with ``A_2`` as the neighbour point), ``use="last"`` on ``A_n`` (with ``A_{n-1}``).

Side of the waypoint (the +/- of (14) and (20)). The paper picks ``phi + alpha`` "when the
waypoint is on the left side of the robot". We decide it geometrically: the static waypoint is
``S_1 = A_1 + r_s n`` with ``n`` the unit normal of ``A_1A_2`` pointing to the robot's side of
the surface line; the dynamic one is ``S_n = A_n + r_s (A_n - B)/|A_n - B|``. The sign is
``+`` when that point lies to the LEFT of the measured line ``OA`` (counter-clockwise of it),
which makes (14)/(20) reproduce ``S`` exactly. Only where the geometry leaves the side
undefined (``alpha_1 = pi/2`` deadlock, a single measured line, a centre ``B`` exactly on the
measured line) a convention is needed: turn away from the neighbour point if there is one,
else ``+`` (left) for ``A_1`` and ``-`` (right) for ``A_n``, i.e. towards the free end of the
occupied sector. This rule is mirror-symmetric (``y -> -y`` with the numbering reversed).

Numerical safety: every ``arccos`` argument is clipped to ``[-1, 1]``, square roots of law of
cosines are clamped at 0, and degenerate triangles (coincident points, zero ranges) fall back to
the equivalent vector formulas, so no NaN/inf is produced for any finite sensor geometry.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np

from formation_marl.core.angles import body_to_world, wrap_angle, wrap_angle_scalar
from formation_marl.core.sensing import Intersections, _clockwise_index, _wrap_array

Use = Literal["first", "last"]

#: default deadlock-breaking angle epsilon of eq. (11) (rad).
DEFAULT_EPSILON = 0.1
#: |alpha_1 - pi/2| below this (rad) counts as ``alpha_1 = pi/2`` in (11).
DEFAULT_ALPHA_TOL = 1e-6
_TINY = 1e-12


# ---------------------------------------------------------------------------------------------
# small helpers


def _unit(angle: float) -> np.ndarray:
    return np.array([math.cos(angle), math.sin(angle)])


def _cross(a, b) -> float:
    return float(a[0] * b[1] - a[1] * b[0])


def _acos(x: float) -> float:
    return math.acos(min(1.0, max(-1.0, x)))


def _check_positive(value: float, name: str) -> float:
    value = float(value)
    if not (math.isfinite(value) and value > 0):
        raise ValueError(f"{name}: {value!r} must be a finite value > 0")
    return value


def _check_use(use: str) -> str:
    if use not in ("first", "last"):
        raise ValueError(f"use: {use!r} is not one of ['first', 'last']")
    return use


def _use_sign(use: str) -> float:
    """Convention for an undefined side: A_1 -> left (+), A_n -> right (-)."""
    return 1.0 if use == "first" else -1.0


def waypoint_to_world(waypoint_body, pose) -> np.ndarray:
    """Body-frame waypoint ``(x, y, theta)`` of robot ``pose = (x, y, theta)`` -> world frame."""
    wp = np.asarray(waypoint_body, dtype=float)
    xy = body_to_world(wp[:2], pose)
    return np.array([xy[0], xy[1], wrap_angle(wp[2] + float(pose[2]))])


def _neighbour(inter: Intersections, a: int, step: int) -> int | None:
    """Index of the neighbour point of the anchor ``a`` (A_2 for A_1, A_{n-1} for A_n).

    Walks ``step`` (+1 / -1) over points of the SAME obstacle group, skipping points that
    coincide with the anchor. ``None`` if there is none (single measured line, Fig. 7).
    """
    j = a + step
    while 0 <= j < inter.n and inter.groups[j] == inter.groups[a]:
        if float(np.hypot(*(inter.points[j] - inter.points[a]))) > 1e-9:
            return j
        j += step
    return None


# ---------------------------------------------------------------------------------------------
# static obstacles, eqs. (9)-(14)


@dataclass(frozen=True, eq=False)
class StaticSolution:
    """All quantities of eqs. (9)-(14) for one static GOACM step (body frame).

    Attributes:
        waypoint: ``(x, y, theta)`` of (14): ``r_wp (cos, sin)(phi_1 +- alpha_3)`` and heading.
        use: ``"first"`` (A_1) or ``"last"`` (A_n).
        anchor: index of the point used as ``A_1`` of the equations.
        neighbour: index of the point used as ``A_2`` (None for a single measured line).
        phi_1, r_OA1, r_OA2: angle (rad) / ranges (m) of the two points (r_OA2 = nan-free 0 if
            no neighbour).
        r_A1A2: eq. (9) (m); 0 for a single line.
        alpha_1, alpha_2, alpha_3: eqs. (10), (11), (13) (rad); alpha_2 may be negative
            (``alpha_1 > pi/2``), alpha_3 is in ``[0, pi]``.
        r_wp: eq. (12) (m).
        sign: +1 / -1, the +- of (14).
        single_line: Fig. 7 case (no neighbour point: alpha_1 = 0, alpha_2 = pi/2).
        deadlock: Fig. 6 case, the epsilon branch of (11) was taken.
        safe_point: ``S_1`` computed directly as ``A_1 + r_s n`` (equals waypoint[:2] except in
            the epsilon branch).
    """

    waypoint: np.ndarray
    use: str
    anchor: int
    neighbour: int | None
    phi_1: float
    r_OA1: float
    r_OA2: float
    r_A1A2: float
    alpha_1: float
    alpha_2: float
    alpha_3: float
    r_wp: float
    sign: float
    single_line: bool
    deadlock: bool
    safe_point: np.ndarray


def static_solution(inter: Intersections, use: Use, r_s: float,
                    epsilon: float = DEFAULT_EPSILON,
                    alpha_tol: float = DEFAULT_ALPHA_TOL) -> StaticSolution:
    """Static GOACM, eqs. (9)-(14), with every intermediate quantity (see :class:`StaticSolution`).

    Args:
        inter: intersections of one obstacle (or a merged set, :func:`merge_intersections`).
        use: ``"first"`` -> A_1 with A_2; ``"last"`` -> A_n with A_{n-1} (the paper's (9)-(14)
            with the indices renamed).
        r_s: safe-line length (m), > 0 (the paper uses ``r_s = r_p``).
        epsilon: deadlock angle of (11) (rad), in ``(0, pi/2)``.
        alpha_tol: tolerance (rad) for the test ``alpha_1 = pi/2`` of (11).
    """
    _check_use(use)
    r_s = _check_positive(r_s, "r_s")
    epsilon = _check_positive(epsilon, "epsilon")
    if epsilon >= math.pi / 2:
        raise ValueError(f"epsilon: {epsilon!r} must be in (0, pi/2) rad")
    if not (math.isfinite(alpha_tol) and alpha_tol >= 0):
        raise ValueError(f"alpha_tol: {alpha_tol!r} must be >= 0 rad")

    a = inter.index(use)
    nb = _neighbour(inter, a, +1 if use == "first" else -1)
    A1 = inter.points[a]
    r1 = float(inter.ranges[a])
    phi1 = float(inter.angles[a])
    u1 = _unit(phi1)  # direction of OA_1 (well defined even for r_OA1 = 0)

    deadlock = False
    if nb is None:
        # Fig. 7: a single measured line; the safe line is perpendicular to it at A_1.
        r2, r12, alpha1, alpha2 = 0.0, 0.0, 0.0, math.pi / 2
        sign = _use_sign(use)
        normal = sign * np.array([-u1[1], u1[0]])
    else:
        A2 = inter.points[nb]
        r2 = float(inter.ranges[nb])
        phi2 = float(inter.angles[nb])
        # (9)
        r12 = math.sqrt(max(r1 * r1 + r2 * r2 - 2.0 * r1 * r2 * math.cos(phi1 - phi2), 0.0))
        d = A2 - A1
        dn = float(np.hypot(d[0], d[1]))
        # (10): angle at A_1 between A_1O and A_1A_2
        if r1 > 1e-9 and r12 > 1e-9:
            alpha1 = _acos((r1 * r1 + r12 * r12 - r2 * r2) / (2.0 * r1 * r12))
        else:  # same angle from the vector form (robot on the surface / tiny chord)
            alpha1 = _acos(float(-u1 @ d) / max(dn, _TINY))
        # unit normal of A_1A_2 on the robot's side (direction of the safe line A_1S_1)
        normal = np.array([-d[1], d[0]]) / max(dn, _TINY)
        toward = float(normal @ -u1)
        if abs(toward) < 1e-12:  # A_2 on the measured line (alpha_1 = 0 or pi): Fig. 7 rule
            normal = _use_sign(use) * np.array([-u1[1], u1[0]])
        elif toward < 0:
            normal = -normal
        # (11)
        if abs(alpha1 - math.pi / 2) <= alpha_tol:
            deadlock = True
            alpha2 = math.pi / 2 - alpha1 + epsilon
            side_a2 = _cross(u1, d)  # turn AWAY from A_2
            sign = -math.copysign(1.0, side_a2) if abs(side_a2) > _TINY else _use_sign(use)
        else:
            alpha2 = math.pi / 2 - alpha1
            side = _cross(u1, normal)
            sign = math.copysign(1.0, side) if abs(side) > _TINY else _use_sign(use)
    # (12)
    r_wp = math.sqrt(max(r1 * r1 + r_s * r_s - 2.0 * r1 * r_s * math.cos(alpha2), 0.0))
    # (13)
    alpha3 = _acos((r1 - r_s * math.cos(alpha2)) / r_wp) if r_wp > _TINY else 0.0
    # (14), with x_i(t-1) = y_i(t-1) = 0 in the body frame
    heading = phi1 + sign * alpha3
    waypoint = np.array([r_wp * math.cos(heading), r_wp * math.sin(heading),
                         wrap_angle(heading)])
    return StaticSolution(
        waypoint=waypoint, use=use, anchor=a, neighbour=nb, phi_1=phi1, r_OA1=r1, r_OA2=r2,
        r_A1A2=r12, alpha_1=alpha1, alpha_2=alpha2, alpha_3=alpha3, r_wp=r_wp, sign=sign,
        single_line=nb is None, deadlock=deadlock, safe_point=A1 + r_s * normal)


def static_waypoint(inter: Intersections, use: Use, r_s: float,
                    epsilon: float = DEFAULT_EPSILON,
                    alpha_tol: float = DEFAULT_ALPHA_TOL) -> np.ndarray:
    """Body-frame static GOACM waypoint ``(x, y, theta)`` of eq. (14).

    Equals ``A_1 + r_s n`` (``n``: unit normal of ``A_1A_2`` on the robot's side; heading
    along ``OS_1``) except in the deadlock branch of (11). See :func:`static_solution`.
    """
    return static_solution(inter, use, r_s, epsilon, alpha_tol).waypoint


def choose_static(inter: Intersections) -> Use:
    """Section 3.1.1: ``"first"`` or ``"last"`` by the smaller ``|angle|`` between the robot
    heading (body +x) and ``OA_1`` / ``OA_n`` ("less angular motion"). Ties -> ``"first"``."""
    return "first" if abs(inter.angles[0]) <= abs(inter.angles[-1]) else "last"


# ---------------------------------------------------------------------------------------------
# dynamic (circular) obstacles, eqs. (15)-(20)


def estimate_circle_center(inter: Intersections, radius: float, iterations: int = 30
                           ) -> np.ndarray:
    """Body-frame centre ``B`` (m) of a circular obstacle of known ``radius`` (Section 3.1.2).

    Least squares ``min_B sum_i (|A_i - B| - radius)^2`` by Gauss-Newton, started from the mean
    of ``A_i + radius u_i`` (``u_i`` the ray direction), and kept on the FAR side of the sensed
    surface (the centre lies behind the hits as seen from the robot: with two points the mirror
    solution across the chord is rejected). One point (or coincident points): ``B`` lies on the
    mean ray, ``radius`` behind the hit.
    """
    radius = _check_positive(radius, "radius")
    P = inter.points
    U = np.empty(P.shape)  # ray directions u_i
    U[:, 0], U[:, 1] = np.cos(inter.angles), np.sin(inter.angles)
    guess = (P + radius * U).mean(axis=0)
    centroid = P.mean(axis=0)
    spread = float(np.hypot(*(P - centroid).T).max())
    if inter.n == 1 or spread < 1e-9:
        u = U.sum(axis=0)
        nu = float(np.hypot(*u))
        u = u / nu if nu > 1e-9 else U[0]
        return centroid + radius * u

    def solve(B: np.ndarray) -> np.ndarray:
        # the 2x2 algebra on Python floats (the same IEEE operations as on numpy scalars)
        for _ in range(iterations):
            D = P - B
            dist = np.maximum(np.hypot(D[:, 0], D[:, 1]), 1e-12)
            res = dist - radius
            J = -D / dist[:, None]
            J0, J1 = J[:, 0], J[:, 1]
            # Gauss-Newton step: the 2x2 normal equations J^T J s = -J^T res in closed form
            a, b, c = float(J0 @ J0), float(J0 @ J1), float(J1 @ J1)
            g0, g1 = -float(J0 @ res), -float(J1 @ res)
            det = a * c - b * b
            if det <= 1e-12 * max(a * c, 1e-300):
                step, *_ = np.linalg.lstsq(J, -res, rcond=None)  # rank-deficient: min norm
                s0, s1 = float(step[0]), float(step[1])
            else:
                s0, s1 = (c * g0 - b * g1) / det, (a * g1 - b * g0) / det
            if not (math.isfinite(s0) and math.isfinite(s1)):
                break
            nstep = float(np.hypot(s0, s1))
            if nstep > radius:  # damp wild steps
                s0, s1 = s0 * (radius / nstep), s1 * (radius / nstep)
            B = np.array([B[0] + s0, B[1] + s1])
            if nstep < 1e-10:
                break
        return B

    B = solve(guess.copy())
    if float(np.sum(np.einsum("ij,ij->i", B - P, U))) < 0:
        # near-side solution: reflect across the principal line of the hits and refine
        _, _, vt = np.linalg.svd(P - centroid)
        t = vt[0]
        rel = B - centroid
        B = solve(centroid + 2.0 * float(rel @ t) * t - rel)
    if not (math.isfinite(B[0]) and math.isfinite(B[1])):
        B = guess
    return B


def fit_known_circle(points, radius: float, iterations: int = 3) -> tuple[np.ndarray, float]:
    """Centre ``B`` (m) and RMS residual (m) of a circle of known ``radius`` through body-frame
    ``points`` ``(m, 2)``, ``m >= 2``, ordered along the surface (e.g. clockwise ``A_1..A_n``).

    Start: the point at ``radius`` from both extreme points on the far side of their chord (as
    seen from the robot at the origin; the chord's midpoint pushed back by ``radius`` if the
    chord is longer than the diameter); then ``iterations`` Gauss-Newton steps of
    ``min_B sum (|A_i - B| - radius)^2`` (2x2 normal equations). A cheaper sibling of
    :func:`estimate_circle_center` for tracking candidate circles every period;
    :func:`fit_known_circles` fits many groups at once.
    """
    P = np.asarray(points, dtype=float)[None]
    B, rms = fit_known_circles(P, np.ones(P.shape[:2], dtype=bool), radius, iterations)
    return B[0], float(rms[0])


def fit_known_circles(points, mask, radius, iterations: int = 3
                      ) -> tuple[np.ndarray, np.ndarray]:
    """:func:`fit_known_circle` for ``G`` groups at once: ``points`` ``(G, M, 2)`` padded,
    ``mask`` ``(G, M)`` marking the real points (each group's first and last real points are
    its extremes ``A_1``, ``A_n``; at least 2 per group), ``radius`` one radius (m) for all
    or ``(G,)`` radii, one per group. Returns centres ``(G, 2)`` and RMS residuals ``(G,)``
    (each group's result does not depend on the other groups)."""
    P = np.asarray(points, dtype=float)
    m = np.asarray(mask, dtype=bool)
    radius = np.asarray(radius, dtype=float)
    radius_m = radius[:, None] if radius.ndim else radius  # against (G, M) arrays
    w = m.astype(float)
    count = np.maximum(w.sum(axis=1), 1.0)
    first = P[np.arange(P.shape[0]), np.argmax(m, axis=1)]
    last = P[np.arange(P.shape[0]), m.shape[1] - 1 - np.argmax(m[:, ::-1], axis=1)]
    mid = 0.5 * (first + last)
    chord = last - first
    c = np.hypot(chord[:, 0], chord[:, 1])
    n = np.stack([-chord[:, 1], chord[:, 0]], -1) / np.maximum(c, 1e-12)[:, None]
    n = np.where((n[:, 0] * mid[:, 0] + n[:, 1] * mid[:, 1] < 0.0)[:, None], -n, n)
    nm = np.maximum(np.hypot(mid[:, 0], mid[:, 1]), 1e-12)
    n = np.where((c > 1e-9)[:, None], n, mid / nm[:, None])
    B = mid + np.sqrt(np.maximum(radius * radius - 0.25 * c * c, 0.0))[:, None] * n
    B = np.where(((c > 1e-9) | (nm > 1e-9))[:, None], B, mid)
    for _ in range(iterations):
        D = P - B[:, None, :]
        dist = np.maximum(np.hypot(D[..., 0], D[..., 1]), 1e-12)
        res = (dist - radius_m) * w
        J = -D / dist[..., None] * w[..., None]
        J0, J1 = J[..., 0], J[..., 1]
        a11, a12, a22 = (J0 * J0).sum(1), (J0 * J1).sum(1), (J1 * J1).sum(1)
        g0, g1 = -(J0 * res).sum(1), -(J1 * res).sum(1)
        det = a11 * a22 - a12 * a12
        ok = det > 1e-12
        singular = not ok.all()  # (usually none: then the masking below is skipped)
        if singular:
            det = np.where(ok, det, 1.0)
        step = np.empty_like(B)
        step[:, 0], step[:, 1] = (a22 * g0 - a12 * g1) / det, (a11 * g1 - a12 * g0) / det
        B = B + (np.where(ok[:, None], step, 0.0) if singular else step)
    res = (np.hypot(P[..., 0] - B[:, None, 0], P[..., 1] - B[:, None, 1]) - radius_m) * w
    return B, np.sqrt((res * res).sum(axis=1) / count)


@dataclass(frozen=True, eq=False)
class DynamicSolution:
    """All quantities of eqs. (15)-(20) for one dynamic GOACM step (body frame).

    Attributes:
        waypoint: ``(x, y, theta)`` of (20).
        use, anchor: as in :class:`StaticSolution` (anchor is the index of the point used as
            ``A_n`` of the equations).
        center: the obstacle centre ``B`` used (m).
        gamma: eq. (15) (rad); r_OB (m); phi_n (rad); r_OAn (m).
        r_AnB: eq. (16) (m).
        alpha_1: eq. (17) (rad, in ``[0, pi]``); alpha_2: eq. (19) (rad, in ``[0, pi]``).
        r_wp: eq. (18) (m). sign: +-1 of (20).
        deadlock: the safe line pointed at the robot (alpha_1 ~ 0) and epsilon was added.
        safe_point: ``A_n + r_s (A_n - B)/|A_n - B|``.
    """

    waypoint: np.ndarray
    use: str
    anchor: int
    center: np.ndarray
    gamma: float
    r_OB: float
    phi_n: float
    r_OAn: float
    r_AnB: float
    alpha_1: float
    alpha_2: float
    r_wp: float
    sign: float
    deadlock: bool
    safe_point: np.ndarray


def dynamic_solution(inter: Intersections, center_B, use: Use, r_s: float,
                     epsilon: float = DEFAULT_EPSILON,
                     alpha_tol: float = DEFAULT_ALPHA_TOL) -> DynamicSolution:
    """Dynamic GOACM, eqs. (15)-(20), for a circular obstacle with body-frame centre ``B``.

    ``use="last"`` applies (15)-(20) to ``A_n`` exactly as printed; ``use="first"`` applies them
    to ``A_1``. The waypoint is ``S = A + r_s (A - B)/|A - B|`` (the safe line has the direction
    of ``BA``). Extension (not in the paper): if the safe line points straight at the robot
    (``alpha_1 <= alpha_tol``; ``O``, ``A`` and ``B`` collinear with ``A`` between them) the
    robot would deadlock when ``r_OA = r_s``, so ``alpha_1 += epsilon`` as in (11).
    """
    _check_use(use)
    r_s = _check_positive(r_s, "r_s")
    epsilon = _check_positive(epsilon, "epsilon")
    B = np.asarray(center_B, dtype=float).reshape(-1)
    if B.shape != (2,) or not np.all(np.isfinite(B)):
        raise ValueError(f"center_B: expected a finite body-frame point (x, y), got {center_B!r}")
    a = inter.index(use)
    A = inter.points[a]
    rn = float(inter.ranges[a])
    phin = float(inter.angles[a])
    un = _unit(phin)
    r_ob = float(np.hypot(B[0], B[1]))
    gamma = math.atan2(B[1], B[0]) if r_ob > 0 else 0.0  # (15), robot at the origin
    delta = gamma - phin
    r_anb = math.sqrt(max(r_ob * r_ob + rn * rn - 2.0 * r_ob * rn * math.cos(delta), 0.0))  # (16)
    if r_anb > 1e-9:
        alpha1 = math.pi - _acos((rn - r_ob * math.cos(delta)) / r_anb)  # (17)
        w = (A - B) / max(float(np.hypot(*(A - B))), _TINY)
    else:  # B on the surface point: direction BA undefined -> safe line toward the robot
        alpha1 = 0.0
        w = -un
    deadlock = False
    side = _cross(un, w)
    if alpha1 <= alpha_tol:
        deadlock = True
        alpha1 = alpha1 + epsilon
        sign = _use_sign(use)
    else:
        sign = math.copysign(1.0, side) if abs(side) > 1e-12 else _use_sign(use)
    r_wp = math.sqrt(max(rn * rn + r_s * r_s - 2.0 * rn * r_s * math.cos(alpha1), 0.0))  # (18)
    alpha2 = _acos((rn - r_s * math.cos(alpha1)) / r_wp) if r_wp > _TINY else 0.0  # (19)
    heading = phin + sign * alpha2
    waypoint = np.array([r_wp * math.cos(heading), r_wp * math.sin(heading),
                         wrap_angle(heading)])  # (20)
    return DynamicSolution(
        waypoint=waypoint, use=use, anchor=a, center=B.copy(), gamma=gamma, r_OB=r_ob,
        phi_n=phin, r_OAn=rn, r_AnB=r_anb, alpha_1=alpha1, alpha_2=alpha2, r_wp=r_wp,
        sign=sign, deadlock=deadlock, safe_point=A + r_s * w)


def dynamic_waypoint(inter: Intersections, center_B, use: Use, r_s: float,
                     epsilon: float = DEFAULT_EPSILON,
                     alpha_tol: float = DEFAULT_ALPHA_TOL) -> np.ndarray:
    """Body-frame dynamic GOACM waypoint ``(x, y, theta)`` of eq. (20); see
    :func:`dynamic_solution`. Equals ``A + r_s (A - B)/|A - B|`` with heading along ``OS``."""
    return dynamic_solution(inter, center_B, use, r_s, epsilon, alpha_tol).waypoint


def choose_dynamic(inter: Intersections, rel_velocity) -> Use:
    """Section 3.1.2: ``"first"``/``"last"`` by the smaller angle from the relative velocity
    ``Pdot_r - Pdot_o`` (body frame, m/s) to ``OA_1`` / ``OA_n``. Ties -> ``"first"``; a
    (near) zero relative velocity falls back to :func:`choose_static` (the robot heading)."""
    v = np.asarray(rel_velocity, dtype=float).reshape(-1)
    if v.shape != (2,) or not np.all(np.isfinite(v)):
        raise ValueError(f"rel_velocity: expected a finite (vx, vy) in m/s, got {rel_velocity!r}")
    if float(np.hypot(v[0], v[1])) < 1e-9:
        return choose_static(inter)
    psi = math.atan2(v[1], v[0])
    d1 = abs(wrap_angle_scalar(float(inter.angles[0]) - psi))
    dn = abs(wrap_angle_scalar(float(inter.angles[-1]) - psi))
    return "first" if d1 <= dn else "last"


# ---------------------------------------------------------------------------------------------
# several obstacles (3.1.3) and several robots (3.1.4)


def merge_intersections(inters: Sequence[Intersections],
                        start_angle: float | None = None) -> Intersections:
    """Section 3.1.3: all intersections of several obstacles as one set ``A_1..A_n`` numbered
    clockwise over the whole field of view (:func:`formation_marl.core.sensing.clockwise_order`:
    pass ``start_angle`` = the left edge of a limited field of view, i.e. the largest ray angle;
    ``None`` for 360 degrees starts the sweep after the largest empty gap).

    Each point keeps an obstacle id in ``groups`` (the position of its set in ``inters``) so
    that GOACM uses a neighbour point ``A_2`` only from the same obstacle as ``A_1``.
    """
    inters = list(inters)
    if not inters:
        raise ValueError("inters: needs at least one Intersections set")
    ranges = np.concatenate([g.ranges for g in inters])
    angles = _wrap_array(np.concatenate([g.angles for g in inters]))  # (as the constructor)
    rays = np.concatenate([g.ray_indices for g in inters])
    groups = np.concatenate([np.full(g.n, k, dtype=int) for k, g in enumerate(inters)])
    points = np.concatenate([g.points for g in inters])
    idx = _clockwise_index(angles, start_angle)
    # every part is a valid set: only the dtypes the constructor would give remain to be set
    return Intersections._validated(np.asarray(points[idx], dtype=float),
                                    np.asarray(ranges[idx], dtype=float), angles[idx],
                                    np.asarray(rays[idx], dtype=int), groups[idx])


def is_left_of(pos_i, pos_n, direction) -> bool:
    """True if world point ``pos_i`` is strictly on the left of the line through ``pos_n`` with
    world ``direction`` (``cross(direction, pos_i - pos_n) > 0``)."""
    d = np.asarray(direction, dtype=float)
    rel = np.asarray(pos_i, dtype=float)[:2] - np.asarray(pos_n, dtype=float)[:2]
    return _cross(d, rel) > 1e-12


@dataclass(frozen=True)
class TeamChoice:
    """Result of :func:`team_intersection_choice`.

    Attributes:
        case: 1, 2 or 3 (Section 3.1.4 order).
        i: ``"first"``/``"last"`` for robot R_i.
        n: ``"first"``/``"last"`` for robot R_n in case 3, ``None`` otherwise (R_n keeps its
            own choice: it does not avoid (case 1) or is already avoiding (case 2)).
        i_left_of_n: the left/right test used (None in case 1).
    """

    case: int
    i: str
    n: str | None
    i_left_of_n: bool | None


def team_intersection_choice(pos_i, pos_n, *, n_needs_avoidance: bool, n_avoiding: bool,
                             own_choice_i: Use, obstacle_xy=None,
                             heading_n: float | None = None) -> TeamChoice:
    """Section 3.1.4: intersection choice of robot R_i (which should start GOACM) near R_n.

    Case 1 (R_n neither avoiding nor needing to): R_i uses ``own_choice_i`` (its own 3.1.1 /
    3.1.2 rule). Case 2 (R_n already runs GOACM): R_i left of R_n -> ``A_i1`` ("first"), else
    ``A_in`` ("last"). Case 3 (R_n should also start): left -> R_i "first" and R_n "last"
    (``A_i1``, ``A_nm``); otherwise R_i "last" and R_n "first". Case 2 has priority over case 3.

    "Left" frame: the line through R_n along the direction from the robots' midpoint to the
    obstacle (``obstacle_xy``, world, e.g. the centroid of the sensed points), so the test is
    antisymmetric in i and n. Without ``obstacle_xy`` the direction is R_n's heading
    ``heading_n`` (rad, world). A robot exactly on that line counts as "not left".
    Positions are world ``(x, y)`` (extra pose entries are ignored).
    """
    _check_use(own_choice_i)
    if not (n_avoiding or n_needs_avoidance):
        return TeamChoice(case=1, i=own_choice_i, n=None, i_left_of_n=None)
    pi_ = np.asarray(pos_i, dtype=float)[:2]
    pn_ = np.asarray(pos_n, dtype=float)[:2]
    if obstacle_xy is not None:
        direction = np.asarray(obstacle_xy, dtype=float)[:2] - 0.5 * (pi_ + pn_)
        if float(np.hypot(*direction)) < 1e-12:
            if heading_n is None:
                raise ValueError("obstacle_xy coincides with the robots' midpoint; give "
                                 "heading_n as well")
            direction = _unit(heading_n)
    elif heading_n is not None:
        direction = _unit(float(heading_n))
    else:
        raise ValueError("team_intersection_choice: give obstacle_xy or heading_n to define "
                         "the left side")
    left = is_left_of(pi_, pn_, direction)
    if n_avoiding:
        return TeamChoice(case=2, i="first" if left else "last", n=None, i_left_of_n=left)
    return TeamChoice(case=3, i="first" if left else "last", n="last" if left else "first",
                      i_left_of_n=left)


# ---------------------------------------------------------------------------------------------
# block (A) of Fig. 10 (Section 3.2)


def phi_wd(anchor_angle: float, formation_waypoint_body) -> float:
    """Case 1 angle ``phi_wd`` (rad, wrapped): from ``OA_i`` (the point GOACM would use, body
    angle ``anchor_angle``) to the line robot -> formation waypoint (body-frame x, y).

    A formation waypoint at the robot itself has no direction; 0 is returned (block (A) then
    starts GOACM when the obstacle is inside the protected shell, the conservative choice).
    """
    wp = np.asarray(formation_waypoint_body, dtype=float).reshape(-1)[:2]
    if not (math.isfinite(anchor_angle) and np.isfinite(wp).all()):
        raise ValueError("phi_wd: anchor_angle and formation_waypoint_body must be finite")
    x, y = float(wp[0]), float(wp[1])
    if float(np.hypot(x, y)) < 1e-12:
        return 0.0
    return float(wrap_angle_scalar(math.atan2(y, x) - float(anchor_angle)))


@dataclass(frozen=True)
class BlockADecision:
    """Outcome of block (A) of Fig. 10.

    Attributes:
        start: start GOACM this step.
        obstacle_free: the pseudocode's "obstacle free" (``r_m >= r_p`` or nothing sensed).
        reason: one of ``"nothing_sensed"``, ``"outside_shell"``, ``"moving_away"``
            (Case 1), ``"in_shell"``, ``"no_comms"`` (Case 2), ``"no_comms_nothing_sensed"``.
    """

    start: bool
    obstacle_free: bool
    reason: str


def block_a(r_m: float, r_d: float, r_p: float, phi_wd: float | None,
            comms_up: bool) -> BlockADecision:
    """Block (A) of Fig. 10, exactly as its pseudocode plus Case 2 of the Remark.

    With the link to the leader up (pseudocode)::

        if r_m < r_d:
            if r_m < r_p:        obstacle not free; start GOACM iff |phi_wd| < pi/2
            else:                obstacle free
        else:                    obstacle free

    (Case 1 in the text says "do not start if |phi_wd| > pi/2"; at exactly pi/2 we follow the
    pseudocode: not started.) Case 2, no link to the leader: GOACM is started "regardless of the
    measured distance" and of ``phi_wd`` (the formation waypoint needed for it is unknown) --
    but only if something is sensed (``r_m < r_d``); with no hit at all there is no intersection
    to build a waypoint from, so GOACM is not started (reason ``"no_comms_nothing_sensed"``;
    the caller decides what to do without leader information).

    Args:
        r_m: minimum measured range (m), ``>= 0`` (``r_d`` or more, or inf, means nothing).
        r_d: sensor range (m), > 0. r_p: protected-shell radius (m), > 0.
        phi_wd: Case 1 angle (rad) from :func:`phi_wd`; may be None only when it is not needed.
        comms_up: whether the follower can communicate with its leader.
    """
    if math.isnan(r_m) or r_m < 0:
        raise ValueError(f"r_m: {r_m!r} must be >= 0 m (inf allowed)")
    _check_positive(r_d, "r_d")
    _check_positive(r_p, "r_p")
    sensed = r_m < r_d
    in_shell = sensed and r_m < r_p
    if not comms_up:
        if sensed:
            return BlockADecision(True, not in_shell, "no_comms")
        return BlockADecision(False, True, "no_comms_nothing_sensed")
    if not sensed:
        return BlockADecision(False, True, "nothing_sensed")
    if not in_shell:
        return BlockADecision(False, True, "outside_shell")
    if phi_wd is None or not math.isfinite(phi_wd):
        raise ValueError("phi_wd: a finite angle (rad) is needed when the obstacle is inside "
                         "the protected shell and the leader link is up")
    if abs(wrap_angle(phi_wd)) < math.pi / 2:
        return BlockADecision(True, False, "in_shell")
    return BlockADecision(False, False, "moving_away")


def should_start_goacm(r_m: float, r_d: float, r_p: float, phi_wd: float | None,
                       comms_up: bool) -> bool:
    """Block (A) of Fig. 10 as a boolean; see :func:`block_a` for the exact rules."""
    return block_a(r_m, r_d, r_p, phi_wd, comms_up).start


# ---------------------------------------------------------------------------------------------
# convenience: one full GOACM step


def goacm_static_step(inters: Sequence[Intersections], r_s: float, use: Use | None = None,
                      epsilon: float = DEFAULT_EPSILON,
                      start_angle: float | None = None) -> StaticSolution:
    """Merge all sensed obstacles (3.1.3, ``start_angle`` as in :func:`merge_intersections`),
    choose A_1/A_n (3.1.1, unless ``use`` is given, e.g. from
    :func:`team_intersection_choice`) and solve (9)-(14)."""
    merged = merge_intersections(inters, start_angle)
    return static_solution(merged, use or choose_static(merged), r_s, epsilon)


def goacm_dynamic_step(inter: Intersections, radius: float, rel_velocity, r_s: float,
                       use: Use | None = None, epsilon: float = DEFAULT_EPSILON
                       ) -> DynamicSolution:
    """Estimate ``B`` from the hits and the known ``radius`` (m), choose A_1/A_n by the relative
    velocity (3.1.2, unless ``use`` is given) and solve (15)-(20)."""
    B = estimate_circle_center(inter, radius)
    return dynamic_solution(inter, B, use or choose_dynamic(inter, rel_velocity), r_s, epsilon)
