"""Field functions, nearest points on primitives and summed fields with their gradients."""

import numpy as np
import pytest
from trimesh.triangles import closest_point

from usdarm.kernels.fields import FIELD_FUNCTIONS, field_function, level_distance
from usdarm.kernels.muscles import ChainShape, EllipsoidShape, TriangleMeshShape
from usdarm.kernels.primitives import (
    nearest_segment,
    nearest_triangle,
    segment_nearest,
    triangle_nearest,
    triangle_nearest_paired,
)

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


# ------------------------------------------------------------------------------- nearest points


def test_segment_nearest_against_dense_sampling():
    rng = np.random.default_rng(1)
    x = rng.normal(size=(60, 3)) * 2
    p0, p1 = rng.normal(size=(2, 7, 3))
    p1[3] = p0[3]  # zero-length segment
    t, nearest = segment_nearest(x, p0, p1)
    ts = np.linspace(0.0, 1.0, 4001)
    samples = p0[:, None] + ts[None, :, None] * (p1 - p0)[:, None]  # (m, s, 3)
    brute = np.linalg.norm(x[:, None, None] - samples[None], axis=-1).min(axis=-1)
    dist = np.linalg.norm(x[:, None] - nearest, axis=-1)
    assert np.all(dist <= brute + 1e-12)
    assert np.all(brute - dist < 1e-3)  # sampling step 2.5e-4 of a length ~ 2
    assert np.all((t >= 0) & (t <= 1))
    index, t_best, d2 = nearest_segment(x, p0, p1)
    np.testing.assert_array_equal(index, np.argmin(dist, axis=1))
    np.testing.assert_allclose(d2, dist.min(axis=1) ** 2, rtol=1e-10, atol=1e-13)


def _random_triangles(rng, k):
    a, b, c = rng.normal(size=(3, k, 3))
    c[0] = a[0]  # two corners coincide: a segment
    b[1], c[1] = 2 * a[1], 3 * a[1]  # collinear corners
    b[2] = c[2] = a[2]  # a point
    c[3] = b[3] + 1e-9 * rng.normal(size=3)  # a sliver
    return a, b, c


