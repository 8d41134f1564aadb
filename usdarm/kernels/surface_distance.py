"""Signed distance from query points to a closed triangle mesh (positive outside).

    signed_distance(points (n, 3), triangles (t, 3), queries (q, 3), neighbours=8) -> (q,)
    closest_points(points, triangles, queries, neighbours=8) -> (closest (q, 3), signed (q,))

The closest point is searched among the triangles around the ``neighbours`` mesh vertices
nearest to each query (a k-d tree), which finds the true closest point wherever the mesh's
triangles are not much longer than the distances asked about (the skin against its muscles, a
grid a few edges around the skin). The sign is that of (query - closest) against the mesh's
vertex normals interpolated at the closest point, so a point on the outside of a fold reads
positive. Plain arrays; scipy's cKDTree for the candidates.
"""

from __future__ import annotations

import numba
import numpy as np
from scipy.spatial import cKDTree

from . import meshes as kmeshes


@numba.njit(cache=True, inline="always")
def _closest_on_triangle(px, py, pz, ax, ay, az, bx, by, bz, cx, cy, cz):
    """(closest point x, y, z, barycentric weights wa, wb, wc) of p on triangle a-b-c (Ericson's
    regions), in scalars: no array is allocated per test."""
    abx, aby, abz = bx - ax, by - ay, bz - az
    acx, acy, acz = cx - ax, cy - ay, cz - az
    apx, apy, apz = px - ax, py - ay, pz - az
    d1 = abx * apx + aby * apy + abz * apz
    d2 = acx * apx + acy * apy + acz * apz
    if d1 <= 0.0 and d2 <= 0.0:
        return ax, ay, az, 1.0, 0.0, 0.0
    bpx, bpy, bpz = px - bx, py - by, pz - bz
    d3 = abx * bpx + aby * bpy + abz * bpz
    d4 = acx * bpx + acy * bpy + acz * bpz
    if d3 >= 0.0 and d4 <= d3:
        return bx, by, bz, 0.0, 1.0, 0.0
    vc = d1 * d4 - d3 * d2
    if vc <= 0.0 and d1 >= 0.0 and d3 <= 0.0:
        v = d1 / (d1 - d3)
        return ax + v * abx, ay + v * aby, az + v * abz, 1.0 - v, v, 0.0
    cpx, cpy, cpz = px - cx, py - cy, pz - cz
    d5 = abx * cpx + aby * cpy + abz * cpz
    d6 = acx * cpx + acy * cpy + acz * cpz
    if d6 >= 0.0 and d5 <= d6:
        return cx, cy, cz, 0.0, 0.0, 1.0
    vb = d5 * d2 - d1 * d6
    if vb <= 0.0 and d2 >= 0.0 and d6 <= 0.0:
        w = d2 / (d2 - d6)
        return ax + w * acx, ay + w * acy, az + w * acz, 1.0 - w, 0.0, w
    va = d3 * d6 - d5 * d4
    if va <= 0.0 and (d4 - d3) >= 0.0 and (d5 - d6) >= 0.0:
        w = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        return bx + w * (cx - bx), by + w * (cy - by), bz + w * (cz - bz), 0.0, 1.0 - w, w
    denom = 1.0 / (va + vb + vc)
    v = vb * denom
    w = vc * denom
    return (ax + abx * v + acx * w, ay + aby * v + acy * w, az + abz * v + acz * w, 1.0 - v - w, v, w)


@numba.njit(cache=True, parallel=True)
def _signed(points, normals, triangles, queries, near, ptr, around):
    q = queries.shape[0]
    out = np.empty(q)
    closest = np.empty((q, 3))
    for i in numba.prange(q):
        px, py, pz = queries[i, 0], queries[i, 1], queries[i, 2]
        best = np.inf
        sign = 1.0
        for k in range(near.shape[1]):
            v = near[i, k]
            for s in range(ptr[v], ptr[v + 1]):
                f = around[s]
                ia, ib, ic = triangles[f, 0], triangles[f, 1], triangles[f, 2]
                cx, cy, cz, wa, wb, wc = _closest_on_triangle(
                    px, py, pz, points[ia, 0], points[ia, 1], points[ia, 2], points[ib, 0], points[ib, 1],
                    points[ib, 2], points[ic, 0], points[ic, 1], points[ic, 2])
                dx, dy, dz = px - cx, py - cy, pz - cz
                d2 = dx * dx + dy * dy + dz * dz
                if d2 < best:
                    best = d2
                    closest[i, 0], closest[i, 1], closest[i, 2] = cx, cy, cz
                    nd = 0.0
                    for a in range(3):
                        n = wa * normals[ia, a] + wb * normals[ib, a] + wc * normals[ic, a]
                        nd += (dx if a == 0 else dy if a == 1 else dz) * n
                    sign = 1.0 if nd >= 0.0 else -1.0
        out[i] = sign * np.sqrt(best)
    return out, closest


def signed_distance(points: np.ndarray, triangles: np.ndarray, queries: np.ndarray, *,
                    neighbours: int = 8, tree: cKDTree | None = None) -> np.ndarray:
    """(q,) signed distance of queries (q, 3) to the mesh (points (n, 3), triangles (t, 3)); + outside."""
    return closest_points(points, triangles, queries, neighbours=neighbours, tree=tree)[1]


def prepare_surface(points: np.ndarray, triangles: np.ndarray, tree: cKDTree | None = None) -> tuple:
    """What closest_points computes of the mesh before its queries (points and triangles as
    contiguous arrays, vertex normals, the triangles around each vertex, the k-d tree), to pass
    as ``surface=`` to many queries of one mesh."""
    points = np.ascontiguousarray(points, dtype=np.float64)
    triangles = np.ascontiguousarray(triangles, dtype=np.int64)
    normals = np.ascontiguousarray(kmeshes.vertex_normals(points, triangles), dtype=np.float64)
    ptr, around = kmeshes.vertex_triangles(triangles, len(points))
    return (points, triangles, normals, np.asarray(ptr, dtype=np.int64), np.asarray(around, dtype=np.int64),
            tree if tree is not None else cKDTree(points))


def closest_points(points: np.ndarray, triangles: np.ndarray, queries: np.ndarray, *,
                   neighbours: int = 8, tree: cKDTree | None = None,
                   surface: tuple | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(closest (q, 3), signed distance (q,)) of queries (q, 3) on the mesh (points (n, 3),
    triangles (t, 3)): each query's closest mesh point and its signed distance to it (+ outside).
    surface: prepare_surface(points, triangles) of this mesh, computed once for many queries."""
    queries = np.ascontiguousarray(queries, dtype=np.float64)
    if len(queries) == 0:
        return np.zeros((0, 3)), np.zeros(0)
    points, triangles, normals, ptr, around, tree = surface or prepare_surface(points, triangles, tree)
    k = min(neighbours, len(points))
    near = tree.query(queries, k=k)[1].reshape(len(queries), k).astype(np.int64)
    signed, closest = _signed(points, normals, triangles, queries, near, ptr, around)
    return closest, signed
