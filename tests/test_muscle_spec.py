"""usdarm.muscle_spec: one description of a muscle, and the kernel shape it stands for."""

import numpy as np
import pytest

from usdarm.kernels import muscles as kmuscles
from usdarm.muscle_spec import DEFAULT_B_DIRECTION, MuscleSpec, control_fractions, shape_of


def _spec(kind, **fields):
    return MuscleSpec(kind, skeleton="/Skel", origin_joint="A", origin_point=(0, 0, 0), insertion_joint="A/B",
                      insertion_point=(0, -10, 0), **fields)


def test_values_take_the_stored_dtypes_and_shapes():
    spec = _spec("triangle", points=[0, 0, 0, 1, 0, 0, 0, 1, 0], triangles=[0, 1, 2], radii=[0.5])
    assert spec.points.shape == (3, 3) and spec.points.dtype == np.float64
    assert spec.triangles.shape == (1, 3) and spec.triangles.dtype == np.int64
    assert spec.radii.shape == (1,) and spec.origin_point.dtype == np.float64
    assert spec.axes is None and spec.b_direction is None  # fields of another kind stay unset
    assert _spec("point", axes=(5, 1, 1)).b_direction.tolist() == list(DEFAULT_B_DIRECTION)
    with pytest.raises(ValueError):
        _spec("segment", points=[0, 0, 0, 1], radii=[1])  # not whole 3-D points


def test_an_ellipsoids_frame_is_orthonormal_along_origin_to_insertion():
    spec = _spec("point", axes=(5, 2, 1), b_direction=(1, 1, 0), center_fraction=0.25)
    shape = shape_of(spec)
    assert isinstance(shape, kmuscles.EllipsoidShape)
    np.testing.assert_allclose(shape.frame @ shape.frame.T, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(shape.frame[0], [0, -1, 0], atol=1e-12)
    np.testing.assert_allclose(shape.frame[1], [1, 0, 0], atol=1e-12)  # b_direction made perpendicular
    np.testing.assert_allclose(np.linalg.det(shape.frame), 1.0, atol=1e-12)
    np.testing.assert_allclose(shape.center, [0, -2.5, 0], atol=1e-12)
    assert control_fractions(spec, shape) is None


def test_chain_and_sheet_shapes_keep_their_control_points_and_run_from_origin_to_insertion():
    chain = _spec("segment", points=[(0, 0, 0), (0, -4, 0), (0, -10, 0)], radii=[1, 0.5], threshold=0.4)
    shape = shape_of(chain)
    assert isinstance(shape, kmuscles.ChainShape) and shape.threshold == 0.4
    np.testing.assert_array_equal(shape.points, chain.points)
    np.testing.assert_allclose(control_fractions(chain, shape), [0.0, 0.4, 1.0], atol=1e-12)
    sheet = _spec("triangle", points=[(-1, 0, 0), (1, 0, 0), (0, -10, 0)], triangles=[(0, 1, 2)], radii=[0.5])
    t = control_fractions(sheet, shape_of(sheet))
    assert t[0] == pytest.approx(0.0, abs=1e-12) and t[2] == pytest.approx(1.0, abs=1e-12)
