"""Field functions C(s): shape, derivatives, level distances (usdarm.kernels.fields)."""

import numpy as np
import pytest

from usdarm.kernels.fields import FIELD_FUNCTIONS, field_function, level_distance

NAMES = sorted(FIELD_FUNCTIONS)


# ------------------------------------------------------------------------------- functions


@pytest.mark.parametrize("name", NAMES)
def test_field_function_shape(name):
    c = FIELD_FUNCTIONS[name]
    s = np.linspace(0.0, 1.0, 2001)
    values = c.value(s)
    assert values[0] == 1.0
    assert values[-1] == 0.0
    assert np.all(np.diff(values) < 0.0)  # strictly decreasing on [0, 1]
    beyond = np.r_[1.0, 1.0 + 1e-12, np.linspace(1.0, 50.0, 500)]
    assert np.all(c.value(beyond) == 0.0)
    assert np.all(c.derivative(beyond) == 0.0)
    # C^1: slope 0 at both ends
    assert c.derivative(np.array([0.0]))[0] == 0.0
    assert abs(c.derivative(np.array([1.0 - 1e-9]))[0]) < 1e-6


def test_wyvill_is_the_design_polynomial():
    s = np.linspace(0.0, 0.999, 100)
    expected = 1 - 4 / 9 * s**6 + 17 / 9 * s**4 - 22 / 9 * s**2
    np.testing.assert_allclose(FIELD_FUNCTIONS["wyvill"].value(s), expected, atol=1e-15)
    assert FIELD_FUNCTIONS["wyvill"].value(np.array([0.5]))[0] == pytest.approx(0.5, abs=1e-15)


def test_nishimura_pieces():
    c = FIELD_FUNCTIONS["nishimura"]
    s = np.array([0.1, 1 / 3, 0.6])
    np.testing.assert_allclose(c.value(s), [1 - 3 * 0.01, 2 / 3, 1.5 * 0.4**2], rtol=1e-14)


@pytest.mark.parametrize("name", NAMES)
def test_derivative_matches_finite_differences(name):
    c = FIELD_FUNCTIONS[name]
    s = np.linspace(0.01, 1.2, 300)
    h = 1e-6
    fd = (c.value(s + h) - c.value(s - h)) / (2 * h)
    np.testing.assert_allclose(c.derivative(s), fd, atol=1e-7)
    u = s * s
    g, dg = c.of_squared(u)
    fd_u = (c.of_squared(u + h)[0] - c.of_squared(u - h)[0]) / (2 * h)
    np.testing.assert_allclose(dg, fd_u, atol=1e-6)
    np.testing.assert_allclose(c.value_and_derivative(s)[1], c.derivative(s), rtol=0, atol=0)


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("threshold", [0.05, 0.3, 0.5, 2 / 3, 0.8, 0.99])
def test_level_distance_inverts_the_function(name, threshold):
    s_t = level_distance(name, threshold)
    assert 0.0 < s_t < 1.0
    assert FIELD_FUNCTIONS[name].value(np.array([s_t]))[0] == pytest.approx(threshold, abs=1e-13)


def test_level_distance_known_value_and_errors():
    assert level_distance("wyvill", 0.5) == pytest.approx(0.5, abs=1e-15)
    with pytest.raises(ValueError, match="threshold"):
        level_distance("wyvill", 1.0)
    with pytest.raises(ValueError, match="wyvill"):
        field_function("gauss")


def test_smooth_step_is_a_clamped_c1_ramp():
    from usdarm.kernels.fields import smooth_step

    x = np.linspace(-0.5, 1.5, 401)
    y = smooth_step(x)
    assert np.all(y[x <= 0] == 0.0) and np.all(y[x >= 1] == 1.0)
    assert np.all(np.diff(y) >= 0.0)
    assert smooth_step(np.array([0.5]))[0] == 0.5
    h = 1e-6  # zero slope at both ends: no kink where a blend starts or stops
    assert abs(smooth_step(np.array([h]))[0]) / h < 1e-5 and abs(1.0 - smooth_step(np.array([1 - h]))[0]) / h < 1e-5
