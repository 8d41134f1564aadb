"""Delta-Mush smoothing of a deformed skin mesh.

(Relaxing muscle preview meshes over their iso-surface is fold_relax.py.)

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

from .meshes import (
    checked_indices,
    corner_row_starts,
    narrow_offsets,
    sort_csr_rows,
    vertex_normal_at,
    vertex_normals,
    vertex_triangles,
)
from .tolerances import RIGID_TOLERANCE


def umbrella_operator(n_points: int, triangles: np.ndarray, step: float = 0.5) -> scipy.sparse.csr_matrix:
    """(n, n) sparse (1 - step) I + step * (mean of edge neighbours), from (t, 3) triangles.

    Built directly as CSR (_umbrella_csr): the same matrix, entry for entry and bit for bit, as
    scipy's diags(keep) + diags(step / degree) @ adjacency from a COO of the 6t directed corner
    pairs, without that route's (6t,) int64 and float64 temporaries (about 280 MB at a million
    triangles)."""
    tri = checked_indices(triangles, n_points, "triangles").reshape(-1, 3)
    return _csr_matrix(*_umbrella_csr(tri, n_points, float(step)))


def _csr_matrix(indptr, indices, diagonal, off) -> scipy.sparse.csr_matrix:
    """The scipy matrix of _umbrella_csr's arrays: each entry diagonal[r] on the diagonal,
    off[r] elsewhere in row r."""
    n = len(indptr) - 1
    rows = np.repeat(np.arange(n, dtype=np.int32), np.diff(indptr))
    data = np.where(indices == rows, diagonal[rows], off[rows])
    if indptr.dtype != np.int32 and indptr[-1] < 2 ** 31:
        indptr = indptr.astype(np.int32)  # scipy's index type where it fits: no copies of its own
    return scipy.sparse.csr_matrix((data, indices, indptr), shape=(n, n))


@numba.njit(cache=True, nogil=True)
def _umbrella_csr(triangles, n, step):
    """umbrella_operator as (indptr, indices int32, diagonal (n,), off (n,)), the entries of
    row r being diagonal[r] on the diagonal and off[r] elsewhere (a row's off-diagonal entries
    all have one value: no (nnz,) float array to keep). Each row's distinct corner neighbours
    (a repeated corner in a degenerate triangle makes the vertex its own neighbour, as the
    COO's (v, v) pair does) and the diagonal, in scipy's order (below); off-diagonal
    step * (1 / degree), diagonal 1 - step (1 where the vertex has no neighbour) plus that
    where the vertex is its own neighbour; entries equal to 0 left out (as scipy's sum drops
    them)."""
    t = triangles.shape[0]
    ptr = corner_row_starts(triangles, n, 2)  # two neighbours per corner
    fill = ptr[:n].copy()
    raw = np.empty(6 * t, dtype=np.int32)
    for f in range(t):
        for c in range(3):
            v = triangles[f, c]
            raw[fill[v]] = triangles[f, (c + 1) % 3]
            raw[fill[v] + 1] = triangles[f, (c + 2) % 3]
            fill[v] += 2
    # each row sorted, then its distinct columns counted
    sort_csr_rows(ptr, raw)
    degree = np.zeros(n, dtype=np.int64)
    for v in range(n):
        start, stop = ptr[v], ptr[v + 1]
        for k in range(start, stop):
            if k == start or raw[k] != raw[k - 1]:
                degree[v] += 1
    # two passes over the rows: the first counts the entries, the second writes them (no
    # over-allocated arrays to trim)
    indptr = np.zeros(n + 1, dtype=np.int64)
    indices = np.empty(0, dtype=np.int32)
    diagonal = np.zeros(n)
    offs = np.zeros(n)
    for phase in range(2):
        if phase == 1:
            indices = np.empty(indptr[n], dtype=np.int32)
        w = 0
        for v in range(n):
            start, stop = ptr[v], ptr[v + 1]
            off = step * (1.0 / degree[v]) if degree[v] > 0 else 0.0
            keep = 1.0 - step if degree[v] > 0 else 1.0
            own = False  # the vertex among its own neighbours (a degenerate triangle)
            for k in range(start, stop):
                if raw[k] == v:
                    own = True
            # scipy's order, which the smoothing sums in: the diagonal first, before the
            # neighbours in increasing order, except in a row that has the vertex among its
            # neighbours, where the diagonal is in its sorted place
            offs[v] = off
            diagonal[v] = keep + off if own else keep
            if not own and keep != 0.0:
                if phase == 1:
                    indices[w] = v
                w += 1
            for k in range(start, stop):
                col = raw[k]
                if k > start and col == raw[k - 1]:
                    continue
                if (diagonal[v] if col == v else off) != 0.0:
                    if phase == 1:
                        indices[w] = col
                    w += 1
            indptr[v + 1] = w
    return indptr, indices, diagonal, offs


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
    on the affected vertices is bitwise the unrestricted one. vertex_faces, optional:
    meshes.vertex_triangles(triangles, n) when the caller has it (shared, not rebuilt).

    The per-frame work is compiled (numba): the smoothing runs over the operator's CSR rows in
    scipy's order (bitwise equal to ``operator @ x`` repeated), the frames and the detail in
    one pass per vertex; every output row is a function of the input alone, so the result does
    not depend on the number of threads. ``apply_reference`` is the plain numpy/scipy
    computation the tests compare with.
    """

    def __init__(self, rest_points: np.ndarray, triangles: np.ndarray, iterations: int, *,
                 rigid_joint: np.ndarray | None = None, vertex_faces: tuple | None = None):
        self.iterations = int(iterations)
        rest = np.ascontiguousarray(rest_points, dtype=np.float64).reshape(-1, 3)
        n = len(rest)
        self.triangles = checked_indices(triangles, n, "triangles").reshape(-1, 3)
        # the umbrella operator as CSR rows with one diagonal and one off-diagonal weight each
        # (``operator`` builds the scipy matrix when asked), umbrella_operator's default step
        self._indptr, self._indices, self._diagonal, self._off = _umbrella_csr(self.triangles, n, 0.5)
        self._indptr = narrow_offsets(self._indptr)
        # one neighbour per vertex gives the tangent direction of its frame
        self.neighbour = _frame_neighbours(self.triangles, n)
        # faces around each vertex, in increasing face order (vertex_normals' summation order)
        # (vertex_faces: the caller's meshes.vertex_triangles of these triangles, shared)
        self._face_ptr, self._faces = vertex_faces or vertex_triangles(self.triangles, n)
        self._all = self.affected = np.arange(n, dtype=np.int32)
        # ring distance of each vertex from the non-rigid ones (0 everywhere: no restriction)
        self._everywhere = self._distance = np.zeros(n, dtype=np.int32)
        self._reach = 2 * (self.iterations + 1)
        self._rigid_joints = np.zeros(0, dtype=np.int64)
        if rigid_joint is not None:
            self._restrict(np.asarray(rigid_joint, dtype=np.int64).reshape(-1))
        smooth = self._smooth(rest, self._everywhere)
        # the rest detail in the smoothed mesh's frames, a block of rows at a time: _frames'
        # values (compiled, bit for bit) without its whole-mesh temporaries
        self.delta = np.empty_like(rest)
        frames = np.empty((min(n, self._DELTA_BLOCK), 3, 3))
        for start in range(0, n, self._DELTA_BLOCK):
            stop = min(n, start + self._DELTA_BLOCK)
            block = frames[:stop - start]
            _frames_rows(smooth, self.triangles, self._face_ptr, self._faces, self.neighbour, start, block)
            np.einsum("nij,nj->ni", block, rest[start:stop] - smooth[start:stop], out=self.delta[start:stop])

    #: Rows per block of the rest detail's computation in __init__.
    _DELTA_BLOCK = 1 << 16

    def _restrict(self, rigid_joint: np.ndarray) -> None:
        """Affected vertices and the smoothing's active rows from the rigid joint per vertex."""
        n = len(self.neighbour)
        if rigid_joint.shape != (n,):
            raise ValueError(f"rigid_joint must be ({n},), got {rigid_joint.shape}")
        # seeds: the non-rigid vertices and both ends of an edge between vertices moved by
        # different joints (no rigid region's)
        seed = _restriction_seeds(self._indptr, self._indices, rigid_joint)
        # ring distance from the seeds, up to reach = 2 (iterations + 1): the output of a vertex
        # depends on the input within iterations + 1 rings; the smoothing's iteration i
        # (0-based) must be exact within iterations - i + 1 rings of the affected vertices, i.e.
        # on the rows within reach - 1 - i rings of the seeds (_smooth_rows)
        distance = _ring_distance(self._indptr, self._indices, seed, self._reach)
        self.affected = np.flatnonzero(distance <= self.iterations + 1).astype(np.int32)
        self._distance = distance.astype(np.int32)
        self._rigid_joints = np.unique(rigid_joint[rigid_joint >= 0])

    # reference: plain numpy / scipy over the whole mesh -------------------------------------

    @property
    def operator(self) -> scipy.sparse.csr_matrix:
        """The (n, n) umbrella operator (umbrella_operator's matrix), built on each call."""
        return _csr_matrix(self._indptr, self._indices, self._diagonal, self._off)

    def _smooth_reference(self, points: np.ndarray) -> np.ndarray:
        x = points
        operator = self.operator
        for _ in range(self.iterations):
            x = operator @ x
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

    def _smooth(self, x: np.ndarray, distance: np.ndarray) -> np.ndarray:
        """``iterations`` products with the operator (_smooth_rows), bitwise operator @ x's."""
        if self.iterations == 0:
            return x
        a = np.empty_like(x)
        b = np.empty_like(x) if self.iterations > 1 else a
        return _smooth_rows(self._indptr, self._indices, self._diagonal, self._off, x, self.iterations, distance,
                            self._reach, a, b)

    def apply(self, points: np.ndarray, skinning_xforms: np.ndarray | None = None, *,
              overwrite: bool = False) -> np.ndarray:
        """(n, 3) relaxed points.

        skinning_xforms (J, 4, 4): this frame's skinning transforms in the order of the
        rigid_joint indices. With them (and rigid_joint given at construction), the vertices
        outside ``affected`` are returned unchanged when every joint that moves a rigid region
        is rigid this frame (rotation and translation, RIGID_TOLERANCE); without them, or when
        one is not, every vertex is relaxed.
        overwrite: the result goes into ``points`` itself where it is a float64 C-contiguous
        array (a caller's own, which it gives up) and there are iterations, not into a copy:
        the same values, one (n, 3) array less at once (11 MB at 490k vertices, per frame in
        flight).
        """
        x = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 3)
        if x.shape[0] != len(self.neighbour):
            raise ValueError(f"points must be ({len(self.neighbour)}, 3), got {x.shape}")
        distance, affected = self._everywhere, self._all
        if self._rigid_joints.size and skinning_xforms is not None:
            xforms = np.asarray(skinning_xforms, dtype=np.float64)
            if xforms.shape[0] > self._rigid_joints.max() and rigid_transforms(xforms[self._rigid_joints]).all():
                distance, affected = self._distance, self.affected
        out = None if overwrite and self.iterations > 0 else x.copy()
        smooth = self._smooth(x, distance)
        if out is None:
            out = x  # the smoothing read x in its first product only: free to take the result
        _mush_frames(smooth, self.triangles, self._face_ptr, self._faces, self.neighbour, self.delta,
                     affected, out)
        return out


