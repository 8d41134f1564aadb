"""Which triangles of a mesh cross another triangle of the same mesh.

A uniform grid over the triangles' bounding boxes finds the candidate pairs; each pair that
shares no vertex is tested exactly (in floating point): two triangles cross when an edge of one
passes through the other. Triangles that share a vertex or lie in one plane are never counted
(a fold that only touches, or two coplanar triangles, is not a crossing).

    crossing_faces(points (n, 3), triangles (t, 3)) -> (t,) bool

Used by usdarm.metrics (skin faces crossing beyond those of the rest mesh) and the tools'
reports; plain arrays, no USD.
"""

from __future__ import annotations

import numba
import numpy as np

#: A grid cell's edge is this many times the mean bounding-box diagonal of the triangles.
CELL_SCALE = 1.5


@numba.njit(cache=True, inline="always")
def _orient(ax, ay, az, bx, by, bz, cx, cy, cz, dx, dy, dz):
    """Sign-carrying volume of the tetrahedron (a, b, c, d): (b-a) x (c-a) . (d-a)."""
    ux, uy, uz = bx - ax, by - ay, bz - az
    vx, vy, vz = cx - ax, cy - ay, cz - az
    wx, wy, wz = dx - ax, dy - ay, dz - az
    return (uy * vz - uz * vy) * wx + (uz * vx - ux * vz) * wy + (ux * vy - uy * vx) * wz


@numba.njit(cache=True)
def _segment_crosses(p, q, a, b, c):
    """True when the segment p-q passes through the inside of triangle a-b-c (strictly)."""
    sp = _orient(a[0], a[1], a[2], b[0], b[1], b[2], c[0], c[1], c[2], p[0], p[1], p[2])
    sq = _orient(a[0], a[1], a[2], b[0], b[1], b[2], c[0], c[1], c[2], q[0], q[1], q[2])
    if (sp > 0.0 and sq > 0.0) or (sp < 0.0 and sq < 0.0) or (sp == 0.0 and sq == 0.0):
        return False
    s1 = _orient(p[0], p[1], p[2], q[0], q[1], q[2], a[0], a[1], a[2], b[0], b[1], b[2])
    s2 = _orient(p[0], p[1], p[2], q[0], q[1], q[2], b[0], b[1], b[2], c[0], c[1], c[2])
    s3 = _orient(p[0], p[1], p[2], q[0], q[1], q[2], c[0], c[1], c[2], a[0], a[1], a[2])
    return (s1 > 0.0 and s2 > 0.0 and s3 > 0.0) or (s1 < 0.0 and s2 < 0.0 and s3 < 0.0)


@numba.njit(cache=True)
def _triangles_cross(points, t0, t1):
    a0, b0, c0 = points[t0[0]], points[t0[1]], points[t0[2]]
    a1, b1, c1 = points[t1[0]], points[t1[1]], points[t1[2]]
    return (_segment_crosses(a0, b0, a1, b1, c1) or _segment_crosses(b0, c0, a1, b1, c1)
            or _segment_crosses(c0, a0, a1, b1, c1) or _segment_crosses(a1, b1, a0, b0, c0)
            or _segment_crosses(b1, c1, a0, b0, c0) or _segment_crosses(c1, a1, a0, b0, c0))


@numba.njit(cache=True)
def _cell_ranges(points, triangles, origin, inv_cell, dims):
    t = triangles.shape[0]
    lo = np.empty((t, 3), dtype=np.int64)
    hi = np.empty((t, 3), dtype=np.int64)
    for f in range(t):
        for k in range(3):
            mn = np.inf
            mx = -np.inf
            for c in range(3):
                x = points[triangles[f, c], k]
                mn = min(mn, x)
                mx = max(mx, x)
            lo[f, k] = min(max(int((mn - origin[k]) * inv_cell), 0), dims[k] - 1)
            hi[f, k] = min(max(int((mx - origin[k]) * inv_cell), 0), dims[k] - 1)
    return lo, hi


