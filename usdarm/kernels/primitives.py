"""Nearest points on the primitives of soft objects, and their summed fields with gradients.

Primitives (Min et al. 2000 §4.1): a point primitive generating an ellipsoid, a chain of linked
segments, a triangle mesh. A primitive with support radius R contributes C(d / R) to the field,
d the distance from the point to the primitive; a muscle's field is the sum over its primitives
(CONTRACTS.md). The support is R = r / s_T for iso-surface radius r (fields.level_distance).

All functions are vectorized over points x (n, 3) and primitives (m of them); points are float64
in stage units. Gradients are analytic (fields.py explains why they are exact also at d = 0).

The pairwise work is compiled (numba, cached on disk): one scalar nearest-point routine per
primitive kind serves every query here, and the summed fields skip a primitive whose bounding
sphere, grown by its support, does not hold the point (its term is exactly 0 there): about 20x
faster than numpy over all (point, triangle) pairs for a 72-triangle sheet.

Packed primitive sets (``pack_segments``, ``pack_triangles``, ``pack_ellipsoid``) carry per
primitive the constants its distance needs (a triangle's unit normal and dual edge basis: a point
farther from its plane than the support is rejected before any edge is looked at), and
``FIELD_AT`` holds one compiled per-point field per kind (segments and triangles share one loop,
_packed_sum_impl); ``specialized`` compiles a kernel written over "the field at a point" once per
kind (the projection of parameterize.py, fold_relax.py, lattice_volume.py): 1.3x (triangles)
faster per point than the kernels above.
"""

from __future__ import annotations

import types

import numba
import numpy as np

from .fields import FieldFunction, field_of_squared
from .tolerances import DEGENERATE_REL

__all__ = [
    "FIELD_AT",
    "PACKED_SHELLS",
    "ellipsoid_field",
    "field_of_packed",
    "flat_triangles",
    "nearest_segment",
    "nearest_triangle",
    "pack_ellipsoid",
    "pack_segments",
    "pack_shells",
    "pack_triangles",
    "segment_nearest",
    "segments_field",
    "shell_heights",
    "shells_at",
    "specialized",
    "triangle_nearest",
    "triangle_nearest_paired",
    "triangles_field",
]


def _points(x) -> np.ndarray:
    return np.ascontiguousarray(np.asarray(x, dtype=np.float64).reshape(-1, 3))


# --------------------------------------------------------------------------------------------
# ellipsoid (point primitive)


def ellipsoid_field(
    x: np.ndarray,
    center: np.ndarray,
    frame: np.ndarray,
    axes: np.ndarray,
    function: FieldFunction,
    level: float,
    *,
    gradient: bool = True,
):
    """Field of a point primitive whose iso-surface f = T is the ellipsoid (center, frame, axes).

    The anisotropic normalized distance is d(x) = |((x - center) @ frame.T) / axes|, so d = 1 on
    the ellipsoid; the field is C(level * d), level = s_T, exactly 0 where d >= 1 / s_T.

    Parameters
    ----------
    x : (n, 3) points.   center : (3,).   frame : (3, 3), rows the unit a-, b-, c-directions.
    axes : (3,) semi-axes (a, b, c) > 0, stage units.   function : the field function.
    level : s_T.

    Returns
    -------
    f : (n,) and, if ``gradient``, grad : (n, 3) (units 1 / stage unit).
    """
    x = np.asarray(x, dtype=np.float64)
    q = (x - center) @ frame.T
    scaled = q / axes
    k = level * level
    u = k * np.einsum("ij,ij->i", scaled, scaled)
    g, dg = function.of_squared(u)
    if not gradient:
        return g
    grad = (2.0 * k * dg)[:, None] * ((q / (axes * axes)) @ frame)
    return g, grad


# --------------------------------------------------------------------------------------------
# segments


@numba.njit(cache=True, nogil=True)
def _segment_closest(x, y, z, p0, d, j):
    """Clamped parameter t and squared distance from (x, y, z) to segment p0[j] + t d[j]."""
    wx, wy, wz = x - p0[j, 0], y - p0[j, 1], z - p0[j, 2]
    dd = d[j, 0] * d[j, 0] + d[j, 1] * d[j, 1] + d[j, 2] * d[j, 2]
    t = 0.0  # a zero-length segment is its end p0
    if dd > 0.0:
        t = min(1.0, max(0.0, (wx * d[j, 0] + wy * d[j, 1] + wz * d[j, 2]) / dd))
    rx, ry, rz = wx - t * d[j, 0], wy - t * d[j, 1], wz - t * d[j, 2]
    return t, rx * rx + ry * ry + rz * rz


@numba.njit(cache=True, nogil=True)
def _segment_pairs(x, p0, d, t_out):
    for i in range(x.shape[0]):
        for j in range(p0.shape[0]):
            t_out[i, j], _ = _segment_closest(x[i, 0], x[i, 1], x[i, 2], p0, d, j)


@numba.njit(cache=True, nogil=True)
def _segment_best(x, p0, d, index, t_out, d2_out):
    for i in range(x.shape[0]):
        best = np.inf
        for j in range(p0.shape[0]):
            t, d2 = _segment_closest(x[i, 0], x[i, 1], x[i, 2], p0, d, j)
            if d2 < best:
                best = d2
                index[i], t_out[i], d2_out[i] = j, t, d2


def _bounding_spheres(corners: np.ndarray, support: np.ndarray):
    """Centres (m, 3) and squared radii (m,) of spheres about primitives with corners (m, c, 3),
    grown by their supports (m,): outside its sphere a primitive's term is exactly 0."""
    centers = corners.mean(axis=1)
    far = np.linalg.norm(corners - centers[:, None], axis=-1).max(axis=1)
    return np.ascontiguousarray(centers), (far + support) ** 2


