"""sim.geometry: obstacle gaps and closest points against closed forms."""

from __future__ import annotations

import math

import numpy as np
import pytest

from formation_marl.sim.config import ObstacleConfig
from formation_marl.sim.geometry import gap_segment, obstacle_gap, polyline_crosses


def circle(x, y, r):
    return ObstacleConfig(shape="circle", position=(x, y), radius=r)


def box(x, y, w, h, angle=0.0):
    return ObstacleConfig(shape="box", position=(x, y), size=(w, h), angle=angle)


def test_gaps_closed_forms():
    assert obstacle_gap(circle(0, 0, 0.3), circle(1, 0, 0.2)) == pytest.approx(0.5)
    assert obstacle_gap(circle(0, 0, 0.3), circle(0.4, 0, 0.2)) == pytest.approx(-0.1)
    # circle beside a box face, and facing a box corner rotated 45 degrees
    assert obstacle_gap(box(0, 0, 1.0, 0.4), circle(0, 0.5, 0.1)) == pytest.approx(0.2)
    d = obstacle_gap(box(0, 0, 1.0, 1.0, math.pi / 4), circle(1.0, 0, 0.1))
    assert d == pytest.approx(1.0 - math.sqrt(0.5) - 0.1)
    # two boxes face to face, and a cross with no corner inside the other box
    assert obstacle_gap(box(0, 0, 1, 1), box(1.3, 0.2, 1, 1)) == pytest.approx(0.3)
    assert obstacle_gap(box(0, 0, 1.0, 0.2), box(0, 0, 0.2, 1.0)) == pytest.approx(-0.2)


def test_gap_segment_and_crossing():
    a, b = gap_segment(circle(0, 0, 0.3), circle(1, 1, 0.2))
    u = np.array([1.0, 1.0]) / math.sqrt(2)
    np.testing.assert_allclose(a, 0.3 * u, atol=1e-9)
    np.testing.assert_allclose(b, (1, 1) - 0.2 * u, atol=1e-9)
    a, b = gap_segment(box(0, 0, 1, 1), circle(0.2, 1.5, 0.3))
    np.testing.assert_allclose(a, [0.2, 0.5], atol=1e-6)
    np.testing.assert_allclose(b, [0.2, 1.2], atol=1e-6)
    path = np.array([[-1.0, 0.8], [0.0, 0.9], [1.0, 0.8]])
    assert polyline_crosses(path, a, b)
    assert not polyline_crosses(path + (0, 1.0), a, b)
