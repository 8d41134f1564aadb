"""Delta-Mush smoothing of a deformed skin mesh.

(Relaxing muscle preview meshes over their iso-surface lives in surface_relax.py.)

``DeltaMush``  (Mancewicz et al. 2014) smooths a deformed mesh and adds back
    each vertex's rest detail in a frame of the smoothed mesh. It is exact at
    rest and under rigid motion, and removes the spikes and one-ring tears that
    skinning leaves where weights change fast.

numpy / scipy, and numba for DeltaMush's per-frame work; no USD.
"""

from __future__ import annotations

import numba
import numpy as np
import scipy.sparse

from .meshes import vertex_normal_at, vertex_normals, vertex_triangles


def umbrella_operator(n_points: int, triangles: np.ndarray, step: float = 0.5) -> scipy.sparse.csr_matrix:
    """(n, n) sparse (1 - step) I + step * (mean of edge neighbours), from (t, 3) triangles."""
    tri = np.asarray(triangles, dtype=np.int64)
    i = np.concatenate([tri[:, 0], tri[:, 1], tri[:, 2], tri[:, 1], tri[:, 2], tri[:, 0]])
    j = np.concatenate([tri[:, 1], tri[:, 2], tri[:, 0], tri[:, 0], tri[:, 1], tri[:, 2]])
    adjacency = scipy.sparse.coo_matrix((np.ones(i.size), (i, j)), shape=(n_points, n_points)).tocsr()
    adjacency.data[:] = 1.0  # each undirected edge once, however many faces share it
    degree = np.asarray(adjacency.sum(axis=1)).reshape(-1)
    inverse = np.divide(1.0, degree, out=np.zeros_like(degree), where=degree > 0)
    keep = np.where(degree > 0, 1.0 - step, 1.0)
    return (scipy.sparse.diags(keep) + scipy.sparse.diags(step * inverse) @ adjacency).tocsr()


#: A 4x4 skinning transform counts as rigid for DeltaMush's restriction when its 3x3 part is
#: orthonormal to this (|R R^T - I| entrywise) with a positive determinant and its last column
#: is (0, 0, 0, 1): Delta-Mush of a region it moves is then the region moved, to about this
#: times the rest detail's size. Skinning transforms from float32 animation data (UsdSkel's
#: quaternions) are orthonormal to ~3e-8 only; the bake writes float32 points (2^-24 relative).
RIGID_TOLERANCE = 1e-6


def rigid_transforms(xforms: np.ndarray) -> np.ndarray:
    """(J,) bool: which of the (J, 4, 4) row-vector transforms are a rotation and a translation
    (RIGID_TOLERANCE)."""
    xforms = np.asarray(xforms, dtype=np.float64).reshape(-1, 4, 4)
    rotation = xforms[:, :3, :3]
    gram = np.einsum("jik,jlk->jil", rotation, rotation)
    orthonormal = np.abs(gram - np.eye(3)).max(axis=(1, 2), initial=0.0) <= RIGID_TOLERANCE
    last = np.abs(xforms[:, :3, 3]).max(axis=1, initial=0.0) <= RIGID_TOLERANCE
    last &= np.abs(xforms[:, 3, 3] - 1.0) <= RIGID_TOLERANCE
    return orthonormal & last & (np.linalg.det(rotation) > 0.0)