def test_triangle_nearest_against_trimesh():
    rng = np.random.default_rng(2)
    x = rng.normal(size=(200, 3)) * 2
    a, b, c = _random_triangles(rng, 30)
    bary, nearest = triangle_nearest(x, a, b, c)
    for k in range(len(a)):
        expected = closest_point(np.repeat(np.stack([a, b, c], 1)[k : k + 1], len(x), 0), x)
        np.testing.assert_allclose(
            np.linalg.norm(nearest[:, k] - x, axis=1),
            np.linalg.norm(expected - x, axis=1),
            atol=1e-12,
        )
    assert np.all(bary >= -1e-12)
    np.testing.assert_allclose(bary.sum(axis=-1), 1.0, atol=1e-12)
    np.testing.assert_allclose(
        np.einsum("nkj,kjd->nkd", bary, np.stack([a, b, c], 1)), nearest, atol=1e-12
    )
    index, bary_best, d2 = nearest_triangle(x, a, b, c)
    dist = np.linalg.norm(nearest - x[:, None], axis=-1)
    np.testing.assert_allclose(d2, dist.min(axis=1) ** 2, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(bary_best, bary[np.arange(len(x)), index], atol=1e-12)
    paired_bary, paired = triangle_nearest_paired(x, a[index], b[index], c[index])
    np.testing.assert_allclose(paired, nearest[np.arange(len(x)), index], atol=1e-12)


def test_nearest_precision_far_from_origin():
    # a muscle a metre from the stage origin in centimetres: distances keep their precision
    a = np.array([[1000.0, 1000.0, 1000.0]])
    b, c = a + [1.0, 0.0, 0.0], a + [0.0, 1.0, 0.0]
    x = a + [0.25, 0.25, 1e-4]
    _, nearest = triangle_nearest(x, a, b, c)
    assert np.linalg.norm(nearest[0, 0] - (a[0] + [0.25, 0.25, 0.0])) < 1e-10
    _, _, d2 = nearest_triangle(x, a, b, c)
    assert np.sqrt(d2[0]) == pytest.approx(1e-4, rel=1e-5)


# ------------------------------------------------------------------------------- summed fields


def _rotation(seed):
    q, _ = np.linalg.qr(np.random.default_rng(seed).normal(size=(3, 3)))
    return q if np.linalg.det(q) > 0 else -q


def shapes_of_each_kind(name):
    """One shape per kind, with varied sizes, for field and gradient checks."""
    ellipsoid = EllipsoidShape([0.2, -0.1, 0.3], _rotation(3), [1.5, 0.7, 0.5], field_function=name)
    chain = ChainShape(
        [[0, 0, 0], [1.0, 0.2, 0.0], [2.0, 0.0, 0.3], [2.5, -0.5, 0.3]], [0.3, 0.4, 0.25],
        field_function=name,
    )
    sheet = TriangleMeshShape(
        [[0, 0, 0], [1, 0, 0.1], [0, 1, 0], [1, 1, 0.3], [2, 0.5, 0]],
        [[0, 1, 3], [0, 3, 2], [1, 4, 3]], [0.3, 0.35, 0.25], field_function=name,
    )
    return {"ellipsoid": ellipsoid, "chain": chain, "sheet": sheet}


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("kind", ["ellipsoid", "chain", "sheet"])
def test_gradient_matches_central_differences(name, kind):
    shape = shapes_of_each_kind(name)[kind]
    rng = np.random.default_rng(4)
    box = shape.bounds()
    x = rng.uniform(box[0], box[1], size=(400, 3))
    f, grad = shape.field_and_gradient(x)
    assert (f > 0).sum() > 100  # most samples inside the support, so the check has teeth
    h = 1e-6
    fd = np.stack(
        [(shape.field(x + h * e) - shape.field(x - h * e)) / (2 * h) for e in np.eye(3)], axis=1
    )
    scale = np.abs(grad).max()
    np.testing.assert_allclose(grad, fd, atol=2e-6 * scale)
    np.testing.assert_array_equal(shape.field(x), f)


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("kind", ["ellipsoid", "chain", "sheet"])
def test_field_is_exactly_zero_beyond_support(name, kind):
    shape = shapes_of_each_kind(name)[kind]
    rng = np.random.default_rng(5)
    box = shape.bounds()
    lo, hi = box[0] - 1.0, box[1] + 1.0
    x = rng.uniform(lo, hi, size=(4000, 3))
    if kind == "ellipsoid":
        q = ((x - shape.center) @ shape.frame.T) / shape.support
        outside = np.linalg.norm(q, axis=1) >= 1.0
    elif kind == "chain":
        _, near = segment_nearest(x, shape.points[:-1], shape.points[1:])
        outside = np.all(np.linalg.norm(x[:, None] - near, axis=-1) >= shape.support, axis=1)
    else:
        _, near = triangle_nearest(x, *shape.corners)
        outside = np.all(np.linalg.norm(x[:, None] - near, axis=-1) >= shape.support, axis=1)
    assert outside.sum() > 1000
    f, grad = shape.field_and_gradient(x[outside])
    assert np.all(f == 0.0) and np.all(grad == 0.0)
    # and the support is tight: inside it the field is positive
    assert np.all(shape.field(x[~outside]) > 0.0)
    # bounds() holds the support
    inside = shape.field(x) > 0
    assert np.all((x[inside] >= box[0]) & (x[inside] <= box[1]))


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("threshold", [0.3, 0.5])
def test_isolated_primitives_have_their_authored_size(name, threshold):
    """Authored sizes are iso-surface sizes (CONTRACTS.md): f = T at distance r exactly."""
    ellipsoid = EllipsoidShape(
        [1, 2, 3], _rotation(6), [2.0, 1.0, 0.5], field_function=name, threshold=threshold
    )
    directions = np.random.default_rng(7).normal(size=(50, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    on_surface = ellipsoid.center + (directions * ellipsoid.axes) @ ellipsoid.frame
    np.testing.assert_allclose(ellipsoid.field(on_surface), threshold, atol=1e-12)

    segment = ChainShape([[0, 0, 0], [3, 0, 0]], [0.4], field_function=name, threshold=threshold)
    around = np.array([[1.0, 0.4, 0.0], [2.0, 0.0, -0.4], [-0.4, 0.0, 0.0], [3.0, 0.0, 0.4]])
    np.testing.assert_allclose(segment.field(around), threshold, atol=1e-12)

    triangle = TriangleMeshShape(
        [[0, 0, 0], [4, 0, 0], [0, 4, 0]], [[0, 1, 2]], [0.3], field_function=name,
        threshold=threshold,
    )
    around = np.array([[1.0, 1.0, 0.3], [1.0, 1.0, -0.3], [2.0, -0.3, 0.0], [-0.3, 0.0, 0.0]])
    np.testing.assert_allclose(triangle.field(around), threshold, atol=1e-12)


def test_fields_sum_over_primitives():
    chain = ChainShape([[0, 0, 0], [1, 0, 0], [2, 0, 0]], [0.5, 0.5])
    x = np.array([[1.0, 0.3, 0.0]])
    one = ChainShape([[0, 0, 0], [1, 0, 0]], [0.5]).field(x)
    two = ChainShape([[1, 0, 0], [2, 0, 0]], [0.5]).field(x)
    np.testing.assert_allclose(chain.field(x), one + two, rtol=1e-14)
