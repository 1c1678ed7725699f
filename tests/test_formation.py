"""Formation geometry, eq. (8), waypoint model (21)-(23) and the leader graph."""

import math

import numpy as np
import pytest

from formation_marl.configio import ConfigError, from_mapping
from formation_marl.core.formation import (
    FormationLink,
    formation_errors,
    formation_waypoint,
    formation_waypoints,
    resolve_formation,
    waypoint_velocity,
    waypoint_xy_velocity,
)


def test_waypoint_closed_form_section_5_1():
    # Section 5.1: l = 1.2, beta_10 = -pi/3 -> follower 1 sits behind-left of the leader
    wp = formation_waypoint((0.0, 0.0, 0.0), 1.2, -math.pi / 3)
    np.testing.assert_allclose(wp, [-0.6, 1.2 * math.sin(math.pi / 3), 0.0], atol=1e-12)
    wp = formation_waypoint((0.0, 0.0, 0.0), 1.2, math.pi / 3)
    np.testing.assert_allclose(wp, [-0.6, -1.2 * math.sin(math.pi / 3), 0.0], atol=1e-12)


def test_waypoint_rotates_with_leader_heading():
    wp = formation_waypoint((1.0, 2.0, math.pi / 2), 1.0, 0.0)
    np.testing.assert_allclose(wp, [1.0, 1.0, wp[2]], atol=1e-12)
    assert wp[2] == pytest.approx(math.pi / 2)
    # heading is wrapped
    assert formation_waypoint((0, 0, 3 * math.pi), 1.0, 0.0)[2] == pytest.approx(-math.pi)


def test_errors_vanish_at_waypoint_and_measure_offsets():
    rng = np.random.default_rng(0)
    for _ in range(50):
        leader = rng.uniform(-5, 5, 3)
        l, beta = rng.uniform(0.2, 3.0), rng.uniform(-math.pi, math.pi)
        wp = formation_waypoint(leader, l, beta)
        d, b = formation_errors(leader, (wp[0], wp[1], rng.uniform(-3, 3)), l, beta)
        assert d == pytest.approx(0.0, abs=1e-12)
        assert b == pytest.approx(0.0, abs=1e-9)
    # follower 0.5 m further away along the same bearing: distance error +0.5, bearing 0
    d, b = formation_errors((0, 0, 0), (-1.5, 0.0, 0.0), 1.0, 0.0)
    assert (d, b) == pytest.approx((0.5, 0.0))
    # follower straight to the leader's right (y = -1): measured beta = atan2(1, 0) = +pi/2
    d, b = formation_errors((0, 0, 0), (0.0, -1.0, 0.0), 1.0, 0.0)
    assert d == pytest.approx(0.0)
    assert b == pytest.approx(math.pi / 2)
    # bearing error is wrapped
    _, b = formation_errors((0, 0, 0), (1.0, 0.0, 0.0), 1.0, -math.pi + 0.1)
    assert -math.pi <= b < math.pi and b == pytest.approx(-0.1)


def _circle_pose(t, v, w):
    return np.array([v / w * math.sin(w * t), v / w * (1 - math.cos(w * t)), w * t])


@pytest.mark.parametrize("beta", [-math.pi / 3, 0.0, 1.0, math.pi / 2])
def test_waypoint_velocity_matches_numerical_derivative(beta):
    v, w, l, t, h = 0.4, 0.3, 1.2, 2.0, 1e-6
    p0 = formation_waypoint(_circle_pose(t - h, v, w), l, beta)
    p1 = formation_waypoint(_circle_pose(t + h, v, w), l, beta)
    num = (p1[:2] - p0[:2]) / (2 * h)
    pose = _circle_pose(t, v, w)
    np.testing.assert_allclose(waypoint_xy_velocity(pose, v, w, l, beta), num, atol=1e-6)
    vw, ww = waypoint_velocity(pose, v, w, l, beta)
    th = pose[2]
    assert vw == pytest.approx(num @ [math.cos(th), math.sin(th)], abs=1e-6)
    assert vw == pytest.approx(v + l * w * math.sin(beta))
    assert ww == w


def test_resolve_chain_and_branches():
    links = {
        "f3": FormationLink("f1", 1.0, 0.5),
        "f1": FormationLink("leader", 1.2, -math.pi / 3),
        "f2": FormationLink("leader", 1.2, math.pi / 3),
        "f4": FormationLink("f3", 0.8, 0.0),
    }
    order = resolve_formation(links)
    assert sorted(order) == sorted(links)
    for name, link in links.items():
        if link.leader != "leader":
            assert order.index(link.leader) < order.index(name)
    wps = formation_waypoints(links, {"leader": (0, 0, 0), "f1": (-1, 1, 0), "f3": (-2, 1, 0)})
    np.testing.assert_allclose(wps["f3"], formation_waypoint((-1, 1, 0), 1.0, 0.5))
    with pytest.raises(KeyError, match="f1"):
        formation_waypoints(links, {"leader": (0, 0, 0)})


def test_resolve_rejects_bad_graphs():
    with pytest.raises(ConfigError, match=r"formation\.f1\.leader.*cycle"):
        resolve_formation({"f1": FormationLink("f2", 1.0, 0.0),
                           "f2": FormationLink("f1", 1.0, 0.0)})
    with pytest.raises(ConfigError, match=r"formation\.f1\.leader.*unknown leader 'ghost'"):
        resolve_formation({"f1": FormationLink("ghost", 1.0, 0.0)})
    with pytest.raises(ConfigError, match=r"formation\.f1\.leader.*itself"):
        resolve_formation({"f1": FormationLink("f1", 1.0, 0.0)})
    with pytest.raises(ConfigError, match=r"formation\.leader"):
        resolve_formation({"leader": FormationLink("leader", 1.0, 0.0)})
    with pytest.raises(ConfigError, match=r"formation\.f1"):
        resolve_formation({"f1": ("leader", 1.0, 0.0)})


@pytest.mark.parametrize("l", [0.0, -1.0, float("nan"), float("inf")])
def test_link_rejects_non_positive_distance(l):
    with pytest.raises(ConfigError, match=r"^l:"):
        FormationLink("leader", l, 0.0)
    with pytest.raises(ConfigError, match=r"f1\.l"):
        from_mapping(FormationLink, {"leader": "leader", "l": l, "beta": 0.0}, "f1")


def test_link_rejects_bad_beta_and_leader():
    with pytest.raises(ConfigError, match=r"beta"):
        FormationLink("leader", 1.0, 4.0)
    with pytest.raises(ConfigError, match=r"leader"):
        FormationLink("", 1.0, 0.0)
    link = from_mapping(FormationLink, {"leader": "leader", "l": 1.2, "beta": -1.0})
    assert link == FormationLink("leader", 1.2, -1.0)