class DeltaMush:
    """Delta-Mush smoothing of one mesh: rest detail carried in frames of the smoothed mesh.

    rest_points (n, 3), triangles (t, 3); iterations of the umbrella operator
    with step 0.5. ``apply(points)`` returns (n, 3); apply(rest_points) is
    rest_points to rounding.

    rigid_joint (n,) int, optional: per vertex the joint that moves it rigidly this bake (its
    one skinning influence, weight exactly 1, and no muscle binding), -1 where none does. A
    vertex whose (iterations + 1)-ring is moved by one rigid transform comes out of Delta-Mush
    as it went in, up to rounding (the umbrella operator's rows sum to 1, and the frames turn
    with the motion), so ``apply`` returns those vertices unchanged and computes only the
    others (``affected``); the smoothing then runs on the rows whose values reach them
    (within 2 (iterations + 1) rings of a non-rigid vertex, fewer each iteration). The result
    on the affected vertices is bitwise the unrestricted one.

    The per-frame work is compiled (numba): the smoothing runs over the operator's CSR rows in
    scipy's order (bitwise equal to ``operator @ x`` repeated), the frames and the detail in
    one pass per vertex; every output row is a function of the input alone, so the result does
    not depend on the number of threads. ``apply_reference`` is the plain numpy/scipy
    computation the tests compare with.
    """

    def __init__(self, rest_points: np.ndarray, triangles: np.ndarray, iterations: int, *,
                 rigid_joint: np.ndarray | None = None):
        self.triangles = np.asarray(triangles, dtype=np.int64)
        self.iterations = int(iterations)
        rest = np.asarray(rest_points, dtype=np.float64)
        n = len(rest)
        self.operator = umbrella_operator(n, self.triangles)
        # one neighbour per vertex gives the tangent direction of its frame
        first = np.full(n, -1, dtype=np.int64)
        for a, b in ((0, 1), (1, 2), (2, 0)):
            unset = first[self.triangles[:, a]] < 0
            first[self.triangles[unset, a]] = self.triangles[unset, b]
        self.neighbour = np.where(first >= 0, first, np.arange(n))
        op = self.operator
        self._indptr = np.ascontiguousarray(op.indptr, dtype=np.int64)
        self._indices = np.ascontiguousarray(op.indices, dtype=np.int32)
        self._data = np.ascontiguousarray(op.data, dtype=np.float64)
        # faces around each vertex, in increasing face order (vertex_normals' summation order)
        self._face_ptr, self._faces = vertex_triangles(self.triangles, n)
        self._all = self.affected = np.arange(n, dtype=np.int64)
        # ring distance of each vertex from the non-rigid ones (0 everywhere: no restriction)
        self._everywhere = self._distance = np.zeros(n, dtype=np.int32)
        self._reach = 2 * (self.iterations + 1)
        self._rigid_joints = np.zeros(0, dtype=np.int64)
        if rigid_joint is not None:
            self._restrict(np.asarray(rigid_joint, dtype=np.int64).reshape(-1))
        smooth = self._smooth_reference(rest)
        frames = self._frames(smooth)
        self.delta = np.ascontiguousarray(np.einsum("nij,nj->ni", frames, rest - smooth))

    def _restrict(self, rigid_joint: np.ndarray) -> None:
        """Affected vertices and the smoothing's active rows from the rigid joint per vertex."""
        n = len(self.neighbour)
        if rigid_joint.shape != (n,):
            raise ValueError(f"rigid_joint must be ({n},), got {rigid_joint.shape}")
        adjacency = self.operator.tocoo()
        rows, cols = adjacency.row, adjacency.col
        off = rows != cols
        rows, cols = rows[off], cols[off]
        seed = rigid_joint < 0
        # an edge between vertices moved by different joints: both ends are no rigid region's
        seed[rows[rigid_joint[rows] != rigid_joint[cols]]] = True
        # ring distance from the seeds, up to reach = 2 (iterations + 1): the output of a vertex
        # depends on the input within iterations + 1 rings; the smoothing's iteration i
        # (0-based) must be exact within iterations - i + 1 rings of the affected vertices, i.e.
        # on the rows within reach - 1 - i rings of the seeds (_smooth_rows)
        distance = _ring_distance(self._indptr, self._indices, seed, self._reach)
        self.affected = np.flatnonzero(distance <= self.iterations + 1).astype(np.int64)
        self._distance = distance.astype(np.int32)
        self._rigid_joints = np.unique(rigid_joint[rigid_joint >= 0])

    # reference: plain numpy / scipy over the whole mesh -------------------------------------

    def _smooth_reference(self, points: np.ndarray) -> np.ndarray:
        x = points
        for _ in range(self.iterations):
            x = self.operator @ x
        return x

    def _frames(self, smooth: np.ndarray) -> np.ndarray:
        normal = vertex_normals(smooth, self.triangles)
        tangent = smooth[self.neighbour] - smooth
        tangent -= np.sum(tangent * normal, axis=1, keepdims=True) * normal
        length = np.linalg.norm(tangent, axis=1, keepdims=True)
        tangent = np.divide(tangent, length, out=np.zeros_like(tangent), where=length > 0)
        return np.stack([tangent, np.cross(normal, tangent), normal], axis=1)  # rows t, b, n

    def apply_reference(self, points: np.ndarray) -> np.ndarray:
        """apply() by the plain numpy / scipy computation over every vertex (no restriction)."""
        smooth = self._smooth_reference(np.asarray(points, dtype=np.float64))
        return smooth + np.einsum("nij,ni->nj", self._frames(smooth), self.delta)

    # compiled --------------------------------------------------------------------------------

    def apply(self, points: np.ndarray, skinning_xforms: np.ndarray | None = None) -> np.ndarray:
        """(n, 3) relaxed points.

        skinning_xforms (J, 4, 4): this frame's skinning transforms in the order of the
        rigid_joint indices. With them (and rigid_joint given at construction), the vertices
        outside ``affected`` are returned unchanged when every joint that moves a rigid region
        is rigid this frame (rotation and translation, RIGID_TOLERANCE); without them, or when
        one is not, every vertex is relaxed.
        """
        x = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 3)
        if x.shape[0] != len(self.neighbour):
            raise ValueError(f"points must be ({len(self.neighbour)}, 3), got {x.shape}")
        distance, affected = self._everywhere, self._all
        if self._rigid_joints.size and skinning_xforms is not None:
            xforms = np.asarray(skinning_xforms, dtype=np.float64)
            if xforms.shape[0] > self._rigid_joints.max() and rigid_transforms(xforms[self._rigid_joints]).all():
                distance, affected = self._distance, self.affected
        out = x.copy()
        if self.iterations == 0:
            smooth = x
        else:
            a = np.empty_like(x)
            b = np.empty_like(x) if self.iterations > 1 else a
            smooth = _smooth_rows(self._indptr, self._indices, self._data, x, self.iterations, distance,
                                  self._reach, a, b)
        _mush_frames(smooth, self.triangles, self._face_ptr, self._faces, self.neighbour, self.delta,
                     affected, out)
        return out


