"""Untangling a muscle preview mesh where its deformation folded it.

A preview mesh is polygonized once at rest and, at every frame, each vertex is
rebuilt from its rest parameters on the deformed muscle and projected onto
f = T (preview.move_preview). Where the muscle bends hard (a chain at the elbow,
a sheet squeezed at 90 degrees of abduction) the rebuilt vertices bunch up and
fold over each other on the inside of the bend and span the outside with long
chords, so the mesh's volume misses the true volume by 1-2 % although every
vertex lies on the true surface.

``FoldRelax`` finds the faces whose shape changed from rest -- a face normal
turned against its vertices' normals, or an area grown or shrunk more than 3x
-- and gives each vertex a weight in [0, 1] that rises smoothly with that
distortion and spreads a few rings. Only weighted vertices move: tangentially
(the component along the field gradient is removed) toward the mean of their
neighbours, then back onto f = T. At rest and under rigid motion no face is
distorted, so the mesh is returned unchanged, bit for bit; the weights grow
continuously with the pose, so the relaxed mesh moves continuously in time.

On the sample's 49 frames this keeps every muscle's preview within 1 % of its rest volume
(worst: the brachialis, -0.92 %, whose pleat at frames 18-24 the steps slide but do not
remove; without it the brachioradialis drifts -1.60 %). Pulling each vertex toward its rest
umbrella offset in a local frame instead drifts: in a fold the frame's tangent, taken from a
neighbour, flips with the fold.

The per-face measures, the ring spreading and the whole relaxation loop are compiled (numba;
the loop specialized per primitive kind like project_to_level). The loop evaluates the field
twice per vertex and iteration -- the projection's start and its accepted step, whose gradient
is the next iteration's tangent plane -- and never forms a sparse product.
``apply(..., compiled=False)`` is the array version (three field evaluations per iteration),
the reference the compiled one is tested against (tests/kernels/test_fold_relax.py: equal to
rounding). No USD.
"""

from __future__ import annotations

import numba
import numpy as np
import scipy.sparse

from .fields import field_function, smooth_step
from .meshes import triangle_cross, unique_edges, vertex_normals
from .parameterize import packed_field, point_projector, project_to_level
from .primitives import specialized
from .tolerances import AREA_FLOOR, GRADIENT_EPS, PROJECT_HALVINGS, PROJECT_MAX_STEP, PROJECT_RESIDUAL

#: Iterations (each SUBSTEPS tangential umbrella steps and one projection), the step size, rings the weight spreads over
#: (each ring keeps RING_DECAY of the weight), and Newton steps back onto f = T per iteration.
ITERATIONS = 10
SUBSTEPS = 4
STEP = 0.5
RINGS = 3
RING_DECAY = 0.7
PROJECT_ITERATIONS = 1
#: A face counts as distorted when its normal's cosine with its vertices' mean normal dropped
#: by more than COSINE_ALLOWANCE from rest (fully at + COSINE_RAMP), or its area changed by
#: more than AREA_ALLOWANCE times (fully at AREA_ALLOWANCE * 2). Faces smaller than
#: SLIVER_FRACTION of the median rest area (marching-cubes slivers, whose normals are noise)
#: are not judged.
COSINE_ALLOWANCE = 0.3
COSINE_RAMP = 0.5
AREA_ALLOWANCE = 3.0
SLIVER_FRACTION = 0.2


def _unit(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v, axis=1, keepdims=True)
    return np.divide(v, n, out=np.zeros_like(v), where=n > 0)