@numba.njit(cache=True, nogil=True)
def _segments_field_at(xi, yi, zi, p0, d, support, centers, reach2, code, want_gradient):
    """(f, df/dx, df/dy, df/dz) of the summed segment field at one point (culled by spheres)."""
    fi = gx = gy = gz = 0.0
    for j in range(p0.shape[0]):
        if (
            (xi - centers[j, 0]) ** 2 + (yi - centers[j, 1]) ** 2 + (zi - centers[j, 2]) ** 2
            >= reach2[j]
        ):
            continue
        t, d2 = _segment_closest(xi, yi, zi, p0, d, j)
        inv_r2 = 1.0 / (support[j] * support[j])
        g, dg = field_of_squared(code, d2 * inv_r2)
        fi += g
        if want_gradient and dg != 0.0:
            # grad C(|x - p|^2 / R^2) = G' * 2 (x - p) / R^2, p the nearest point
            c = 2.0 * dg * inv_r2
            gx += c * (xi - p0[j, 0] - t * d[j, 0])
            gy += c * (yi - p0[j, 1] - t * d[j, 1])
            gz += c * (zi - p0[j, 2] - t * d[j, 2])
    return fi, gx, gy, gz


@numba.njit(cache=True, nogil=True)
def _segments_field_kernel(x, p0, d, support, centers, reach2, code, f, grad, want_gradient):
    for i in range(x.shape[0]):
        fi, gx, gy, gz = _segments_field_at(
            x[i, 0], x[i, 1], x[i, 2], p0, d, support, centers, reach2, code, want_gradient
        )
        f[i] = fi
        if want_gradient:
            grad[i, 0], grad[i, 1], grad[i, 2] = gx, gy, gz


def _segments(p0, p1):
    p0 = _points(p0)
    return p0, np.ascontiguousarray(_points(p1) - p0)


def segment_nearest(x: np.ndarray, p0: np.ndarray, p1: np.ndarray):
    """Nearest point on each segment [p0_j, p1_j] to each point x_i.

    Parameters: x (n, 3); p0, p1 (m, 3).
    Returns: t (n, m) in [0, 1] and nearest (n, m, 3) = p0 + t (p1 - p0). Zero-length segments
    give t = 0.
    """
    x = _points(x)
    p0, d = _segments(p0, p1)
    t = np.empty((len(x), len(p0)))
    _segment_pairs(x, p0, d, t)
    return t, p0[None, :, :] + t[:, :, None] * d[None, :, :]


def nearest_segment(x: np.ndarray, p0: np.ndarray, p1: np.ndarray):
    """The nearest of the segments to each point (first one on ties).

    Returns: index (n,) int64, t (n,) clamped parameter on it, squared distance (n,).
    """
    x = _points(x)
    p0, d = _segments(p0, p1)
    index = np.zeros(len(x), dtype=np.int64)
    t = np.zeros(len(x))
    d2 = np.zeros(len(x))
    _segment_best(x, p0, d, index, t, d2)
    return index, t, d2


def segments_field(
    x: np.ndarray,
    p0: np.ndarray,
    p1: np.ndarray,
    support: np.ndarray,
    function: FieldFunction,
    *,
    gradient: bool = True,
):
    """Summed field sum_j C(dist(x, [p0_j, p1_j]) / R_j) and its gradient.

    Parameters: x (n, 3); p0, p1 (m, 3); support (m,) radii R_j > 0 (stage units).
    Returns: f (n,) and, if ``gradient``, grad (n, 3).
    """
    x = _points(x)
    p0, d = _segments(p0, p1)
    f = np.empty(len(x))
    grad = np.empty((len(x), 3) if gradient else (0, 3))
    support = np.ascontiguousarray(support, dtype=np.float64)
    centers, reach2 = _bounding_spheres(np.stack([p0, p0 + d], axis=1), support)
    _segments_field_kernel(x, p0, d, support, centers, reach2, function.code, f, grad, gradient)
    return (f, grad) if gradient else f


# --------------------------------------------------------------------------------------------
# triangles


def flat_triangles(e0: np.ndarray, e1: np.ndarray) -> np.ndarray:
    """(k,) True for real triangles with edges e0 = b - a, e1 = c - a (k, 3); False for slivers,
    segments and points: (2 area)^2 <= DEGENERATE_REL * (longest edge)^4."""
    d00 = np.einsum("ij,ij->i", e0, e0)
    d01 = np.einsum("ij,ij->i", e0, e1)
    d11 = np.einsum("ij,ij->i", e1, e1)
    longest2 = np.maximum(np.maximum(d00, d11), d00 + d11 - 2.0 * d01)
    return d00 * d11 - d01 * d01 > DEGENERATE_REL * longest2 * longest2


class _Triangles:
    """Corner a, edges e0 = b - a, e1 = c - a (k, 3) and flatness (k,) of triangles."""

    def __init__(self, a, b, c):
        self.a = _points(a)
        self.e0 = np.ascontiguousarray(_points(b) - self.a)
        self.e1 = np.ascontiguousarray(_points(c) - self.a)
        self.flat = flat_triangles(self.e0, self.e1)

    def __len__(self):
        return len(self.a)


