"""Small rotation helpers of the kernels (row-vector convention, v' = v @ R, as USD)."""

from __future__ import annotations

import numpy as np

from .tolerances import ANTIPARALLEL_EPS

__all__ = [
    "any_perpendicular",
    "minimal_rotation",
    "nearest_rotation",
    "normalized",
    "rotate_minimal",
]


def minimal_rotation(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3), row-vector convention (v' = v @ R), taking unit a to unit b.

    The rotation about a x b by the angle between them (the minimal, rotation-minimizing one).
    For opposite vectors, a half turn about an axis perpendicular to a, chosen deterministically.
    a, b : (..., 3) unit vectors.
    """
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    w = np.cross(a, b)
    c = np.einsum("...i,...i->...", a, b)
    # column-vector form R = I + [w]x + [w]x^2 / (1 + c); transposed for rows at the end
    wx = np.zeros(a.shape[:-1] + (3, 3))
    wx[..., 0, 1], wx[..., 0, 2] = -w[..., 2], w[..., 1]
    wx[..., 1, 0], wx[..., 1, 2] = w[..., 2], -w[..., 0]
    wx[..., 2, 0], wx[..., 2, 1] = -w[..., 1], w[..., 0]
    opposite = c < -1.0 + ANTIPARALLEL_EPS
    scale = 1.0 / np.where(opposite, 1.0, 1.0 + c)
    r = np.eye(3) + wx + (wx @ wx) * scale[..., None, None]
    if np.any(opposite):
        # half turn about a unit axis k perpendicular to a: R = 2 k k^T - I
        k = any_perpendicular(a[opposite])
        r[opposite] = 2.0 * k[:, :, None] * k[:, None, :] - np.eye(3)
    return np.swapaxes(r, -1, -2)


def rotate_minimal(v: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """v (..., 3) rotated by minimal_rotation(a, b) (broadcast over the leading axes)."""
    return np.einsum("...i,...ij->...j", v, minimal_rotation(a, b))


def any_perpendicular(d: np.ndarray) -> np.ndarray:
    """A unit vector perpendicular to each unit d (m, 3), from the world axis least along d."""
    d = np.asarray(d, dtype=np.float64).reshape(-1, 3)
    axis = np.eye(3)[np.argmin(np.abs(d), axis=1)]
    p = axis - np.einsum("ij,ij->i", axis, d)[:, None] * d
    return p / np.linalg.norm(p, axis=1, keepdims=True)


def normalized(v: np.ndarray) -> np.ndarray:
    """v (..., 3) divided by its length; zero vectors stay zero."""
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.where(n > 0.0, n, 1.0)


def nearest_rotation(m: np.ndarray) -> np.ndarray:
    """Nearest rotations (..., 3, 3) to 3x3 matrices m (polar decomposition): scale and shear
    removed, reflections turned into rotations."""
    u, _, vt = np.linalg.svd(np.asarray(m, dtype=np.float64))
    flip = np.linalg.det(u @ vt) < 0.0
    u[..., :, -1] *= np.where(flip, -1.0, 1.0)[..., None]
    return u @ vt


def axis_rotation(axis: int, degrees: float) -> np.ndarray:
    """(3, 3) row-vector matrix of a right-handed rotation about local axis 0/1/2 (x/y/z)."""
    c, s = np.cos(np.radians(degrees)), np.sin(np.radians(degrees))
    i, k = [(1, 2), (2, 0), (0, 1)][axis]
    m = np.eye(3)
    # row-vector form: e_i -> c e_i + s e_k, e_k -> -s e_i + c e_k
    m[i, i], m[i, k], m[k, i], m[k, k] = c, s, -s, c
    return m


def quat_to_matrix(q) -> np.ndarray:
    """Quaternion(s) (..., 4) as (w, x, y, z) -> (..., 3, 3) row-vector rotation matrices (as Gf)."""
    q = np.asarray(q, dtype=np.float64)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = np.moveaxis(q, -1, 0)
    col = np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
            np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
            np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
        ],
        -2,
    )  # column-vector matrix v' = R v
    return np.swapaxes(col, -1, -2)


def matrix_to_quat(m) -> np.ndarray:
    """(..., 3, 3) row-vector rotation matrices -> (..., 4) unit quaternions (w, x, y, z), w >= 0."""
    m = np.asarray(m, dtype=np.float64)
    r = np.swapaxes(m, -1, -2)  # column-vector form
    flat = r.reshape(-1, 3, 3)
    out = np.empty((flat.shape[0], 4))
    for n, a in enumerate(flat):
        tr = a[0, 0] + a[1, 1] + a[2, 2]
        if tr > 0:
            s = 2.0 * np.sqrt(tr + 1.0)
            q = [0.25 * s, (a[2, 1] - a[1, 2]) / s, (a[0, 2] - a[2, 0]) / s, (a[1, 0] - a[0, 1]) / s]
        elif a[0, 0] > a[1, 1] and a[0, 0] > a[2, 2]:
            s = 2.0 * np.sqrt(1.0 + a[0, 0] - a[1, 1] - a[2, 2])
            q = [(a[2, 1] - a[1, 2]) / s, 0.25 * s, (a[0, 1] + a[1, 0]) / s, (a[0, 2] + a[2, 0]) / s]
        elif a[1, 1] > a[2, 2]:
            s = 2.0 * np.sqrt(1.0 + a[1, 1] - a[0, 0] - a[2, 2])
            q = [(a[0, 2] - a[2, 0]) / s, (a[0, 1] + a[1, 0]) / s, 0.25 * s, (a[1, 2] + a[2, 1]) / s]
        else:
            s = 2.0 * np.sqrt(1.0 + a[2, 2] - a[0, 0] - a[1, 1])
            q = [(a[1, 0] - a[0, 1]) / s, (a[0, 2] + a[2, 0]) / s, (a[1, 2] + a[2, 1]) / s, 0.25 * s]
        q = np.asarray(q)
        out[n] = (q if q[0] >= 0 else -q) / np.linalg.norm(q)
    return out.reshape(m.shape[:-2] + (4,))
