import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from formation_marl.core.angles import body_to_world, world_to_body, wrap_angle


@given(st.floats(-1e6, 1e6, allow_nan=False))
def test_wrap_is_half_open_and_equivalent(a):
    w = wrap_angle(a)
    assert -np.pi <= w < np.pi
    assert abs(np.sin(w) - np.sin(a)) < 1e-6 and abs(np.cos(w) - np.cos(a)) < 1e-6


def test_wrap_edge_cases():
    assert wrap_angle(np.pi) == -np.pi
    assert wrap_angle(np.nextafter(-np.pi, -4)) < np.pi
    assert wrap_angle(np.nextafter(-np.pi, -4)) >= -np.pi
    arr = wrap_angle(np.array([3 * np.pi, -3 * np.pi, 0.5]))
    assert np.all(arr < np.pi) and np.isclose(arr[2], 0.5)


def test_frames_round_trip():
    pose = (1.0, -2.0, 0.7)
    pts = np.array([[0.3, 0.4], [-1.0, 2.0]])
    np.testing.assert_allclose(world_to_body(body_to_world(pts, pose), pose), pts, atol=1e-12)
    np.testing.assert_allclose(body_to_world([1.0, 0.0], (0, 0, np.pi / 2)), [0.0, 1.0],
                               atol=1e-12)


def test_scalar_wrap_is_bit_identical_and_half_open():
    from formation_marl.core.angles import wrap_angle_scalar

    rng = np.random.default_rng(0)
    for a in [*rng.uniform(-50, 50, 2000), np.pi, -np.pi, np.nextafter(-np.pi, -4), 0.0]:
        w = wrap_angle_scalar(float(a))
        assert w == wrap_angle(float(a)) and -np.pi <= w < np.pi


def test_scalar_and_array_kernel_modes_give_the_same_bits():
    """core.angles.SCALAR / ARRAY: the kernels' elementary functions agree bit for bit (what
    lets the task layer evaluate the core kernels on floats); hypot is not promised."""
    import math

    from formation_marl.core.angles import ARRAY, SCALAR

    rng = np.random.default_rng(7)
    edges = [math.pi, -math.pi, 0.0, -0.0, math.nextafter(-math.pi, -4.0), 3 * math.pi]
    x = np.concatenate([rng.uniform(-40.0, 40.0, 4000), edges])
    y = rng.uniform(-5.0, 5.0, x.size)
    for name in ("cos", "sin", "wrap"):
        arr = getattr(ARRAY, name)(x)
        assert arr.tobytes() == np.array([getattr(SCALAR, name)(float(v)) for v in x]).tobytes()
    arr = ARRAY.atan2(y, x)
    assert arr.tobytes() == np.array([SCALAR.atan2(float(a), float(b))
                                      for a, b in zip(y, x, strict=True)]).tobytes()


def test_wrap_angles_takes_python_floats_and_numpy_scalars():
    """wrap_angles (the ARRAY kernels' wrap) on one value: 3 pi / 2 is -pi / 2, and the
    value just below -pi, whose shifted remainder rounds onto +pi, stays in [-pi, pi)."""
    from formation_marl.core.angles import wrap_angles

    for value in (1.5 * np.pi, np.float64(1.5 * np.pi), np.array(1.5 * np.pi)):
        assert np.isclose(float(wrap_angles(value)), -0.5 * np.pi, rtol=0.0, atol=1e-12)
    below = float(np.nextafter(-np.pi, -4.0))
    for value in (below, np.float64(below), np.array([below, 0.25])):
        w = np.atleast_1d(wrap_angles(value))
        assert np.all(w >= -np.pi) and np.all(w < np.pi)
        assert np.isclose(w[0], -np.pi, rtol=0.0, atol=1e-12)