@numba.njit(cache=True, nogil=True)
def _triangle_closest(x, y, z, a, e0, e1, flat, k):
    """Barycentric (v, w) of the nearest point a + v e0 + w e1 of triangle k to (x, y, z), and
    the squared distance. The plane projection where it lies inside a non-degenerate
    triangle, else the nearest of the three edges' nearest points (so degenerate triangles,
    segments or points, are their edges)."""
    wx, wy, wz = x - a[k, 0], y - a[k, 1], z - a[k, 2]
    ux, uy, uz = e0[k, 0], e0[k, 1], e0[k, 2]
    vx, vy, vz = e1[k, 0], e1[k, 1], e1[k, 2]
    d00 = ux * ux + uy * uy + uz * uz
    d01 = ux * vx + uy * vy + uz * vz
    d11 = vx * vx + vy * vy + vz * vz
    d20 = wx * ux + wy * uy + wz * uz
    d21 = wx * vx + wy * vy + wz * vz
    if flat[k]:
        denom = d00 * d11 - d01 * d01
        v = (d11 * d20 - d01 * d21) / denom
        w = (d00 * d21 - d01 * d20) / denom
        if v >= 0.0 and w >= 0.0 and v + w <= 1.0:
            rx = wx - v * ux - w * vx
            ry = wy - v * uy - w * vy
            rz = wz - v * uz - w * vz
            return v, w, rx * rx + ry * ry + rz * rz
    best = np.inf
    bv = bw = 0.0
    for edge in range(3):
        if edge == 0:  # a -> b: (v, w) = (t, 0)
            den, num = d00, d20
        elif edge == 1:  # a -> c: (0, t)
            den, num = d11, d21
        else:  # b -> c: (1 - t, t)
            den, num = d00 + d11 - 2.0 * d01, d21 - d20 - d01 + d00
        t = 0.0
        if den > 0.0:
            t = min(1.0, max(0.0, num / den))
        if edge == 0:
            v, w = t, 0.0
        elif edge == 1:
            v, w = 0.0, t
        else:
            v, w = 1.0 - t, t
        rx = wx - v * ux - w * vx
        ry = wy - v * uy - w * vy
        rz = wz - v * uz - w * vz
        d2 = rx * rx + ry * ry + rz * rz
        if d2 < best:
            best, bv, bw = d2, v, w
    return bv, bw, best


@numba.njit(cache=True, nogil=True)
def _triangle_pairs(x, a, e0, e1, flat, v_out, w_out):
    for i in range(x.shape[0]):
        for k in range(a.shape[0]):
            v_out[i, k], w_out[i, k], _ = _triangle_closest(
                x[i, 0], x[i, 1], x[i, 2], a, e0, e1, flat, k
            )


@numba.njit(cache=True, nogil=True)
def _triangle_paired(x, a, e0, e1, flat, v_out, w_out):
    for i in range(x.shape[0]):
        v_out[i], w_out[i], _ = _triangle_closest(x[i, 0], x[i, 1], x[i, 2], a, e0, e1, flat, i)


@numba.njit(cache=True, nogil=True)
def _triangle_best(x, a, e0, e1, flat, index, v_out, w_out, d2_out):
    for i in range(x.shape[0]):
        best = np.inf
        for k in range(a.shape[0]):
            v, w, d2 = _triangle_closest(x[i, 0], x[i, 1], x[i, 2], a, e0, e1, flat, k)
            if d2 < best:
                best = d2
                index[i], v_out[i], w_out[i], d2_out[i] = k, v, w, d2


@numba.njit(cache=True, nogil=True)
def _triangles_field_at(xi, yi, zi, a, e0, e1, flat, support, centers, reach2, code, want_gradient):
    """(f, df/dx, df/dy, df/dz) of the summed triangle field at one point (culled by spheres)."""
    fi = gx = gy = gz = 0.0
    for k in range(a.shape[0]):
        if (
            (xi - centers[k, 0]) ** 2 + (yi - centers[k, 1]) ** 2 + (zi - centers[k, 2]) ** 2
            >= reach2[k]
        ):
            continue
        v, w, d2 = _triangle_closest(xi, yi, zi, a, e0, e1, flat, k)
        inv_r2 = 1.0 / (support[k] * support[k])
        g, dg = field_of_squared(code, d2 * inv_r2)
        fi += g
        if want_gradient and dg != 0.0:
            c = 2.0 * dg * inv_r2
            gx += c * (xi - a[k, 0] - v * e0[k, 0] - w * e1[k, 0])
            gy += c * (yi - a[k, 1] - v * e0[k, 1] - w * e1[k, 1])
            gz += c * (zi - a[k, 2] - v * e0[k, 2] - w * e1[k, 2])
    return fi, gx, gy, gz


@numba.njit(cache=True, nogil=True)
def _triangles_field_kernel(
    x, a, e0, e1, flat, support, centers, reach2, code, f, grad, want_gradient
):
    for i in range(x.shape[0]):
        fi, gx, gy, gz = _triangles_field_at(
            x[i, 0], x[i, 1], x[i, 2], a, e0, e1, flat, support, centers, reach2, code,
            want_gradient,
        )
        f[i] = fi
        if want_gradient:
            grad[i, 0], grad[i, 1], grad[i, 2] = gx, gy, gz


def _barycentric(v, w):
    return np.stack([1.0 - v - w, v, w], axis=-1)


def triangle_nearest(x: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray):
    """Nearest point on each triangle (a_k, b_k, c_k) to each point x_i.

    Parameters: x (n, 3); a, b, c (k, 3) corners.
    Returns: bary (n, k, 3) barycentric weights of (a, b, c), each >= 0 summing to 1, and
    nearest (n, k, 3). Degenerate triangles (collinear or coincident corners, slivers) are
    treated as their edges.
    """
    x = _points(x)
    tri = _Triangles(a, b, c)
    v = np.empty((len(x), len(tri)))
    w = np.empty((len(x), len(tri)))
    _triangle_pairs(x, tri.a, tri.e0, tri.e1, tri.flat, v, w)
    nearest = tri.a[None] + v[..., None] * tri.e0[None] + w[..., None] * tri.e1[None]
    return _barycentric(v, w), nearest