@numba.njit(cache=True, nogil=True)
def _ring_distance(indptr, indices, seed, reach):
    """Ring (edge-hop) distance of every vertex to the nearest seed, reach + 1 beyond reach."""
    n = seed.shape[0]
    distance = np.full(n, reach + 1, np.int64)
    front = np.empty(n, np.int64)
    count = 0
    for v in range(n):
        if seed[v]:
            distance[v] = 0
            front[count] = v
            count += 1
    head = 0
    while head < count:
        v = front[head]
        head += 1
        d = distance[v] + 1
        if d > reach:
            continue
        for jj in range(indptr[v], indptr[v + 1]):
            u = indices[jj]
            if distance[u] > d:
                distance[u] = d
                front[count] = u
                count += 1
    return distance


@numba.njit(cache=True, nogil=True)
def _smooth_rows(indptr, indices, data, x, iterations, distance, reach, a, b):
    """``iterations`` products with the CSR operator; iteration i updates only the rows with
    distance <= reach - 1 - i (the others are never read again). Each row sums its entries in
    CSR order from 0, as scipy's csr_matvecs does, so the values are bitwise those of
    operator @ x."""
    n = x.shape[0]
    source = x
    target = a
    for it in range(iterations):
        if it > 0:
            source = target
            target = b if it % 2 == 1 else a
        limit = reach - 1 - it
        for r in range(n):
            if distance[r] > limit:
                continue
            s0 = 0.0
            s1 = 0.0
            s2 = 0.0
            for jj in range(indptr[r], indptr[r + 1]):
                c = indices[jj]
                w = data[jj]
                s0 += w * source[c, 0]
                s1 += w * source[c, 1]
                s2 += w * source[c, 2]
            target[r, 0] = s0
            target[r, 1] = s1
            target[r, 2] = s2
    return target


@numba.njit(cache=True, nogil=True)
def _mush_frames(smooth, triangles, face_ptr, faces, neighbour, delta, affected, out):
    """out[v] = smooth[v] + frame(v)^T delta[v] for the affected vertices: the area-weighted
    normal of the smoothed mesh (faces in increasing order), the tangent toward the vertex's
    frame neighbour with its normal part removed, and their cross product."""
    for q in range(affected.shape[0]):
        v = affected[q]
        nx, ny, nz = vertex_normal_at(v, smooth, face_ptr, faces, triangles)
        u = neighbour[v]
        tx = smooth[u, 0] - smooth[v, 0]
        ty = smooth[u, 1] - smooth[v, 1]
        tz = smooth[u, 2] - smooth[v, 2]
        d = tx * nx + ty * ny + tz * nz
        tx -= d * nx
        ty -= d * ny
        tz -= d * nz
        length = np.sqrt(tx * tx + ty * ty + tz * tz)
        if length > 0.0:
            tx, ty, tz = tx / length, ty / length, tz / length
        else:
            tx = ty = tz = 0.0
        bx = ny * tz - nz * ty
        by = nz * tx - nx * tz
        bz = nx * ty - ny * tx
        d0, d1, d2 = delta[v, 0], delta[v, 1], delta[v, 2]
        out[v, 0] = smooth[v, 0] + (d0 * tx + d1 * bx + d2 * nx)
        out[v, 1] = smooth[v, 1] + (d0 * ty + d1 * by + d2 * ny)
        out[v, 2] = smooth[v, 2] + (d0 * tz + d1 * bz + d2 * nz)
