"""Formation geometry, eq. (8), waypoint model (21)-(23) and the leader graph."""

import math
import re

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


# --- edges found by mutation testing (docs/testing.md) ------------------------------------

@pytest.mark.parametrize("bad", [(0.0, 0.0), 1.0, (0.0, None, 0.0), (0.0, math.inf, 0.0)],
                         ids=["2-vector", "scalar", "None", "inf"])
def test_bad_poses_raise_a_value_error_naming_the_argument(bad):
    ok = (0.0, 0.0, 0.0)
    calls = {
        "leader_pose": [lambda: formation_waypoint(bad, 1.0, 0.0),
                        lambda: formation_errors(bad, ok, 1.0, 0.0),
                        lambda: waypoint_velocity(bad, 0.3, 0.1, 1.0, 0.0),
                        lambda: waypoint_xy_velocity(bad, 0.3, 0.1, 1.0, 0.0)],
        "follower_pose": [lambda: formation_errors(ok, bad, 1.0, 0.0)],
    }
    for name, fns in calls.items():
        for fn in fns:
            with pytest.raises(ValueError, match=rf"^{name}: expected finite \(x, y, theta\)"):
                fn()


def test_single_poses_give_python_floats_and_batches_give_arrays_of_the_batch_shape():
    leaders = np.array([[0.0, 0.0, 0.0], [1.0, 2.0, math.pi / 2], [-1.0, 0.5, -2.0],
                        [3.0, -1.0, 3.0], [0.0, 1.0, 1.0], [2.0, 2.0, -0.5]])
    followers = leaders[::-1] + 0.25
    l, beta = 1.2, -math.pi / 3
    # one pose: Python floats (not numpy scalars)
    for value in (*formation_errors(leaders[1], followers[1], l, beta),
                  *waypoint_velocity(leaders[1], 0.3, 0.1, l, beta)):
        assert type(value) is float
    for shape in [(6,), (2, 3)]:
        L, F = leaders.reshape(*shape, 3), followers.reshape(*shape, 3)
        wp = formation_waypoint(L, l, beta)
        d, b = formation_errors(L, F, l, beta)
        assert wp.shape == (*shape, 3) and d.shape == shape and b.shape == shape
        for i in np.ndindex(shape):
            # closed form of eq. (8), row by row
            x, y, th = L[i]
            np.testing.assert_allclose(
                wp[i], [x - l * math.cos(beta + th), y - l * math.sin(beta + th),
                        math.atan2(math.sin(th), math.cos(th))], atol=1e-12)
            dx, dy = x - F[i][0], y - F[i][1]
            assert d[i] == pytest.approx(math.hypot(dx, dy) - l, abs=1e-12)
            e = math.atan2(dy, dx) - th - beta
            assert b[i] == pytest.approx(math.atan2(math.sin(e), math.cos(e)), abs=1e-12)
    # eqs. (21)-(23) elementwise: v_iw = v_L + l sin(beta) w_L, w_iw = w_L
    betas = np.array([0.0, 0.5, 1.0, -1.0])
    v, w = waypoint_velocity(leaders[:4], np.array([0.1, 0.2, 0.3, 0.4]), 0.5, l, betas)
    np.testing.assert_allclose(v, [0.1 + 0.6 * math.sin(0.0), 0.2 + 0.6 * math.sin(0.5),
                                   0.3 + 0.6 * math.sin(1.0), 0.4 + 0.6 * math.sin(-1.0)],
                               atol=1e-12)
    assert v.shape == (4,) and w == 0.5


def test_formation_waypoints_follow_a_custom_root_name():
    links = {"f1": FormationLink("boss", 1.0, 0.0), "f2": FormationLink("f1", 2.0, math.pi / 2)}
    wps = formation_waypoints(links, {"boss": (1.0, 1.0, 0.0), "f1": (0.0, 1.0, 0.0)},
                              root="boss")
    np.testing.assert_allclose(wps["f1"], [0.0, 1.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(wps["f2"], [0.0, -1.0, 0.0], atol=1e-12)  # 2 m to f1's right
    assert resolve_formation(links, root="boss") == ["f1", "f2"]


def test_resolve_error_messages_name_the_field_and_the_allowed_values():
    with pytest.raises(ConfigError, match=r"^team: expected a mapping follower -> FormationLink"):
        resolve_formation([("f1", FormationLink("leader", 1.0, 0.0))], where="team")
    with pytest.raises(ConfigError, match=r"^formation\.f1: expected a FormationLink, got tuple$"):
        resolve_formation({"f1": ("leader", 1.0, 0.0)})
    with pytest.raises(ConfigError, match=re.escape(
            "formation.f1.leader: unknown leader 'ghost'; allowed: ['f2', 'leader']")):
        resolve_formation({"f1": FormationLink("ghost", 1.0, 0.0),
                           "f2": FormationLink("leader", 1.0, 0.0)})
    with pytest.raises(ConfigError, match=re.escape(
            "formation.f1.leader: leader cycle f1 -> f2 -> f1 never reaches 'leader'")):
        resolve_formation({"f1": FormationLink("f2", 1.0, 0.0),
                           "f2": FormationLink("f1", 1.0, 0.0)})


@pytest.mark.parametrize("beta", [-math.pi, math.pi])
def test_bearing_bounds_are_inclusive(beta):
    link = FormationLink("leader", 1.0, beta)
    assert resolve_formation({"f1": link}) == ["f1"]
    # both ends put the follower straight ahead of the leader
    np.testing.assert_allclose(formation_waypoint((0.0, 0.0, 0.0), 1.0, beta)[:2], [1.0, 0.0],
                               atol=1e-12)


def _tampered(l=1.0, beta=0.0):
    """A FormationLink whose fields were overwritten after its checks ran (frozen dataclasses
    can still be altered with object.__setattr__): resolve_formation re-checks every link."""
    link = FormationLink("leader", 1.0, 0.0)
    object.__setattr__(link, "l", l)
    object.__setattr__(link, "beta", beta)
    return link


@pytest.mark.parametrize("l", [0.0, -1.0, math.inf, math.nan, "1.0"])
def test_resolve_rechecks_the_distance_of_each_link(l):
    with pytest.raises(ConfigError, match=r"^formation\.f1\.l: .* outside the allowed range"):
        resolve_formation({"f1": _tampered(l=l)})


@pytest.mark.parametrize("beta", [4.0, -3.2, math.inf, math.nan])
def test_resolve_rechecks_the_bearing_of_each_link(beta):
    with pytest.raises(ConfigError, match=r"^formation\.f1\.beta: .* outside the allowed range"):
        resolve_formation({"f1": _tampered(beta=beta)})


@pytest.mark.parametrize("field, kwargs", [("l", {"l": True}), ("beta", {"beta": False}),
                                           ("l", {"l": "1.0"}), ("beta", {"beta": None})])
def test_link_rejects_booleans_and_non_numbers_naming_the_field(field, kwargs):
    args = {"leader": "leader", "l": 1.0, "beta": 0.0, **kwargs}
    with pytest.raises(ConfigError, match=rf"^{field}: expected a number, got "):
        FormationLink(**args)