def triangle_nearest_paired(x: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray):
    """Nearest point of triangle i (a_i, b_i, c_i) to point x_i, for paired arrays.

    Parameters: x, a, b, c (n, 3). Returns: bary (n, 3) barycentric weights of (a, b, c) and
    nearest (n, 3). Same rules as triangle_nearest.
    """
    x = _points(x)
    tri = _Triangles(a, b, c)
    v = np.empty(len(x))
    w = np.empty(len(x))
    _triangle_paired(x, tri.a, tri.e0, tri.e1, tri.flat, v, w)
    return _barycentric(v, w), tri.a + v[:, None] * tri.e0 + w[:, None] * tri.e1


def nearest_triangle(x: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray):
    """The nearest of the triangles to each point (first one on ties).

    Returns: index (n,) int64, bary (n, 3) of the (clamped) nearest point, squared distance (n,).
    """
    x = _points(x)
    tri = _Triangles(a, b, c)
    index = np.zeros(len(x), dtype=np.int64)
    v = np.zeros(len(x))
    w = np.zeros(len(x))
    d2 = np.zeros(len(x))
    _triangle_best(x, tri.a, tri.e0, tri.e1, tri.flat, index, v, w, d2)
    return index, _barycentric(v, w), d2


def triangles_field(
    x: np.ndarray,
    a: np.ndarray,
    b: np.ndarray,
    c: np.ndarray,
    support: np.ndarray,
    function: FieldFunction,
    *,
    gradient: bool = True,
):
    """Summed field sum_k C(dist(x, t_k) / R_k) and its gradient.

    Parameters: x (n, 3); a, b, c (k, 3) triangle corners; support (k,) radii R_k > 0.
    Returns: f (n,) and, if ``gradient``, grad (n, 3).
    """
    x = _points(x)
    tri = _Triangles(a, b, c)
    f = np.empty(len(x))
    grad = np.empty((len(x), 3) if gradient else (0, 3))
    support = np.ascontiguousarray(support, dtype=np.float64)
    corners = np.stack([tri.a, tri.a + tri.e0, tri.a + tri.e1], axis=1)
    centers, reach2 = _bounding_spheres(corners, support)
    _triangles_field_kernel(
        x, tri.a, tri.e0, tri.e1, tri.flat, support, centers, reach2, function.code, f, grad,
        gradient,
    )
    return (f, grad) if gradient else f


# --------------------------------------------------------------------------------------------
# packed primitive sets: one compiled entry for the field of any kind (projection, lattices)
#
# A packed set is (kind, geometry (m, K) float64, support (m,), centres (m, 3), reach^2 (m,)):
# per primitive the constants its distance needs, computed once per shape instead of once per
# (point, primitive) pair. Triangles carry their unit normal and the dual basis of their edges,
# so a point whose projection falls inside costs two dot products, and a point farther from the
# plane than the support is rejected before any edge is looked at (the distance to a triangle is
# at least the distance to its plane).

#: Kinds of a packed primitive set (``pack_*``), as the compiled ``field_at`` switches on them.
PACKED_ELLIPSOID, PACKED_SEGMENTS, PACKED_TRIANGLES = 0, 1, 2

# geometry columns: segments p0 (0:3), d (3:6), 1 / |d|^2 (6; 0 for a zero-length segment)
_SEGMENT_COLUMNS = 7
# triangles a (0:3), e0 = b - a (3:6), e1 = c - a (6:9), unit normal (9:12), dual q0 (12:15)
# and q1 (15:18) with v = (x - a).q0, w = (x - a).q1, 1 / |edge|^2 of a->b, a->c, b->c
# (18:21), real (21: 1 for a non-degenerate triangle, 0 for one handled by its edges)
_TRIANGLE_COLUMNS = 22
# ellipsoid: centre (0:3), frame rows (3:12), semi-axes (12:15), s_T^2 (15)
_ELLIPSOID_COLUMNS = 16


@numba.njit(cache=True, nogil=True)
def _packed_segment(xi, yi, zi, g, j):
    """(d^2, x - nearest) from a point to packed segment j."""
    wx, wy, wz = xi - g[j, 0], yi - g[j, 1], zi - g[j, 2]
    t = min(1.0, max(0.0, (wx * g[j, 3] + wy * g[j, 4] + wz * g[j, 5]) * g[j, 6]))
    rx, ry, rz = wx - t * g[j, 3], wy - t * g[j, 4], wz - t * g[j, 5]
    return rx * rx + ry * ry + rz * rz, rx, ry, rz


@numba.njit(cache=True, nogil=True)
def _packed_segment_to(xi, yi, zi, g, j, limit2):
    """_packed_segment with the signature of _packed_triangle (limit2 unused)."""
    return _packed_segment(xi, yi, zi, g, j)


@numba.njit(cache=True, nogil=True)
def _edge_offset(wx, wy, wz, ex, ey, ez, inv):
    t = min(1.0, max(0.0, (wx * ex + wy * ey + wz * ez) * inv))
    rx, ry, rz = wx - t * ex, wy - t * ey, wz - t * ez
    return rx * rx + ry * ry + rz * rz, rx, ry, rz