@numba.njit(cache=True, nogil=True)
def _frame_neighbours(triangles, n):
    """(n,) int32: the neighbour that gives each vertex's frame its tangent: the next corner of
    its triangle at corner 0, else at corner 1, else 2; within a pass the last triangle's (what
    a numpy fancy assignment of the pass writes); the vertex itself where none."""
    first = np.full(n, -1, dtype=np.int32)
    unset = np.empty(n, dtype=np.bool_)
    for a in range(3):
        for v in range(n):
            unset[v] = first[v] < 0
        for f in range(triangles.shape[0]):
            v = triangles[f, a]
            if unset[v]:
                first[v] = triangles[f, (a + 1) % 3]
    for v in range(n):
        if first[v] < 0:
            first[v] = v
    return first


@numba.njit(cache=True, nogil=True)
def _restriction_seeds(indptr, indices, rigid_joint):
    """(n,) bool: rigid_joint < 0, or an off-diagonal operator entry to a vertex with another
    rigid joint (the operator is symmetric in its pattern: each end is marked from its own row)."""
    n = rigid_joint.shape[0]
    seed = np.empty(n, dtype=np.bool_)
    for r in range(n):
        seed[r] = rigid_joint[r] < 0
        for jj in range(indptr[r], indptr[r + 1]):
            c = indices[jj]
            if c != r and rigid_joint[c] != rigid_joint[r]:
                seed[r] = True
    return seed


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
def _smooth_rows(indptr, indices, diagonal, off, x, iterations, distance, reach, a, b):
    """``iterations`` products with the CSR operator (entries diagonal[r] on the diagonal,
    off[r] elsewhere in row r: _umbrella_csr); iteration i updates only the rows with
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
            start, stop = indptr[r], indptr[r + 1]
            w = off[r]
            if start < stop and indices[start] == r:
                # the diagonal first (scipy's order but for degenerate rows): the other entries
                # all weigh off[r], with no per-entry test (a row's columns are distinct)
                d = diagonal[r]
                s0 += d * source[r, 0]
                s1 += d * source[r, 1]
                s2 += d * source[r, 2]
                start += 1
                for jj in range(start, stop):
                    c = indices[jj]
                    s0 += w * source[c, 0]
                    s1 += w * source[c, 1]
                    s2 += w * source[c, 2]
            else:
                for jj in range(start, stop):
                    c = indices[jj]
                    wc = diagonal[r] if c == r else w
                    s0 += wc * source[c, 0]
                    s1 += wc * source[c, 1]
                    s2 += wc * source[c, 2]
            target[r, 0] = s0
            target[r, 1] = s1
            target[r, 2] = s2
    return target


@numba.njit(cache=True, nogil=True, inline="always")
def _frame_at(v, smooth, triangles, face_ptr, faces, neighbour):
    """Vertex v's frame (tangent, bitangent, normal) in the smoothed mesh, nine floats: the
    area-weighted normal (faces in increasing order), the tangent toward the vertex's frame
    neighbour with its normal part removed, and their cross product (_frames' operations)."""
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
    return tx, ty, tz, bx, by, bz, nx, ny, nz


@numba.njit(cache=True, nogil=True)
def _frames_rows(smooth, triangles, face_ptr, faces, neighbour, start, out):
    """out[q] = the frame (rows t, b, n) of vertex start + q, for q < len(out)."""
    for q in range(out.shape[0]):
        tx, ty, tz, bx, by, bz, nx, ny, nz = _frame_at(start + q, smooth, triangles, face_ptr, faces, neighbour)
        out[q, 0, 0], out[q, 0, 1], out[q, 0, 2] = tx, ty, tz
        out[q, 1, 0], out[q, 1, 1], out[q, 1, 2] = bx, by, bz
        out[q, 2, 0], out[q, 2, 1], out[q, 2, 2] = nx, ny, nz


@numba.njit(cache=True, nogil=True)
def _mush_frames(smooth, triangles, face_ptr, faces, neighbour, delta, affected, out):
    """out[v] = smooth[v] + frame(v)^T delta[v] for the affected vertices (_frame_at)."""
    for q in range(affected.shape[0]):
        v = affected[q]
        tx, ty, tz, bx, by, bz, nx, ny, nz = _frame_at(v, smooth, triangles, face_ptr, faces, neighbour)
        d0, d1, d2 = delta[v, 0], delta[v, 1], delta[v, 2]
        out[v, 0] = smooth[v, 0] + (d0 * tx + d1 * bx + d2 * nx)
        out[v, 1] = smooth[v, 1] + (d0 * ty + d1 * by + d2 * ny)
        out[v, 2] = smooth[v, 2] + (d0 * tz + d1 * bz + d2 * nz)
