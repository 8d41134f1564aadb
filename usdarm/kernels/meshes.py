"""Polygon-mesh utilities: topology, triangulation, normals, volume, extent.

Plain numpy functions on USD-style topology: a mesh is ``points (m, 3)`` plus
``face_vertex_counts (F,)`` and ``face_vertex_indices (sum(counts),)``, exactly
as ``UsdGeomMesh`` stores it, so nothing has to be converted at the USD edge.
Points are in stage units; every function returns new arrays and never edits
its inputs. No ``pxr`` here (kernels are USD-free).
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np
import scipy.sparse
import scipy.sparse.csgraph

__all__ = [
    "ManifoldCheck",
    "as_topology",
    "closed_mesh_volume",
    "edge_length_ratios",
    "face_dihedral_angles",
    "face_centroids",
    "face_corner_faces",
    "face_half_edges",
    "face_offsets",
    "is_closed_manifold",
    "mesh_extent",
    "triangulate_faces",
    "unique_edges",
    "vertex_adjacency",
    "vertex_normals",
]


def as_topology(face_vertex_counts, face_vertex_indices) -> tuple[np.ndarray, np.ndarray]:
    """Validate USD mesh topology and return it as int64 arrays.

    face_vertex_counts  : (F,) int, each >= 0
    face_vertex_indices : (N,) int, each >= 0, N = sum(counts)
    returns             : (counts (F,) int64, indices (N,) int64)
    """
    counts = np.asarray(face_vertex_counts, dtype=np.int64).reshape(-1)
    indices = np.asarray(face_vertex_indices, dtype=np.int64).reshape(-1)
    if np.any(counts < 0):
        raise ValueError("face_vertex_counts must be non-negative")
    if int(counts.sum()) != indices.size:
        raise ValueError(
            f"sum(face_vertex_counts) = {int(counts.sum())} != "
            f"len(face_vertex_indices) = {indices.size}"
        )
    if indices.size and indices.min() < 0:
        raise ValueError("face_vertex_indices must be non-negative")
    return counts, indices


def face_offsets(face_vertex_counts) -> np.ndarray:
    """Start of each face in ``face_vertex_indices``.

    face_vertex_counts : (F,) int
    returns            : (F,) int64, offsets[f] = sum(counts[:f])
    """
    counts = np.asarray(face_vertex_counts, dtype=np.int64).reshape(-1)
    offsets = np.zeros(counts.size, dtype=np.int64)
    np.cumsum(counts[:-1], out=offsets[1:])
    return offsets


def face_corner_faces(face_vertex_counts) -> np.ndarray:
    """The face each corner (entry of ``face_vertex_indices``) belongs to.

    face_vertex_counts : (F,) int
    returns            : (N,) int64, N = sum(counts)
    """
    counts = np.asarray(face_vertex_counts, dtype=np.int64).reshape(-1)
    return np.repeat(np.arange(counts.size, dtype=np.int64), counts)


def _next_corner(counts: np.ndarray) -> np.ndarray:
    """(N,) index of the next corner in the same face (wrapping to the face's first)."""
    offsets = face_offsets(counts)
    nxt = np.arange(1, int(counts.sum()) + 1, dtype=np.int64)
    nonempty = counts > 0
    nxt[(offsets + counts - 1)[nonempty]] = offsets[nonempty]
    return nxt


def face_half_edges(face_vertex_counts, face_vertex_indices) -> tuple[np.ndarray, np.ndarray]:
    """Directed edges of every face, in face order, following each face's winding.

    face_vertex_counts  : (F,) int
    face_vertex_indices : (N,) int
    returns             : (half_edges (N, 2) int64 as (from, to) point indices,
                           half_edge_face (N,) int64)
    Corner i of the flat index list starts half-edge i.
    """
    counts, indices = as_topology(face_vertex_counts, face_vertex_indices)
    half_edges = np.stack([indices, indices[_next_corner(counts)]], axis=1)
    return half_edges, face_corner_faces(counts)


def unique_edges(face_vertex_counts, face_vertex_indices) -> np.ndarray:
    """Undirected edges of a polygon mesh (polygon sides, no triangulation diagonals).

    returns : (e, 2) int64, each row (a, b) with a < b, rows sorted lexicographically.
              Self-loops (a face repeating a vertex consecutively) are dropped.
    """
    half_edges, _ = face_half_edges(face_vertex_counts, face_vertex_indices)
    low = np.minimum(half_edges[:, 0], half_edges[:, 1])
    high = np.maximum(half_edges[:, 0], half_edges[:, 1])
    del half_edges
    keep = low != high
    low, high = low[keep], high[keep]
    if low.size == 0:
        return np.zeros((0, 2), dtype=np.int64)
    # One int64 key per edge, low * (max + 1) + high, sorts as the rows do lexicographically:
    # np.unique on it is about 8x faster and lighter than on (e, 2) rows (the same rows).
    width = int(high.max()) + 1
    keys = np.unique(low * width + high)
    return np.stack([keys // width, keys % width], axis=1)


def vertex_adjacency(n_points: int, edges) -> scipy.sparse.csr_matrix:
    """Symmetric 0/1 adjacency of the points joined by ``edges``.

    n_points : number of points m
    edges    : (e, 2) int, undirected (each edge once, e.g. from unique_edges)
    returns  : (m, m) scipy.sparse CSR float64, A[a, b] = A[b, a] = 1
    """
    edges = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
    rows = np.concatenate([edges[:, 0], edges[:, 1]])
    cols = np.concatenate([edges[:, 1], edges[:, 0]])
    adjacency = scipy.sparse.coo_matrix(
        (np.ones(rows.size), (rows, cols)), shape=(n_points, n_points)
    ).tocsr()
    # Duplicate edges would sum to 2; an adjacency is 0/1.
    adjacency.data[:] = 1.0
    return adjacency


def triangulate_faces(face_vertex_counts, face_vertex_indices) -> tuple[np.ndarray, np.ndarray]:
    """Fan-triangulate polygons from each face's first vertex, keeping the winding.

    face_vertex_counts  : (F,) int, every count >= 3
    face_vertex_indices : (N,) int
    returns             : (triangles (t, 3) int64 point indices,
                           triangle_face (t,) int64 source face of each triangle)
    A face with c vertices gives c - 2 triangles (v0, v_i, v_i+1), in face order.
    Fans are exact for convex faces; scanned quads are convex enough in practice.
    On an all-triangle mesh given as int64, triangles is a view of face_vertex_indices.
    """
    counts, indices = as_topology(face_vertex_counts, face_vertex_indices)
    if np.any(counts < 3):
        face = int(np.flatnonzero(counts < 3)[0])
        raise ValueError(f"face {face} has {int(counts[face])} vertices; polygons need >= 3")
    if np.all(counts == 3):
        # already triangles: a view of the indices, not a copy (22 MB per pass that keeps them
        # on a 979k-triangle skin)
        return indices.reshape(-1, 3), np.arange(counts.size, dtype=np.int64)
    per_face = counts - 2
    triangle_face = np.repeat(np.arange(counts.size, dtype=np.int64), per_face)
    starts = face_offsets(counts)[triangle_face]
    # i = 1 .. c-2 within each face: position in the repeated run, plus one.
    run_start = np.repeat(face_offsets(per_face), per_face)
    i = np.arange(triangle_face.size, dtype=np.int64) - run_start + 1
    triangles = np.stack(
        [indices[starts], indices[starts + i], indices[starts + i + 1]], axis=1
    )
    return triangles, triangle_face


def face_centroids(points, face_vertex_counts, face_vertex_indices) -> np.ndarray:
    """Centroid of each polygon: the mean of its vertices (the paper's f_c).

    points  : (m, 3) float, stage units
    returns : (F, 3) float64; every face needs at least one vertex
    """
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    counts, indices = as_topology(face_vertex_counts, face_vertex_indices)
    if np.any(counts < 1):
        face = int(np.flatnonzero(counts < 1)[0])
        raise ValueError(f"face {face} has no vertices")
    if counts.size == 0:
        return np.zeros((0, 3))
    sums = np.add.reduceat(points[indices], face_offsets(counts), axis=0)
    return sums / counts[:, None]


@dataclass(frozen=True)
class ManifoldCheck:
    """Result of is_closed_manifold: truthy when closed and manifold, else says why."""

    ok: bool
    reason: str = ""

    def __bool__(self) -> bool:
        return self.ok


def is_closed_manifold(face_vertex_counts, face_vertex_indices) -> ManifoldCheck:
    """Whether a polygon mesh is a closed, consistently oriented 2-manifold.

    face_vertex_counts  : (F,) int
    face_vertex_indices : (N,) int
    returns             : ManifoldCheck, truthy when every face has >= 3 distinct
                          vertices, every edge is shared by exactly two faces that
                          traverse it in opposite directions, and the faces around
                          every vertex form a single fan (vertex-manifold).
                          When not, ``reason`` names the first offending face,
                          edge or vertex.
    Points no face uses are ignored (only the topology is given).
    """
    counts, indices = as_topology(face_vertex_counts, face_vertex_indices)
    if counts.size == 0:
        return ManifoldCheck(False, "mesh has no faces")
    if np.any(counts < 3):
        face = int(np.flatnonzero(counts < 3)[0])
        return ManifoldCheck(False, f"face {face} has {int(counts[face])} vertices")

    key_base = int(indices.max()) + 1
    corner_face = face_corner_faces(counts)
    # A face that visits a vertex twice is degenerate even when every edge pairs up.
    face_vertex_keys = np.sort(corner_face * key_base + indices)
    repeated = np.flatnonzero(face_vertex_keys[1:] == face_vertex_keys[:-1])
    if repeated.size:
        key = int(face_vertex_keys[repeated[0]])
        return ManifoldCheck(False, f"face {key // key_base} repeats vertex {key % key_base}")

    half_edges, half_edge_face = face_half_edges(counts, indices)
    a, b = half_edges[:, 0], half_edges[:, 1]

    undirected = np.minimum(a, b) * key_base + np.maximum(a, b)
    keys, uses = np.unique(undirected, return_counts=True)
    if np.any(uses != 2):
        bad = int(np.flatnonzero(uses != 2)[0])
        edge = (int(keys[bad] // key_base), int(keys[bad] % key_base))
        faces = np.unique(half_edge_face[undirected == keys[bad]]).tolist()
        kind = "a boundary" if uses[bad] == 1 else "non-manifold"
        return ManifoldCheck(
            False, f"edge {edge} is used by {int(uses[bad])} face(s) {faces} ({kind})"
        )

    directed = a * key_base + b
    order = np.argsort(directed, kind="stable")
    sorted_directed = directed[order]
    same_way = np.flatnonzero(sorted_directed[1:] == sorted_directed[:-1])
    if same_way.size:
        first, second = order[same_way[0]], order[same_way[0] + 1]
        edge = (int(a[first]), int(b[first]))
        return ManifoldCheck(
            False,
            f"edge {edge} runs the same way in faces {int(half_edge_face[first])} and "
            f"{int(half_edge_face[second])} (inconsistent orientation, a flipped face)",
        )

    # Vertex-manifold: walk around each vertex through its outgoing half-edges.
    # From outgoing h = (v -> w), the previous half-edge of its face is (u -> v);
    # its twin (v -> u) is the next outgoing half-edge around v. These steps form
    # one cycle per fan, so a manifold vertex has exactly one cycle.
    prev_corner = np.empty_like(indices)
    prev_corner[_next_corner(counts)] = np.arange(indices.size)
    twin_key = b[prev_corner] * key_base + a[prev_corner]
    step = order[np.searchsorted(sorted_directed, twin_key)]
    graph = scipy.sparse.coo_matrix(
        (np.ones(indices.size), (np.arange(indices.size), step)),
        shape=(indices.size, indices.size),
    )
    n_cycles, cycle = scipy.sparse.csgraph.connected_components(graph, directed=False)
    used_vertices = np.unique(a)
    if n_cycles != used_vertices.size:
        cycles_per_vertex = np.zeros(key_base, dtype=np.int64)
        first_half_edge_of_cycle = np.unique(cycle, return_index=True)[1]
        np.add.at(cycles_per_vertex, a[first_half_edge_of_cycle], 1)
        vertex = int(np.flatnonzero(cycles_per_vertex > 1)[0])
        return ManifoldCheck(
            False,
            f"vertex {vertex} is non-manifold: its faces form "
            f"{int(cycles_per_vertex[vertex])} separate fans",
        )
    return ManifoldCheck(True)


def closed_mesh_volume(points, triangles) -> float:
    """Signed volume enclosed by a closed triangle mesh (divergence theorem).

    points    : (m, 3) float, stage units
    triangles : (t, 3) int, consistently oriented (e.g. from triangulate_faces)
    returns   : volume in stage units^3; positive when faces wind counter-clockwise
                seen from outside (outward normals), negative when inside-out.
    Only meaningful for closed meshes (see is_closed_manifold).
    """
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    triangles = np.asarray(triangles, dtype=np.int64).reshape(-1, 3)
    if triangles.size == 0:
        return 0.0
    # The sum is translation invariant for closed meshes; centring keeps the
    # per-triangle terms small so they do not cancel in floating point.
    centred = points - points[np.unique(triangles)].mean(axis=0)
    p0, p1, p2 = (centred[triangles[:, i]] for i in range(3))
    return float(np.einsum("ij,ij->", p0, np.cross(p1, p2)) / 6.0)


def edge_length_ratios(rest_points, points, edges) -> np.ndarray:
    """Current length over rest length of each edge (1 = unstretched).

    rest_points : (m, 3) float, stage units
    points      : (m, 3) float, same topology, stage units
    edges       : (e, 2) int
    returns     : (e,) float64; nan where the rest length is zero
    """
    rest_points = np.asarray(rest_points, dtype=np.float64).reshape(-1, 3)
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    edges = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
    rest = np.linalg.norm(rest_points[edges[:, 1]] - rest_points[edges[:, 0]], axis=1)
    now = np.linalg.norm(points[edges[:, 1]] - points[edges[:, 0]], axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(rest > 0.0, now / np.where(rest > 0.0, rest, 1.0), np.nan)


def face_dihedral_angles(points, triangles) -> tuple[np.ndarray, np.ndarray]:
    """Angles between the unit normals of the two faces of each edge of a triangle mesh.

    points (m, 3), triangles (t, 3). Returns (pairs (e, 2) int64, the two faces of each edge
    that has exactly two, angles (e,) degrees in [0, 180]; 0 where the faces are coplanar).
    Faces of zero area count as normal 0 (angle 90).
    """
    points = np.asarray(points, dtype=np.float64)
    triangles = np.asarray(triangles, dtype=np.int64).reshape(-1, 3)
    p = points[triangles]
    cross = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    length = np.linalg.norm(cross, axis=1, keepdims=True)
    normals = np.divide(cross, length, out=np.zeros_like(cross), where=length > 0)
    half = np.concatenate([triangles[:, [0, 1]], triangles[:, [1, 2]], triangles[:, [2, 0]]])
    face = np.tile(np.arange(len(triangles)), 3)
    key = np.sort(half, axis=1)
    order = np.lexsort((key[:, 1], key[:, 0]))
    key, face = key[order], face[order]
    start = np.r_[True, np.any(key[1:] != key[:-1], axis=1)]
    group = np.cumsum(start) - 1
    size = np.bincount(group)
    first = np.flatnonzero(start)
    two = first[size == 2]
    pairs = np.stack([face[two], face[two + 1]], axis=1)
    cosine = np.clip(np.einsum("ij,ij->i", normals[pairs[:, 0]], normals[pairs[:, 1]]), -1.0, 1.0)
    return pairs, np.degrees(np.arccos(cosine))


def vertex_normals(points, triangles) -> np.ndarray:
    """Area-weighted unit vertex normals.

    points    : (m, 3) float, stage units
    triangles : (t, 3) int (polygons: use triangulate_faces first; a fan's
                triangle areas sum to the polygon's, so weighting is unchanged)
    returns   : (m, 3) float64 unit vectors following the winding (right hand);
                zero for points no triangle uses or whose triangles cancel
    """
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    triangles = np.asarray(triangles, dtype=np.int64).reshape(-1, 3)
    p0, p1, p2 = (points[triangles[:, i]] for i in range(3))
    # |cross| is twice the area, so summing raw cross products weights by area.
    face_normals = np.cross(p1 - p0, p2 - p0)
    m = points.shape[0]
    corners = triangles.reshape(-1)
    normals = np.empty((m, 3))
    for axis in range(3):
        normals[:, axis] = np.bincount(
            corners, weights=np.repeat(face_normals[:, axis], 3), minlength=m
        )
    length = np.linalg.norm(normals, axis=1, keepdims=True)
    return np.divide(normals, length, out=np.zeros_like(normals), where=length > 0.0)


def vertex_triangles(triangles, n_points: int) -> tuple[np.ndarray, np.ndarray]:
    """The triangles around each vertex as CSR: (ptr (m + 1,) int32 (narrow_offsets), triangle
    (3t,) int32), vertex v's in triangle[ptr[v]:ptr[v + 1]], in increasing triangle order
    (vertex_normals' summation order, so vertex_normal_at sums as it does)."""
    triangles = checked_indices(triangles, n_points, "triangles").reshape(-1, 3)
    ptr, around = _vertex_triangles(triangles, int(n_points))
    return narrow_offsets(ptr), around


def narrow_offsets(ptr: np.ndarray) -> np.ndarray:
    """A CSR table's row starts as int32 where its last one fits (int64 beyond): the tables a
    skin's evaluator holds all through a bake are 1.9 MB smaller each at 490k vertices, and
    the compiled kernels read either alike."""
    return ptr.astype(np.int32) if ptr.dtype != np.int32 and (ptr.size == 0 or ptr[-1] < 2**31) else ptr


@numba.njit(cache=True, nogil=True)
def corner_row_starts(triangles, n, per_corner):
    """Row starts (n + 1,) int64 of a per-vertex CSR table holding ``per_corner`` entries for
    each triangle corner at the vertex: the counting pass of a counting sort of the corners."""
    ptr = np.zeros(n + 1, dtype=np.int64)
    for f in range(triangles.shape[0]):
        for c in range(3):
            ptr[triangles[f, c] + 1] += per_corner
    for v in range(n):
        ptr[v + 1] += ptr[v]
    return ptr


@numba.njit(cache=True, nogil=True)
def _vertex_triangles(triangles, n):
    """vertex_triangles by a counting sort (no (3t,) int64 argsort temporaries: 47 MB on a
    979k-triangle skin)."""
    t = triangles.shape[0]
    ptr = corner_row_starts(triangles, n, 1)
    fill = ptr[:n].copy()
    around = np.empty(3 * t, dtype=np.int32)
    for f in range(t):
        for c in range(3):
            v = triangles[f, c]
            around[fill[v]] = f
            fill[v] += 1
    return ptr, around


@numba.njit(cache=True, nogil=True)
def sort_csr_rows(indptr, values):
    """Sort each row values[indptr[r]:indptr[r + 1]] in place, increasing (insertion sort:
    mesh adjacency rows are short, and often sorted already)."""
    for r in range(indptr.shape[0] - 1):
        start, stop = indptr[r], indptr[r + 1]
        for k in range(start + 1, stop):
            value = values[k]
            m = k - 1
            while m >= start and values[m] > value:
                values[m + 1] = values[m]
                m -= 1
            values[m + 1] = value


def checked_indices(indices, n: int, what: str) -> np.ndarray:
    """indices as int64 (the caller's array when it is one already), checked to lie in [0, n):
    the compiled builders index with them unchecked."""
    indices = np.ascontiguousarray(indices, dtype=np.int64)
    if indices.size and (indices.min() < 0 or indices.max() >= n):
        raise ValueError(f"{what} must index the {n} points")
    return indices


@numba.njit(cache=True, nogil=True, inline="always")
def triangle_cross(points, i0, i1, i2):
    """(x, y, z) of (p1 - p0) x (p2 - p0) for the triangle (i0, i1, i2), in np.cross's operation
    order (so compiled kernels built on it match their numpy references bit for bit)."""
    ax = points[i1, 0] - points[i0, 0]
    ay = points[i1, 1] - points[i0, 1]
    az = points[i1, 2] - points[i0, 2]
    bx = points[i2, 0] - points[i0, 0]
    by = points[i2, 1] - points[i0, 1]
    bz = points[i2, 2] - points[i0, 2]
    return ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx


@numba.njit(cache=True, nogil=True)
def vertex_normal_at(v, points, ptr, around, triangles):
    """Area-weighted unit normal (nx, ny, nz) of vertex v (vertex_triangles' ptr, around), for
    compiled kernels that need it at a few vertices; (0, 0, 0) where its triangles cancel."""
    nx = 0.0
    ny = 0.0
    nz = 0.0
    for k in range(ptr[v], ptr[v + 1]):
        f = around[k]
        cx, cy, cz = triangle_cross(points, triangles[f, 0], triangles[f, 1], triangles[f, 2])
        nx += cx
        ny += cy
        nz += cz
    length = np.sqrt(nx * nx + ny * ny + nz * nz)
    if length > 0.0:
        return nx / length, ny / length, nz / length
    return 0.0, 0.0, 0.0


def mesh_extent(points) -> np.ndarray:
    """Axis-aligned bounds as USD's ``extent`` attribute stores them.

    points  : (m, 3) float, m >= 1, stage units
    returns : (2, 3) float64, [min corner, max corner]
    """
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if points.shape[0] == 0:
        raise ValueError("mesh_extent needs at least one point")
    return np.stack([points.min(axis=0), points.max(axis=0)])