def _face_shape_reference(points: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(cosine of each face's normal with the mean of its vertices' normals, face area * 2):
    the array version _face_shape is tested against."""
    a, b, c = points[faces[:, 0]], points[faces[:, 1]], points[faces[:, 2]]
    cross = np.cross(b - a, c - a)
    normals = vertex_normals(points, faces)
    around = normals[faces[:, 0]] + normals[faces[:, 1]] + normals[faces[:, 2]]
    return np.einsum("ij,ij->i", _unit(cross), _unit(around)), np.linalg.norm(cross, axis=1)


@numba.njit(cache=True, nogil=True)
def _face_vectors(points, faces):
    """(unit face normals (f, 3), unit sums of their vertices' unit area-weighted normals (f, 3),
    |cross| (f,)), with numpy's operation order (np.cross, bincount, norm), so bit for bit what
    _face_shape_reference computes before its einsum."""
    nf = faces.shape[0]
    cross = np.empty((nf, 3))
    normals = np.zeros((points.shape[0], 3))
    for f in range(nf):
        cross[f, 0], cross[f, 1], cross[f, 2] = triangle_cross(points, faces[f, 0], faces[f, 1], faces[f, 2])
    for f in range(nf):  # bincount's order: corners in face order
        for k in range(3):
            v = faces[f, k]
            normals[v, 0] += cross[f, 0]
            normals[v, 1] += cross[f, 1]
            normals[v, 2] += cross[f, 2]
    for v in range(normals.shape[0]):
        length = np.sqrt(normals[v, 0] * normals[v, 0] + normals[v, 1] * normals[v, 1]
                         + normals[v, 2] * normals[v, 2])
        if length > 0.0:
            normals[v, 0] /= length
            normals[v, 1] /= length
            normals[v, 2] /= length
        else:
            normals[v, 0] = normals[v, 1] = normals[v, 2] = 0.0
    unit_cross = np.zeros((nf, 3))
    unit_around = np.zeros((nf, 3))
    area = np.empty(nf)
    for f in range(nf):
        a, b, c = faces[f, 0], faces[f, 1], faces[f, 2]
        length = np.sqrt(cross[f, 0] * cross[f, 0] + cross[f, 1] * cross[f, 1] + cross[f, 2] * cross[f, 2])
        area[f] = length
        if length > 0.0:
            for k in range(3):
                unit_cross[f, k] = cross[f, k] / length
        s0 = normals[a, 0] + normals[b, 0] + normals[c, 0]
        s1 = normals[a, 1] + normals[b, 1] + normals[c, 1]
        s2 = normals[a, 2] + normals[b, 2] + normals[c, 2]
        length = np.sqrt(s0 * s0 + s1 * s1 + s2 * s2)
        if length > 0.0:
            unit_around[f, 0] = s0 / length
            unit_around[f, 1] = s1 / length
            unit_around[f, 2] = s2 / length
    return unit_cross, unit_around, area


def _face_shape(points: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(cosine of each face's normal with the mean of its vertices' normals, face area * 2)."""
    unit_cross, unit_around, area = _face_vectors(points, faces)
    # the dot product stays numpy's einsum (its summation order is its own)
    return np.einsum("ij,ij->i", unit_cross, unit_around), area


@numba.njit(cache=True, nogil=True)
def _spread(faces, distortion, edges, n_points, rings, decay):
    """Each vertex's largest distortion of its faces, then ``rings`` times the largest of its
    own and decay x its neighbours' (np.maximum.at's results exactly)."""
    weight = np.zeros(n_points)
    for f in range(faces.shape[0]):
        d = distortion[f]
        for k in range(3):
            v = faces[f, k]
            if d > weight[v]:
                weight[v] = d
    spread = np.empty(n_points)
    for _ in range(rings):
        spread[:] = weight
        for e in range(edges.shape[0]):
            d = decay * weight[edges[e, 1]]
            if d > spread[edges[e, 0]]:
                spread[edges[e, 0]] = d
        weight[:] = spread
    return weight


def _relax_impl(
    x, active, indptr, indices, data, step, iterations, substeps, project_iterations, threshold,
    max_step, scale, residual_tol, gradient_eps, halvings, geometry, support, centers, reach2, code,
):
    """FoldRelax.apply's loop over the active vertices, in place on x (v, 3). Each iteration:
    ``substeps`` Jacobi umbrella steps (mean of the neighbours by the CSR rows indptr, indices,
    data) in the tangent planes of the gradient, then one damped Newton step of
    project_to_level back onto f = threshold, whose last field evaluation gives the next
    iteration's gradient (project_iterations Newton steps). Compiled per primitive kind by primitives.specialized."""
    n = active.shape[0]
    normal = np.zeros((n, 3))
    moved_to = np.empty((n, 3))
    for a in range(n):
        i = active[a]
        _, gx, gy, gz = field_at(  # noqa: F821  (bound by specialized)
            x[i, 0], x[i, 1], x[i, 2], geometry, support, centers, reach2, code, True
        )
        length = np.sqrt(gx * gx + gy * gy + gz * gz)
        if length > 0.0:
            normal[a, 0], normal[a, 1], normal[a, 2] = gx / length, gy / length, gz / length
    for _ in range(iterations):
        for _ in range(substeps):
            for a in range(n):
                i = active[a]
                m0 = m1 = m2 = 0.0
                for p in range(indptr[i], indptr[i + 1]):
                    j = indices[p]
                    m0 += data[p] * x[j, 0]
                    m1 += data[p] * x[j, 1]
                    m2 += data[p] * x[j, 2]
                s = step[a]
                d0 = s * (m0 - x[i, 0])
                d1 = s * (m1 - x[i, 1])
                d2 = s * (m2 - x[i, 2])
                along = d0 * normal[a, 0] + d1 * normal[a, 1] + d2 * normal[a, 2]
                moved_to[a, 0] = x[i, 0] + (d0 - along * normal[a, 0])
                moved_to[a, 1] = x[i, 1] + (d1 - along * normal[a, 1])
                moved_to[a, 2] = x[i, 2] + (d2 - along * normal[a, 2])
            for a in range(n):
                i = active[a]
                x[i, 0], x[i, 1], x[i, 2] = moved_to[a, 0], moved_to[a, 1], moved_to[a, 2]
        for a in range(n):  # project_to_level(..., project_iterations), keeping the last gradient
            i = active[a]
            px, py, pz, _, gx, gy, gz = project_point(  # noqa: F821  (bound by specialized)
                x[i, 0], x[i, 1], x[i, 2], threshold, project_iterations, max_step, scale, residual_tol,
                gradient_eps, halvings, geometry, support, centers, reach2, code,
            )
            x[i, 0], x[i, 1], x[i, 2] = px, py, pz
            length = np.sqrt(gx * gx + gy * gy + gz * gz)
            if length > 0.0:
                normal[a, 0], normal[a, 1], normal[a, 2] = gx / length, gy / length, gz / length
            else:
                normal[a, 0] = normal[a, 1] = normal[a, 2] = 0.0


class FoldRelax:
    """Relaxes the folded parts of one preview mesh (module doc).

    rest_points (v, 3) and faces (f, 3) of the rest preview. ``apply(shape, points)`` takes the
    preview rebuilt and projected on ``shape`` and returns (v, 3), a new array.
    """

    def __init__(self, rest_points: np.ndarray, faces: np.ndarray):
        self.faces = np.asarray(faces, dtype=np.int64)
        rest = np.asarray(rest_points, dtype=np.float64)
        self.n_points = len(rest)
        self.rest_cosine, self.rest_area = _face_shape_reference(rest, self.faces)
        self.judged = self.rest_area > SLIVER_FRACTION * np.median(self.rest_area)
        edges = unique_edges(np.full(len(self.faces), 3), self.faces.reshape(-1))
        self.edges = np.concatenate([edges, edges[:, ::-1]])  # both directions, for the rings
        adjacency = scipy.sparse.coo_matrix(
            (np.ones(len(self.edges)), (self.edges[:, 0], self.edges[:, 1])), shape=(len(rest), len(rest))
        ).tocsr()
        degree = np.asarray(adjacency.sum(axis=1)).reshape(-1)
        self.mean = (scipy.sparse.diags(np.divide(1.0, degree, out=np.zeros_like(degree), where=degree > 0))
                     @ adjacency).tocsr()

    def weights(self, points: np.ndarray, *, compiled: bool = True) -> np.ndarray:
        """(v,) weight in [0, 1] of each vertex: how distorted its faces are, spread RINGS rings.
        ``compiled=False``: the array version (same numbers, bit for bit)."""
        face_shape = _face_shape if compiled else _face_shape_reference
        cosine, area = face_shape(np.ascontiguousarray(points, dtype=np.float64), self.faces)
        turned = smooth_step((self.rest_cosine - cosine - COSINE_ALLOWANCE) / COSINE_RAMP)
        ratio = np.abs(np.log(np.maximum(area, AREA_FLOOR) / np.maximum(self.rest_area, AREA_FLOOR)))
        resized = smooth_step((ratio - np.log(AREA_ALLOWANCE)) / np.log(2.0))
        distortion = np.where(self.judged, np.maximum(turned, resized), 0.0)
        if compiled:
            return _spread(self.faces, distortion, self.edges, self.n_points, RINGS, RING_DECAY)
        weight = np.zeros(self.n_points)
        for k in range(3):
            np.maximum.at(weight, self.faces[:, k], distortion)
        for _ in range(RINGS):
            spread = weight.copy()
            np.maximum.at(spread, self.edges[:, 0], RING_DECAY * weight[self.edges[:, 1]])
            weight = spread
        return weight

    def apply(self, shape, points: np.ndarray, iterations: int | None = None, *,
              compiled: bool = True) -> np.ndarray:
        """The relaxed points (v, 3), a new array. ``compiled=False``: the array version (the
        same up to rounding: its tangent planes come from a separate gradient evaluation)."""
        iterations = ITERATIONS if iterations is None else iterations
        x = np.array(points, dtype=np.float64)
        weight = self.weights(x, compiled=compiled)
        active = np.flatnonzero(weight > 0.0)
        if active.size == 0 or iterations <= 0:
            return x
        if compiled:
            kind, geometry, support, centers, reach2 = packed_field(shape)
            scale = float(np.min(shape.support))
            specialized(_relax_impl, kind, project_point=point_projector(kind))(
                x, active, self.mean.indptr, self.mean.indices, self.mean.data,
                STEP * weight[active], int(iterations), SUBSTEPS, PROJECT_ITERATIONS, float(shape.threshold),
                PROJECT_MAX_STEP * scale, scale, PROJECT_RESIDUAL, GRADIENT_EPS, PROJECT_HALVINGS,
                geometry, support, centers, reach2, field_function(shape.field_function).code,
            )
            return x
        mean = self.mean[active]
        step = STEP * weight[active, None]
        for _ in range(iterations):
            # SUBSTEPS umbrella steps in the tangent planes of one gradient evaluation, then
            # back onto f = T: the field (the cost) is evaluated once per iteration, not per step
            _, gradient = shape.field_and_gradient(x[active])
            normal = _unit(gradient)
            for _ in range(SUBSTEPS):
                xa = x[active]
                move = step * (mean @ x - xa)
                move -= np.sum(move * normal, axis=1, keepdims=True) * normal
                x[active] = xa + move
            x[active] = project_to_level(shape, x[active], shape.threshold, iterations=PROJECT_ITERATIONS)
        return x
