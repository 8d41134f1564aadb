"""Rotation helpers (usdarm.kernels.rotations), row-vector convention v' = v @ R."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from usdarm.kernels.rotations import any_perpendicular, minimal_rotation, nearest_rotation, normalized, rotate_minimal


def _rotations(n, seed):
    return Rotation.random(n, random_state=seed).as_matrix()


def test_nearest_rotation_is_orthonormal_with_determinant_one():
    rng = np.random.default_rng(1)
    m = rng.normal(size=(200, 3, 3))  # general matrices, half of them reflections
    r = nearest_rotation(m)
    np.testing.assert_allclose(r @ np.swapaxes(r, -1, -2), np.broadcast_to(np.eye(3), r.shape), atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(r), 1.0, atol=1e-12)
    assert (np.linalg.det(m) < 0).sum() > 50


def test_nearest_rotation_recovers_a_perturbed_rotation_and_beats_other_rotations():
    """Small noise on a rotation R0: the result is near R0 and nearer (Frobenius) to the
    matrix than R0 itself and than rotations near the result."""
    rng = np.random.default_rng(2)
    r0 = _rotations(50, 3)
    m = r0 + 0.01 * rng.normal(size=r0.shape)
    r = nearest_rotation(m)
    np.testing.assert_allclose(r, r0, atol=0.05)
    distance = np.linalg.norm(m - r, axis=(1, 2))
    assert np.all(distance <= np.linalg.norm(m - r0, axis=(1, 2)) + 1e-15)
    for seed in range(5):
        nudge = Rotation.from_rotvec(0.01 * rng.normal(size=(50, 3))).as_matrix()
        assert np.all(distance <= np.linalg.norm(m - r @ nudge, axis=(1, 2)) + 1e-15)
    # a rotation times a symmetric positive factor (polar decomposition M = R P) gives R back
    factor = np.array([[1.5, 0.2, 0.0], [0.2, 0.7, 0.1], [0.0, 0.1, 1.1]])
    np.testing.assert_allclose(nearest_rotation(r0 @ factor), r0, atol=1e-12)


def test_minimal_rotation_takes_a_to_b_and_fixes_their_normal():
    rng = np.random.default_rng(4)
    a = normalized(rng.normal(size=(300, 3)))
    b = normalized(rng.normal(size=(300, 3)))
    b[:3] = -a[:3]  # opposite vectors: a half turn
    b[3:6] = a[3:6]  # equal vectors: the identity
    r = minimal_rotation(a, b)
    np.testing.assert_allclose(np.einsum("ni,nij->nj", a, r), b, atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(r), 1.0, atol=1e-12)
    np.testing.assert_allclose(r[3:6], np.broadcast_to(np.eye(3), (3, 3, 3)), atol=1e-15)
    axis = np.cross(a[6:], b[6:])
    np.testing.assert_allclose(np.einsum("ni,nij->nj", axis, r[6:]), axis, atol=1e-12)
    np.testing.assert_allclose(rotate_minimal(a, a, b), b, atol=1e-12)


@pytest.mark.parametrize("seed", [5, 6])
def test_any_perpendicular_and_normalized(seed):
    d = normalized(np.random.default_rng(seed).normal(size=(100, 3)))
    d[0] = [0.0, 0.0, 1.0]
    p = any_perpendicular(d)
    np.testing.assert_allclose(np.einsum("ij,ij->i", p, d), 0.0, atol=1e-15)
    np.testing.assert_allclose(np.linalg.norm(p, axis=1), 1.0, atol=1e-15)
    assert np.array_equal(normalized(np.zeros((2, 3))), np.zeros((2, 3)))