@numba.njit(cache=True, nogil=True)
def _packed_triangle(xi, yi, zi, g, k, limit2):
    """(d^2, x - nearest) from a point to packed triangle k; d^2 = inf where the point is
    farther than sqrt(limit2) from the triangle's plane (its term is 0 there)."""
    wx, wy, wz = xi - g[k, 0], yi - g[k, 1], zi - g[k, 2]
    if g[k, 21] != 0.0:
        dn = wx * g[k, 9] + wy * g[k, 10] + wz * g[k, 11]
        if dn * dn >= limit2:
            return np.inf, 0.0, 0.0, 0.0
        v = wx * g[k, 12] + wy * g[k, 13] + wz * g[k, 14]
        w = wx * g[k, 15] + wy * g[k, 16] + wz * g[k, 17]
        if v >= 0.0 and w >= 0.0 and v + w <= 1.0:
            return dn * dn, dn * g[k, 9], dn * g[k, 10], dn * g[k, 11]
        # outside: the nearest point lies on an edge whose outer side holds the projection
        check_ab, check_ac, check_bc = w < 0.0, v < 0.0, v + w > 1.0
    else:
        check_ab = check_ac = check_bc = True
    best, bx, by, bz = np.inf, 0.0, 0.0, 0.0
    if check_ab:
        d2, rx, ry, rz = _edge_offset(wx, wy, wz, g[k, 3], g[k, 4], g[k, 5], g[k, 18])
        if d2 < best:
            best, bx, by, bz = d2, rx, ry, rz
    if check_ac:
        d2, rx, ry, rz = _edge_offset(wx, wy, wz, g[k, 6], g[k, 7], g[k, 8], g[k, 19])
        if d2 < best:
            best, bx, by, bz = d2, rx, ry, rz
    if check_bc:
        d2, rx, ry, rz = _edge_offset(
            wx - g[k, 3], wy - g[k, 4], wz - g[k, 5],
            g[k, 6] - g[k, 3], g[k, 7] - g[k, 4], g[k, 8] - g[k, 5], g[k, 20],
        )
        if d2 < best:
            best, bx, by, bz = d2, rx, ry, rz
    return best, bx, by, bz


@numba.njit(cache=True, nogil=True)
def ellipsoid_at(xi, yi, zi, g, support, centers, reach2, code, want_gradient):
    """(f, grad) of a packed point primitive at one point: the arithmetic of ellipsoid_field
    (support, centers, reach2 unused: the signature of segments_at and triangles_at)."""
    wx, wy, wz = xi - g[0, 0], yi - g[0, 1], zi - g[0, 2]
    q0 = wx * g[0, 3] + wy * g[0, 4] + wz * g[0, 5]
    q1 = wx * g[0, 6] + wy * g[0, 7] + wz * g[0, 8]
    q2 = wx * g[0, 9] + wy * g[0, 10] + wz * g[0, 11]
    s0, s1, s2 = q0 / g[0, 12], q1 / g[0, 13], q2 / g[0, 14]
    k = g[0, 15]
    value, slope = field_of_squared(code, k * (s0 * s0 + s1 * s1 + s2 * s2))
    if not want_gradient:
        return value, 0.0, 0.0, 0.0
    c = 2.0 * k * slope
    r0, r1, r2 = q0 / (g[0, 12] * g[0, 12]), q1 / (g[0, 13] * g[0, 13]), q2 / (g[0, 14] * g[0, 14])
    return (
        value,
        c * (r0 * g[0, 3] + r1 * g[0, 6] + r2 * g[0, 9]),
        c * (r0 * g[0, 4] + r1 * g[0, 7] + r2 * g[0, 10]),
        c * (r0 * g[0, 5] + r1 * g[0, 8] + r2 * g[0, 11]),
    )


def _packed_sum_impl(xi, yi, zi, geometry, support, centers, reach2, code, want_gradient):
    """(f, df/dx, df/dy, df/dz) of a packed segment or triangle set at one point: the sum of
    C over the primitives whose bounding sphere holds it. ``nearest`` is the kind's
    (d^2, x - nearest) = nearest(x, y, z, geometry, j, R^2), bound by _with_globals."""
    fi = gx = gy = gz = 0.0
    for j in range(geometry.shape[0]):
        if (
            (xi - centers[j, 0]) ** 2 + (yi - centers[j, 1]) ** 2 + (zi - centers[j, 2]) ** 2
            >= reach2[j]
        ):
            continue
        r2 = support[j] * support[j]
        d2, rx, ry, rz = nearest(xi, yi, zi, geometry, j, r2)  # noqa: F821  (bound by _with_globals)
        if d2 >= r2:
            continue
        inv_r2 = 1.0 / r2
        value, slope = field_of_squared(code, d2 * inv_r2)
        fi += value
        if want_gradient and slope != 0.0:
            # grad C(|x - p|^2 / R^2) = G' * 2 (x - p) / R^2, p the nearest point
            c = 2.0 * slope * inv_r2
            gx += c * rx
            gy += c * ry
            gz += c * rz
    return fi, gx, gy, gz


def _with_globals(impl, name: str, **names):
    """``impl`` compiled (numba, cached on disk) under ``name``, with the global names in
    ``names`` bound to those compiled functions. The copy keeps impl's code and file, so
    numba's cache keeps one entry per name."""
    function = types.FunctionType(impl.__code__, {**impl.__globals__, **names}, name, impl.__defaults__)
    function.__qualname__ = name
    function.__module__ = impl.__module__
    function.__doc__ = impl.__doc__
    return numba.njit(cache=True, nogil=True)(function)


#: (f, df/dx, df/dy, df/dz) of packed segments / triangles at one point (_packed_sum_impl).
segments_at = _with_globals(_packed_sum_impl, "segments_at", nearest=_packed_segment_to)
triangles_at = _with_globals(_packed_sum_impl, "triangles_at", nearest=_packed_triangle)


#: Per-point field of each packed kind: f(x, y, z, geometry, support, centers, reach2, code,
#: want_gradient) -> (f, df/dx, df/dy, df/dz).
FIELD_AT = {PACKED_SEGMENTS: segments_at, PACKED_TRIANGLES: triangles_at, PACKED_ELLIPSOID: ellipsoid_at}
_KIND_NAMES = {PACKED_SEGMENTS: "segments", PACKED_TRIANGLES: "triangles", PACKED_ELLIPSOID: "ellipsoid"}
_SPECIALIZED: dict = {}