@numba.njit(cache=True)
def _bin(lo, hi, dims):
    """CSR (cell -> triangles) over every cell each triangle's box overlaps."""
    n_cells = dims[0] * dims[1] * dims[2]
    counts = np.zeros(n_cells + 1, dtype=np.int64)
    t = lo.shape[0]
    for f in range(t):
        for i in range(lo[f, 0], hi[f, 0] + 1):
            for j in range(lo[f, 1], hi[f, 1] + 1):
                for k in range(lo[f, 2], hi[f, 2] + 1):
                    counts[(i * dims[1] + j) * dims[2] + k + 1] += 1
    for c in range(n_cells):
        counts[c + 1] += counts[c]
    fill = counts[:-1].copy()
    members = np.empty(counts[-1], dtype=np.int64)
    for f in range(t):
        for i in range(lo[f, 0], hi[f, 0] + 1):
            for j in range(lo[f, 1], hi[f, 1] + 1):
                for k in range(lo[f, 2], hi[f, 2] + 1):
                    c = (i * dims[1] + j) * dims[2] + k
                    members[fill[c]] = f
                    fill[c] += 1
    return counts, members


@numba.njit(cache=True, parallel=True)
def _crossing(points, triangles, lo, hi, dims, ptr, members):
    n_cells = ptr.shape[0] - 1
    hit = np.zeros(triangles.shape[0], dtype=np.bool_)
    for c in numba.prange(n_cells):
        ci = c // (dims[1] * dims[2])
        cj = (c // dims[2]) % dims[1]
        ck = c % dims[2]
        for a in range(ptr[c], ptr[c + 1]):
            f = members[a]
            for b in range(a + 1, ptr[c + 1]):
                g = members[b]
                # each pair once: in the first cell both boxes overlap
                if (max(lo[f, 0], lo[g, 0]) != ci or max(lo[f, 1], lo[g, 1]) != cj
                        or max(lo[f, 2], lo[g, 2]) != ck):
                    continue
                if (lo[f, 0] > hi[g, 0] or lo[g, 0] > hi[f, 0] or lo[f, 1] > hi[g, 1]
                        or lo[g, 1] > hi[f, 1] or lo[f, 2] > hi[g, 2] or lo[g, 2] > hi[f, 2]):
                    continue
                shared = False
                for u in range(3):
                    for v in range(3):
                        if triangles[f, u] == triangles[g, v]:
                            shared = True
                if shared:
                    continue
                if _triangles_cross(points, triangles[f], triangles[g]):
                    hit[f] = True
                    hit[g] = True
    return hit


def crossing_faces(points: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """(t,) bool: triangle crosses another triangle with which it shares no vertex.

    points (n, 3) float, triangles (t, 3) int indices into points.
    """
    points = np.ascontiguousarray(points, dtype=np.float64)
    triangles = np.ascontiguousarray(triangles, dtype=np.int64)
    if len(triangles) < 2:
        return np.zeros(len(triangles), dtype=bool)
    corners = points[triangles]
    span = np.linalg.norm(corners.max(axis=1) - corners.min(axis=1), axis=1)
    finite = np.isfinite(span)
    if not finite.all():
        raise ValueError("crossing_faces: points are not all finite")
    lo_all, hi_all = corners.min(axis=(0, 1)), corners.max(axis=(0, 1))
    cell = max(CELL_SCALE * float(span.mean()), 1e-12 * max(1.0, float(np.abs(hi_all - lo_all).max())))
    dims = np.maximum(np.ceil((hi_all - lo_all) / cell).astype(np.int64), 1)
    while int(np.prod(dims)) > 8 * len(triangles) + 64:  # a few flat spread-out triangles
        cell *= 2.0
        dims = np.maximum(np.ceil((hi_all - lo_all) / cell).astype(np.int64), 1)
    lo, hi = _cell_ranges(points, triangles, lo_all, 1.0 / cell, dims)
    ptr, members = _bin(lo, hi, dims)
    return _crossing(points, triangles, lo, hi, dims, ptr, members)


def crossing_count_beyond(rest_points: np.ndarray, points: np.ndarray, triangles: np.ndarray,
                          rest_crossing: np.ndarray | None = None) -> int:
    """Triangles crossing another at ``points`` that do not already cross one at ``rest_points``."""
    if rest_crossing is None:
        rest_crossing = crossing_faces(rest_points, triangles)
    return int((crossing_faces(points, triangles) & ~rest_crossing).sum())
