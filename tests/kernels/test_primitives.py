"""Nearest points on primitives and their summed fields with gradients (usdarm.kernels.primitives)."""

import numpy as np
import pytest
from trimesh.triangles import closest_point

from usdarm.kernels.fields import FIELD_FUNCTIONS, field_function
from usdarm.kernels.muscles import ChainShape, EllipsoidShape, TriangleMeshShape
from usdarm.kernels.primitives import (
    field_of_packed,
    nearest_segment,
    nearest_triangle,
    pack_ellipsoid,
    pack_segments,
    pack_triangles,
    segment_nearest,
    triangle_nearest,
    triangle_nearest_paired,
)

NAMES = sorted(FIELD_FUNCTIONS)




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


# ------------------------------------------------------------------------------- packed sets


def _packed(shape):
    if isinstance(shape, ChainShape):
        return pack_segments(shape.points[:-1], shape.points[1:], shape.support)
    if isinstance(shape, TriangleMeshShape):
        return pack_triangles(*shape.corners, shape.support)
    return pack_ellipsoid(shape.center, shape.frame, shape.axes, shape.level)


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("kind", ["ellipsoid", "chain", "sheet"])
def test_packed_field_equals_the_shape_field(name, kind):
    """The compiled per-point field of a packed set (projection, fold relax, lattice) is the
    shape's array field: same values and gradients to rounding, zero where that is zero."""
    shape = shapes_of_each_kind(name)[kind]
    box = shape.bounds()
    x = np.random.default_rng(8).uniform(box[0] - 0.2, box[1] + 0.2, size=(3000, 3))
    f, grad = shape.field_and_gradient(x)
    packed_f, packed_grad = field_of_packed(_packed(shape), x, field_function(name))
    assert (f > 0).sum() > 500 and (f == 0).sum() > 100
    np.testing.assert_allclose(packed_f, f, rtol=0, atol=1e-13)
    np.testing.assert_allclose(packed_grad, grad, rtol=0, atol=1e-12 * np.abs(grad).max())
    assert np.all(packed_f[f == 0.0] == 0.0)
    np.testing.assert_array_equal(field_of_packed(_packed(shape), x, field_function(name), gradient=False), packed_f)


@pytest.mark.parametrize("name", NAMES)
def test_isolated_segment_and_triangle_fields_are_c_of_the_distance(name):
    """One primitive of support R: f(x) = C(d / R) with d its distance to x, and grad f points
    along x - nearest with slope C'(d / R) / R (the analytic value, not a finite difference)."""
    function = field_function(name)
    support = 0.8
    rng = np.random.default_rng(9)
    x = rng.uniform(-1.0, 3.0, size=(500, 3))
    p0, p1 = np.array([[0.0, 0.0, 0.0]]), np.array([[2.0, 0.5, 0.0]])
    t, near = segment_nearest(x, p0, p1)
    a, b, c = np.array([[0.0, 0.0, 0.0]]), np.array([[2.0, 0.0, 0.0]]), np.array([[0.0, 2.0, 0.5]])
    _, near_triangle = triangle_nearest(x, a, b, c)
    for packed, nearest in ((pack_segments(p0, p1, [support]), near[:, 0]),
                            (pack_triangles(a, b, c, [support]), near_triangle[:, 0])):
        offset = x - nearest
        d = np.linalg.norm(offset, axis=1)
        f, grad = field_of_packed(packed, x, function)
        value, slope = function.value_and_derivative(d / support)
        inside = d < support
        assert inside.sum() > 50 and (~inside).sum() > 50
        np.testing.assert_allclose(f, np.where(inside, value, 0.0), atol=1e-12)
        expected = (slope / support / np.where(d > 0, d, 1.0))[:, None] * offset
        np.testing.assert_allclose(grad, np.where(inside[:, None], expected, 0.0), atol=1e-10)