def specialized(impl, kind: int, **bound):
    """``impl`` compiled (numba, cached on disk) with its global name ``field_at`` bound to the
    per-point field of ``kind`` (FIELD_AT), and any other global names to ``bound``'s compiled
    functions.

    A kernel written once over "the field at a point" then runs at the speed of one written for
    that kind: a switch on the kind inside the point loop, or the field function passed as an
    argument, measured 3x slower (a switch) or uncacheable (an argument). The copy keeps
    impl's code and file, under its own name, so numba's cache keeps one entry per kind.
    """
    key = (impl, kind, tuple(sorted((k, id(v)) for k, v in bound.items())))
    kernel = _SPECIALIZED.get(key)
    if kernel is None:
        name = f"{impl.__name__}_{_KIND_NAMES[kind]}"
        kernel = _SPECIALIZED[key] = _with_globals(impl, name, field_at=FIELD_AT[kind], **bound)
    return kernel


def _packed_field_impl(x, geometry, support, centers, reach2, code, f, grad, want_gradient):
    for i in range(x.shape[0]):
        fi, gx, gy, gz = field_at(  # noqa: F821  (bound by specialized)
            x[i, 0], x[i, 1], x[i, 2], geometry, support, centers, reach2, code, want_gradient
        )
        f[i] = fi
        if want_gradient:
            grad[i, 0], grad[i, 1], grad[i, 2] = gx, gy, gz


def field_of_packed(packed, x: np.ndarray, function: FieldFunction, *, gradient: bool = True):
    """Summed field (n,) and its gradient (n, 3) of a packed primitive set at points x (n, 3)."""
    x = _points(x)
    f = np.empty(len(x))
    grad = np.empty((len(x), 3) if gradient else (0, 3))
    kernel = specialized(_packed_field_impl, packed[0])
    kernel(x, *packed[1:], function.code, f, grad, gradient)
    return (f, grad) if gradient else f


def pack_segments(p0, p1, support):
    """Packed segments [p0_j, p1_j] (m, 3 each) with supports (m,) for field_at."""
    p0, d = _segments(p0, p1)
    dd = np.einsum("ij,ij->i", d, d)
    geometry = np.empty((len(p0), _SEGMENT_COLUMNS))
    geometry[:, 0:3], geometry[:, 3:6] = p0, d
    geometry[:, 6] = np.divide(1.0, dd, out=np.zeros_like(dd), where=dd > 0.0)
    support = np.ascontiguousarray(support, dtype=np.float64)
    centers, reach2 = _bounding_spheres(np.stack([p0, p0 + d], axis=1), support)
    return (PACKED_SEGMENTS, geometry, support, centers, reach2)


def pack_triangles(a, b, c, support):
    """Packed triangles (a_k, b_k, c_k) (k, 3 each) with supports (k,) for field_at."""
    tri = _Triangles(a, b, c)
    e0, e1, real = tri.e0, tri.e1, tri.flat
    d00 = np.einsum("ij,ij->i", e0, e0)
    d01 = np.einsum("ij,ij->i", e0, e1)
    d11 = np.einsum("ij,ij->i", e1, e1)
    denom = np.where(real, d00 * d11 - d01 * d01, 1.0)
    normal = np.cross(e0, e1)
    length = np.linalg.norm(normal, axis=1)
    geometry = np.zeros((len(tri), _TRIANGLE_COLUMNS))
    geometry[:, 0:3], geometry[:, 3:6], geometry[:, 6:9] = tri.a, e0, e1
    geometry[real, 9:12] = normal[real] / length[real, None]
    geometry[real, 12:15] = ((d11[:, None] * e0 - d01[:, None] * e1) / denom[:, None])[real]
    geometry[real, 15:18] = ((d00[:, None] * e1 - d01[:, None] * e0) / denom[:, None])[real]
    for column, edge in ((18, e0), (19, e1), (20, e1 - e0)):
        dd = np.einsum("ij,ij->i", edge, edge)
        geometry[:, column] = np.divide(1.0, dd, out=np.zeros_like(dd), where=dd > 0.0)
    geometry[:, 21] = real
    support = np.ascontiguousarray(support, dtype=np.float64)
    corners = np.stack([tri.a, tri.a + e0, tri.a + e1], axis=1)
    centers, reach2 = _bounding_spheres(corners, support)
    return (PACKED_TRIANGLES, geometry, support, centers, reach2)


def pack_ellipsoid(center, frame, axes, level):
    """Packed point primitive (centre, frame rows, semi-axes, s_T) for field_at."""
    geometry = np.empty((1, _ELLIPSOID_COLUMNS))
    geometry[0, 0:3] = np.asarray(center, dtype=np.float64).reshape(3)
    geometry[0, 3:12] = np.asarray(frame, dtype=np.float64).reshape(9)
    geometry[0, 12:15] = np.asarray(axes, dtype=np.float64).reshape(3)
    geometry[0, 15] = float(level) ** 2
    return (PACKED_ELLIPSOID, geometry, np.zeros(1), np.zeros((1, 3)), np.zeros(1))


