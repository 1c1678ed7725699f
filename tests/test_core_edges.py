"""Edges of ``formation_marl.core`` that mutation testing found unguarded (docs/testing.md),
with closed-form expectations."""

from __future__ import annotations

import math

import numpy as np

from formation_marl.core.angles import body_to_world, rotation, world_to_body, wrap_angle


# ---------------------------------------------------------------------- angles
def test_rotation_matrix_closed_form_and_agrees_with_body_to_world():
    np.testing.assert_allclose(rotation(math.pi / 2), [[0.0, -1.0], [1.0, 0.0]], atol=1e-15)
    th = 0.3
    np.testing.assert_allclose(rotation(th), [[math.cos(th), -math.sin(th)],
                                              [math.sin(th), math.cos(th)]], rtol=0, atol=0)
    v = np.array([0.7, -0.2])
    pose = (1.0, 2.0, th)
    np.testing.assert_allclose(body_to_world(v, pose), rotation(th) @ v + pose[:2], atol=1e-15)


def test_single_points_and_batches_keep_their_shapes():
    pose = (1.0, -2.0, math.pi / 2)
    # a world point 1 m ahead (+y) and 2 m to the left (-x) of a robot facing +y
    np.testing.assert_allclose(world_to_body((-1.0, -1.0), pose), [1.0, 2.0], atol=1e-12)
    assert world_to_body((0.0, 0.0), pose).shape == (2,)
    batch = np.zeros((4, 3, 2))
    assert world_to_body(batch, pose).shape == (4, 3, 2)
    assert body_to_world(batch, pose).shape == (4, 3, 2)
    np.testing.assert_allclose(world_to_body([[0.0, -2.0], [1.0, -1.0]], pose),
                               [[0.0, 1.0], [1.0, 0.0]], atol=1e-12)


def test_wrap_angle_returns_a_float_for_a_scalar_and_an_array_otherwise():
    assert type(wrap_angle(4.0)) is float and wrap_angle(4.0) == 4.0 - 2.0 * math.pi
    assert type(wrap_angle(np.float32(1.0))) is float
    out = wrap_angle(np.array([4.0]))
    assert isinstance(out, np.ndarray) and out.shape == (1,)
    assert wrap_angle(3) == 3.0 and wrap_angle([7]).tolist() == [7.0 - 2.0 * math.pi]
