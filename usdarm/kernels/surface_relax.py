"""Untangling a muscle preview mesh where its deformation folded it (issue 3).

A preview mesh is polygonized once at rest and, at every frame, each vertex is
rebuilt from its rest parameters on the deformed muscle and projected onto
f = T (volume.move_preview). Where the muscle bends hard (a chain at the elbow,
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

Measured on the sample (every 2nd frame, worst preview-mesh volume drift from
rest; 10 iterations, 3 rings): brachioradialis -1.60 % -> -0.56 %, deltoid
-1.39 % -> -0.25 %, pectoralis -0.26 % -> -0.14 % at their worst frames.
A rest-relative variant (pulling each vertex toward its rest umbrella offset
in a local frame) drifted: in a fold the frame's tangent, taken from a
neighbour, flips with the fold.

Plain numpy; the field comes from the shape (kernels.muscles). No USD.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse

from .meshes import vertex_normals
from .parameterize import project_to_level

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


def _smooth01(u: np.ndarray) -> np.ndarray:
    u = np.clip(u, 0.0, 1.0)
    return u * u * (3.0 - 2.0 * u)


def _face_shape(points: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(cosine of each face's normal with the mean of its vertices' normals, face area * 2)."""
    a, b, c = points[faces[:, 0]], points[faces[:, 1]], points[faces[:, 2]]
    cross = np.cross(b - a, c - a)
    normals = vertex_normals(points, faces)
    around = normals[faces[:, 0]] + normals[faces[:, 1]] + normals[faces[:, 2]]
    return np.einsum("ij,ij->i", _unit(cross), _unit(around)), np.linalg.norm(cross, axis=1)


class FoldRelax:
    """Relaxes the folded parts of one preview mesh (module doc).

    rest_points (v, 3) and faces (f, 3) of the rest preview. ``apply(shape, points)`` takes the
    preview rebuilt and projected on ``shape`` and returns (v, 3), a new array.
    """

    def __init__(self, rest_points: np.ndarray, faces: np.ndarray):
        self.faces = np.asarray(faces, dtype=np.int64)
        rest = np.asarray(rest_points, dtype=np.float64)
        self.n_points = len(rest)
        self.rest_cosine, self.rest_area = _face_shape(rest, self.faces)
        self.judged = self.rest_area > SLIVER_FRACTION * np.median(self.rest_area)
        edges = np.concatenate([self.faces[:, [0, 1]], self.faces[:, [1, 2]], self.faces[:, [2, 0]]])
        edges = np.unique(np.sort(edges, axis=1), axis=0)
        self.edges = np.concatenate([edges, edges[:, ::-1]])  # both directions, for the rings
        adjacency = scipy.sparse.coo_matrix(
            (np.ones(len(self.edges)), (self.edges[:, 0], self.edges[:, 1])), shape=(len(rest), len(rest))
        ).tocsr()
        degree = np.asarray(adjacency.sum(axis=1)).reshape(-1)
        self.mean = (scipy.sparse.diags(np.divide(1.0, degree, out=np.zeros_like(degree), where=degree > 0))
                     @ adjacency).tocsr()

    def weights(self, points: np.ndarray) -> np.ndarray:
        """(v,) weight in [0, 1] of each vertex: how distorted its faces are, spread RINGS rings."""
        cosine, area = _face_shape(points, self.faces)
        turned = _smooth01((self.rest_cosine - cosine - COSINE_ALLOWANCE) / COSINE_RAMP)
        ratio = np.abs(np.log(np.maximum(area, 1e-300) / np.maximum(self.rest_area, 1e-300)))
        resized = _smooth01((ratio - np.log(AREA_ALLOWANCE)) / np.log(2.0))
        distortion = np.where(self.judged, np.maximum(turned, resized), 0.0)
        weight = np.zeros(self.n_points)
        for k in range(3):
            np.maximum.at(weight, self.faces[:, k], distortion)
        for _ in range(RINGS):
            spread = weight.copy()
            np.maximum.at(spread, self.edges[:, 0], RING_DECAY * weight[self.edges[:, 1]])
            weight = spread
        return weight

    def apply(self, shape, points: np.ndarray, iterations: int | None = None) -> np.ndarray:
        iterations = ITERATIONS if iterations is None else iterations
        x = np.array(points, dtype=np.float64)
        weight = self.weights(x)
        active = np.flatnonzero(weight > 0.0)
        if active.size == 0 or iterations <= 0:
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