# --------------------------------------------------------------------------------------------
# smooth sheets: curved shells over the triangles, their union
#
# A smooth sheet (muscles.TriangleMeshShape with vertex radii) is the union of one shell per
# triangle: the points within R(p) of the triangle's curved patch, R interpolated
# barycentrically from the vertices' supports at the nearest point p. The patch lifts the flat
# triangle along its unit normal n by the quadratic height
#     H(l_a, l_b, l_c) = 4 (H_ab l_a l_b + H_bc l_b l_c + H_ca l_c l_a)     (barycentrics l)
# zero at the corners; H_ij is the height over the midpoint of edge i -> j of the cubic Hermite
# curve whose tangents at i and j are the edge made perpendicular to the vertex normals
# n_i, n_j: H_ij = ((e . n_j)(n_j . n) - (e . n_i)(n_i . n)) / 8, e = p_j - p_i (``shell_heights``).
# It depends on the edge's two vertices alone, so the two triangles of an edge lift it alike (up
# to the turn between their normals), and on an arc of radius rho it is the arc's sagitta to
# second order. The distance to a patch is measured from the flat triangle's nearest point
# (v, w): d^2 = |x - p - (x - p).n n|^2 + ((x - p).n - H(v, w))^2, so a point over the triangle
# is |height - H| from it. The field is C at the LARGEST of the shells' normalized closeness
# (the smallest d / R): no sum, so no ridge where triangles meet and no bump over a vertex;
# the iso-surface f = T is the sheet's offset by r = R s_T, tapering where the radii do.

#: Packed shells: the triangle columns (0:22), vertex supports R_a, R_b, R_c (22:25), edge
#: heights H_ab, H_bc, H_ca (25:28), the largest |height| (28), the triangle's support
#: max(R_a, R_b, R_c) (29).
PACKED_SHELLS = 3
_SHELL_COLUMNS = 30


