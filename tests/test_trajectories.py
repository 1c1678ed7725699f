"""Reference trajectories (``formation_marl.core.trajectories``) against hand-computed values.

Every expected number below is worked out by hand from the trajectory's definition (a 3-4-5
triangle gives exact direction cosines); velocities and accelerations are also checked
against central differences of the positions.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from formation_marl.core.trajectories import (
    REST_SPEED2,
    Linear,
    Piecewise,
    Segment,
    Sinusoid,
    Stationary,
    paper_leader_reference,
)

#: direction with cos = 0.8, sin = 0.6 (a 3-4-5 triangle), and its reverse
H = math.atan2(3.0, 4.0)


def _piecewise() -> Piecewise:
    """From (1, -1): along H accelerating (1 m/s + 0.5 m/s^2, 2 s: 3 m, ends at 2 m/s), an
    instant reversal decelerating to a stop (2 m/s - 0.5 m/s^2, 4 s: 4 m back), then from rest
    along (-0.6, 0.8) at 0.4 m/s^2 for 0.5 s, then along +x at 1 m/s (the last segment runs on
    past its duration)."""
    return Piecewise(1.0, -1.0, (Segment(2.0, H, 1.0, 0.5),
                                 Segment(4.0, H + math.pi, 2.0, -0.5),
                                 Segment(0.5, math.atan2(0.8, -0.6), 0.0, 0.4),
                                 Segment(1.0, 0.0, 1.0, 0.0)))


#: t -> (position, velocity, acceleration) of _piecewise(), by hand
PIECEWISE_BY_HAND = {
    -1.0: ((1.0, -1.0), (0.8, 0.6), (0.4, 0.3)),          # before the start: held at t = 0
    0.0: ((1.0, -1.0), (0.8, 0.6), (0.4, 0.3)),
    0.5: ((1.45, -0.6625), (1.0, 0.75), (0.4, 0.3)),      # d = 0.5 + 0.25 * 0.25 = 0.5625
    2.0: ((3.4, 0.8), (1.6, 1.2), (0.4, 0.3)),            # the joint belongs to segment 1
    3.0: ((2.0, -0.25), (-1.2, -0.9), (0.4, 0.3)),        # tau = 1: d = 2 - 0.25 = 1.75 back
    6.25: ((0.1925, -1.59), (-0.06, 0.08), (-0.24, 0.32)),  # from rest at (0.2, -1.6)
    9.0: ((2.67, -1.56), (1.0, 0.0), (0.0, 0.0)),        # from (0.17, -1.56): 2.5 m along +x
}


@pytest.mark.parametrize("t", sorted(PIECEWISE_BY_HAND))
def test_piecewise_position_velocity_and_acceleration_by_hand(t):
    traj = _piecewise()
    p, v, a = PIECEWISE_BY_HAND[t]
    np.testing.assert_allclose(traj.position(t), p, atol=1e-12)
    np.testing.assert_allclose(traj.velocity(t), v, atol=1e-12)
    np.testing.assert_allclose(traj.acceleration(t), a, atol=1e-12)


def _central_differences(traj, t, h=1e-5):
    v = (traj.position(t + h) - traj.position(t - h)) / (2 * h)
    a = (traj.velocity(t + h) - traj.velocity(t - h)) / (2 * h)
    return v, a


TRAJECTORIES = {
    "linear": Linear(x0=1.0, y0=2.0, vx=0.5, vy=-0.25),
    "sinusoid": Sinusoid(vx=0.3, amplitude=0.8, omega=0.7, x0=-1.0, y0=0.5, phase=0.4,
                         heading=0.9),
    "piecewise": _piecewise(),
}


@pytest.mark.parametrize("name", sorted(TRAJECTORIES))
def test_velocity_and_acceleration_are_the_derivatives_of_the_position(name):
    traj = TRAJECTORIES[name]
    for t in (0.3, 1.1, 3.7, 6.4, 8.0):  # inside segments for the piecewise path
        v, a = _central_differences(traj, t)
        np.testing.assert_allclose(traj.velocity(t), v, atol=1e-7)
        np.testing.assert_allclose(traj.acceleration(t), a, atol=1e-7)


def test_linear_and_stationary_by_hand():
    lin = TRAJECTORIES["linear"]
    np.testing.assert_allclose(lin.position(4.0), [3.0, 1.0], atol=1e-15)
    np.testing.assert_array_equal(lin.velocity(4.0), [0.5, -0.25])
    np.testing.assert_array_equal(lin.acceleration(4.0), [0.0, 0.0])
    assert lin.unicycle(4.0) == (pytest.approx(math.hypot(0.5, 0.25), abs=1e-15), 0.0)
    still = Stationary(2.0, -3.0)
    for t in (0.0, 5.0):
        np.testing.assert_array_equal(still.position(t), [2.0, -3.0])
        np.testing.assert_array_equal(still.velocity(t), [0.0, 0.0])
        np.testing.assert_array_equal(still.acceleration(t), [0.0, 0.0])
        assert still.unicycle(t) == (0.0, 0.0)
        np.testing.assert_array_equal(still.pose(t), [2.0, -3.0, 0.0])


def test_sinusoid_rotated_about_its_start_by_hand():
    # heading pi/2: the local x (vx t) points along +y, the local y (the oscillation) along -x
    s = Sinusoid(vx=0.3, amplitude=0.8, omega=0.7, x0=-1.0, y0=0.5, phase=0.4,
                 heading=math.pi / 2)
    t = 2.0
    arg = 0.7 * t + 0.4
    np.testing.assert_allclose(s.position(t), [-1.0 - 0.8 * math.sin(arg), 0.5 + 0.3 * t],
                               atol=1e-12)
    np.testing.assert_allclose(s.velocity(t), [-0.8 * 0.7 * math.cos(arg), 0.3], atol=1e-12)
    np.testing.assert_allclose(s.acceleration(t), [0.8 * 0.49 * math.sin(arg), 0.0],
                               atol=1e-12)
    # heading 0 with a phase: the phase shifts the oscillation forward in time
    s0 = Sinusoid(vx=0.3, amplitude=0.8, omega=0.7, x0=-1.0, y0=0.5, phase=0.4)
    np.testing.assert_allclose(s0.position(0.0), [-1.0, 0.5 + 0.8 * math.sin(0.4)],
                               atol=1e-12)


def test_paper_leader_reference_is_eq_42():
    ref = paper_leader_reference()
    for t in (0.0, 5.0, 20.0):
        np.testing.assert_allclose(ref.position(t), [0.38 * t, 1.5 * math.sin(0.18 * t)],
                                   atol=1e-12)
        np.testing.assert_allclose(ref.velocity(t), [0.38, 1.5 * 0.18 * math.cos(0.18 * t)],
                                   atol=1e-12)


def test_unicycle_of_a_rotated_sinusoid_is_rotation_invariant():
    """Speed and turn rate do not depend on the heading the path is rotated by:
    v = |(vx, A w cos)|, w = vx (-A w^2 sin) / v^2 in the unrotated frame."""
    vx, amp, om, ph = 0.3, 0.8, 0.7, 0.4
    s = TRAJECTORIES["sinusoid"]  # rotated by 0.9 rad
    for t in (0.5, 2.0, 4.5):
        vy = amp * om * math.cos(om * t + ph)
        ay = -amp * om ** 2 * math.sin(om * t + ph)
        v, w = s.unicycle(t)
        assert v == pytest.approx(math.hypot(vx, vy), abs=1e-12)
        assert w == pytest.approx(vx * ay / (vx ** 2 + vy ** 2), abs=1e-12)


def test_unicycle_rest_threshold_is_strict():
    # speed^2 exactly at REST_SPEED2 is not at rest (REST_SPEED2 is "below which")
    edge = Linear(vx=math.sqrt(REST_SPEED2))
    assert edge.velocity_xy(0.0)[0] ** 2 == REST_SPEED2
    assert edge.unicycle(0.0) == (math.sqrt(REST_SPEED2), 0.0)
    below = Linear(vx=0.5 * math.sqrt(REST_SPEED2))
    assert below.unicycle(0.0) == (0.0, 0.0)


def test_pose_heading_is_the_direction_of_travel():
    # westward: atan2(0, -1) = pi (a check that read only the y speed would report 0)
    np.testing.assert_allclose(Linear(vx=-1.0).pose(2.0), [-2.0, 0.0, math.pi], atol=1e-15)
    # a fast turn below 1 m/s: the heading is that of the velocity at t, not a moment later
    s = Sinusoid(vx=0.5, amplitude=0.1, omega=5.0)
    for t in (math.pi / 10, 0.1, 1.0):
        vy = 0.1 * 5.0 * math.cos(5.0 * t)
        assert s.pose(t)[2] == pytest.approx(math.atan2(vy, 0.5), abs=1e-12)


def test_pose_at_a_stop_looks_at_the_motion_just_after():
    traj = _piecewise()
    # t = 6: stopped between the reversal and the segment along (-0.6, 0.8)
    np.testing.assert_allclose(traj.pose(6.0), [0.2, -1.6, math.atan2(0.8, -0.6)],
                               atol=1e-12)
    # t = 2 on the joint of a path that turns from +x to +y at full speed: still +x
    turn = Piecewise(0.0, 0.0, (Segment(2.0, 0.0, 1.0), Segment(1.0, math.pi / 2, 1.0)))
    np.testing.assert_allclose(turn.pose(2.0), [2.0, 0.0, 0.0], atol=1e-15)


def test_pose_of_a_path_at_rest_for_good_has_heading_zero():
    # a parked piecewise obstacle "facing" west has velocity (-0.0, 0.0): heading 0, not pi
    parked = Piecewise(3.0, 4.0, (Segment(1.0, math.pi, 0.0),))
    assert math.copysign(1.0, parked.velocity(0.5)[0]) == -1.0
    np.testing.assert_array_equal(parked.pose(0.5), [3.0, 4.0, 0.0])
    np.testing.assert_array_equal(Stationary(1.0, 1.0).pose(3.0), [1.0, 1.0, 0.0])


def test_piecewise_needs_a_segment():
    with pytest.raises(ValueError, match="at least one segment"):
        Piecewise(0.0, 0.0, ()).position(0.0)