def shell_heights(points: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """(k, 3) heights H_ab, H_bc, H_ca of each triangle's patch over its edge midpoints, along its
    unit normal (section comment), from the area-weighted vertex normals of points (m, 3)."""
    points = np.asarray(points, dtype=np.float64)
    triangles = np.asarray(triangles, dtype=np.int64)
    p = points[triangles]
    cross = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    normals = np.zeros_like(points)
    for c in range(3):
        np.add.at(normals, triangles[:, c], cross)
    length = np.linalg.norm(normals, axis=1, keepdims=True)
    normals = np.divide(normals, length, out=np.zeros_like(normals), where=length > 0)
    area2 = np.linalg.norm(cross, axis=1, keepdims=True)
    n = np.divide(cross, area2, out=np.zeros_like(cross), where=area2 > 0)
    heights = np.empty((len(triangles), 3))
    for column, (i, j) in enumerate(((0, 1), (1, 2), (2, 0))):
        e = p[:, j] - p[:, i]
        ni, nj = normals[triangles[:, i]], normals[triangles[:, j]]
        heights[:, column] = (
            np.einsum("ij,ij->i", e, nj) * np.einsum("ij,ij->i", nj, n)
            - np.einsum("ij,ij->i", e, ni) * np.einsum("ij,ij->i", ni, n)
        ) / 8.0
    return heights


def pack_shells(points, triangles, vertex_support, heights=None):
    """Packed shells of a smooth sheet: points (m, 3), triangles (k, 3), supports R per vertex
    (m,), patch heights (k, 3) (default shell_heights). Each triangle's support is the largest
    of its corners'; its bounding sphere grows by its largest height too."""
    points = np.asarray(points, dtype=np.float64)
    triangles = np.asarray(triangles, dtype=np.int64)
    vertex_support = np.asarray(vertex_support, dtype=np.float64)
    if heights is None:
        heights = shell_heights(points, triangles)
    a, b, c = (points[triangles[:, i]] for i in range(3))
    _, tri_geometry, _, _, _ = pack_triangles(a, b, c, np.ones(len(triangles)))
    corner_support = vertex_support[triangles]
    # a degenerate triangle has no plane to lift from: its edges, flat
    heights = np.where(tri_geometry[:, 21:22] != 0.0, heights, 0.0)
    geometry = np.zeros((len(triangles), _SHELL_COLUMNS))
    geometry[:, :22] = tri_geometry
    geometry[:, 22:25] = corner_support
    geometry[:, 25:28] = heights
    geometry[:, 28] = np.abs(heights).max(axis=1) if len(heights) else 0.0
    support = np.ascontiguousarray(corner_support.max(axis=1))
    geometry[:, 29] = support
    corners = np.stack([a, b, c], axis=1)
    centers, reach2 = _bounding_spheres(corners, support + geometry[:, 28])
    return (PACKED_SHELLS, geometry, support, centers, reach2)


@numba.njit(cache=True, nogil=True)
def _packed_shell(xi, yi, zi, g, k, limit2):
    """(d_eff^2, r) of a point to packed shell k: d_eff = d R_k / R(p), d the distance to the
    patch measured from the flat triangle's nearest point p, R(p) the interpolated support and
    R_k the triangle's (so d_eff^2 / R_k^2 = d^2 / R(p)^2), and r = grad(d_eff^2) / 2 (the
    summed kernels' "x - nearest"). d_eff^2 = inf where the point is farther than
    sqrt(limit2) plus the largest height from the plane (the shell holds no such point)."""
    wx, wy, wz = xi - g[k, 0], yi - g[k, 1], zi - g[k, 2]
    real = g[k, 21] != 0.0
    nx = ny = nz = dn = 0.0
    # (v, w) barycentrics of the nearest flat point and their gradients
    v = w = 0.0
    vx = vy = vz = wgx = wgy = wgz = 0.0
    inside = False
    if real:
        nx, ny, nz = g[k, 9], g[k, 10], g[k, 11]
        dn = wx * nx + wy * ny + wz * nz
        lim = np.sqrt(limit2) + g[k, 28]
        if dn * dn >= lim * lim:
            return np.inf, 0.0, 0.0, 0.0
        v = wx * g[k, 12] + wy * g[k, 13] + wz * g[k, 14]
        w = wx * g[k, 15] + wy * g[k, 16] + wz * g[k, 17]
        if v >= 0.0 and w >= 0.0 and v + w <= 1.0:
            inside = True
            vx, vy, vz = g[k, 12], g[k, 13], g[k, 14]
            wgx, wgy, wgz = g[k, 15], g[k, 16], g[k, 17]
    tx = ty = tz = 0.0  # in-plane offset from the nearest point (0 inside)
    if not inside:
        check_ab = check_ac = check_bc = True
        if real:
            check_ab, check_ac, check_bc = w < 0.0, v < 0.0, v + w > 1.0
        best = np.inf
        edge = -1
        t_best = 0.0
        for candidate in range(3):
            if candidate == 0:
                if not check_ab:
                    continue
                ox, oy, oz = wx, wy, wz
                ex, ey, ez, inv = g[k, 3], g[k, 4], g[k, 5], g[k, 18]
            elif candidate == 1:
                if not check_ac:
                    continue
                ox, oy, oz = wx, wy, wz
                ex, ey, ez, inv = g[k, 6], g[k, 7], g[k, 8], g[k, 19]
            else:
                if not check_bc:
                    continue
                ox, oy, oz = wx - g[k, 3], wy - g[k, 4], wz - g[k, 5]
                ex, ey, ez = g[k, 6] - g[k, 3], g[k, 7] - g[k, 4], g[k, 8] - g[k, 5]
                inv = g[k, 20]
            t = min(1.0, max(0.0, (ox * ex + oy * ey + oz * ez) * inv))
            rx, ry, rz = ox - t * ex, oy - t * ey, oz - t * ez
            d2 = rx * rx + ry * ry + rz * rz
            if d2 < best:
                best, edge, t_best = d2, candidate, t
                tx, ty, tz = rx, ry, rz
        t = t_best
        free = 0.0 < t < 1.0  # the nearest point slides along the edge with x
        if edge == 0:
            v, w = t, 0.0
            if free:
                vx, vy, vz = g[k, 3] * g[k, 18], g[k, 4] * g[k, 18], g[k, 5] * g[k, 18]
        elif edge == 1:
            v, w = 0.0, t
            if free:
                wgx, wgy, wgz = g[k, 6] * g[k, 19], g[k, 7] * g[k, 19], g[k, 8] * g[k, 19]
        else:
            v, w = 1.0 - t, t
            if free:
                ex = (g[k, 6] - g[k, 3]) * g[k, 20]
                ey = (g[k, 7] - g[k, 4]) * g[k, 20]
                ez = (g[k, 8] - g[k, 5]) * g[k, 20]
                vx, vy, vz = -ex, -ey, -ez
                wgx, wgy, wgz = ex, ey, ez
        # the offset's part along the normal is the height, measured apart
        tx, ty, tz = tx - dn * nx, ty - dn * ny, tz - dn * nz
    la = 1.0 - v - w
    hab, hbc, hca = g[k, 25], g[k, 26], g[k, 27]
    height = 4.0 * (hab * la * v + hbc * v * w + hca * w * la)
    dh_dv = 4.0 * (hab * (la - v) + hbc * w - hca * w)
    dh_dw = 4.0 * (-hab * v + hbc * v + hca * (la - w))
    h = dn - height
    d2 = tx * tx + ty * ty + tz * tz + h * h
    # grad(d^2) / 2 = t + h (n - grad H)
    gx = tx + h * (nx - dh_dv * vx - dh_dw * wgx)
    gy = ty + h * (ny - dh_dv * vy - dh_dw * wgy)
    gz = tz + h * (nz - dh_dv * vz - dh_dw * wgz)
    ra, rb, rc = g[k, 22], g[k, 23], g[k, 24]
    radius = la * ra + v * rb + w * rc
    dr_dv, dr_dw = rb - ra, rc - ra
    scale = g[k, 29] / radius
    s2 = scale * scale
    # d_eff^2 = d^2 s^2 with s = R_k / R(p): grad / 2 = s^2 (grad(d^2) / 2 - d^2 grad(R) / R)
    c = d2 / radius
    return (
        d2 * s2,
        s2 * (gx - c * (dr_dv * vx + dr_dw * wgx)),
        s2 * (gy - c * (dr_dv * vy + dr_dw * wgy)),
        s2 * (gz - c * (dr_dv * vz + dr_dw * wgz)),
    )


@numba.njit(cache=True, nogil=True)
def shells_at(xi, yi, zi, geometry, support, centers, reach2, code, want_gradient):
    """(f, df/dx, df/dy, df/dz) of packed shells at one point: C at the smallest normalized
    distance over the shells whose bounding sphere holds it (the union of the shells)."""
    best = 1.0
    bx = by = bz = 0.0
    inv_best = 0.0
    for j in range(geometry.shape[0]):
        if (
            (xi - centers[j, 0]) ** 2 + (yi - centers[j, 1]) ** 2 + (zi - centers[j, 2]) ** 2
            >= reach2[j]
        ):
            continue
        r2 = support[j] * support[j]
        d2, rx, ry, rz = _packed_shell(xi, yi, zi, geometry, j, r2 * best)
        u = d2 / r2
        if u < best:
            best, bx, by, bz, inv_best = u, rx, ry, rz, 1.0 / r2
    if best >= 1.0:
        return 0.0, 0.0, 0.0, 0.0
    value, slope = field_of_squared(code, best)
    if not want_gradient:
        return value, 0.0, 0.0, 0.0
    c = 2.0 * slope * inv_best
    return value, c * bx, c * by, c * bz


FIELD_AT[PACKED_SHELLS] = shells_at
_KIND_NAMES[PACKED_SHELLS] = "shells"
