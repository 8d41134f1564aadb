"""Relaxing a mesh over an iso-surface, and Delta-Mush smoothing of a deformed mesh.

Two ways of spreading a deformation evenly over a mesh without changing what
it means:

``relax_on_level``  moves vertices of a mesh that lies on a muscle's
    iso-surface f = T tangentially toward their neighbours' mean and projects
    them back onto f = T. A preview mesh rebuilt from rest parameters folds on
    the inside of a bent chain and stretches across the outside; relaxing it
    lets it cover the true surface again, so its mesh volume measures the
    muscle's true volume (constant topology kept).

``DeltaMush``  (Mancewicz et al. 2014) smooths a deformed mesh and adds back
    each vertex's rest detail in a frame of the smoothed mesh. It is exact at
    rest and under rigid motion, and removes the spikes and one-ring tears that
    skinning leaves where weights change fast.

Plain numpy / scipy; no USD.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse

from .meshes import vertex_normals
from .parameterize import project_to_level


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


def relax_on_level(shape, points: np.ndarray, operator: scipy.sparse.csr_matrix, *, iterations: int = 4,
                   project_iterations: int = 3) -> np.ndarray:
    """(v, 3) points of a mesh on ``shape``'s iso-surface, relaxed tangentially and re-projected.

    operator: umbrella_operator of the mesh. Each iteration moves every vertex
    toward its neighbours' mean, minus the component along the field gradient
    (so the surface is not shrunk), then projects onto f = T.
    """
    x = np.array(points, dtype=np.float64)
    for _ in range(iterations):
        _, gradient = shape.field_and_gradient(x)
        norm = np.linalg.norm(gradient, axis=1, keepdims=True)
        normal = np.divide(gradient, norm, out=np.zeros_like(gradient), where=norm > 0)
        move = operator @ x - x
        move -= np.sum(move * normal, axis=1, keepdims=True) * normal
        x = project_to_level(shape, x + move, shape.threshold, iterations=project_iterations)
    return x


class DeltaMush:
    """Delta-Mush smoothing of one mesh: rest detail carried in frames of the smoothed mesh.

    rest_points (n, 3), triangles (t, 3); iterations of the umbrella operator
    with step 0.5. ``apply(points)`` returns (n, 3); apply(rest_points) is
    rest_points to rounding.
    """

    def __init__(self, rest_points: np.ndarray, triangles: np.ndarray, iterations: int):
        self.triangles = np.asarray(triangles, dtype=np.int64)
        self.iterations = int(iterations)
        rest = np.asarray(rest_points, dtype=np.float64)
        self.operator = umbrella_operator(len(rest), self.triangles)
        # one neighbour per vertex gives the tangent direction of its frame
        first = np.full(len(rest), -1, dtype=np.int64)
        for a, b in ((0, 1), (1, 2), (2, 0)):
            unset = first[self.triangles[:, a]] < 0
            first[self.triangles[unset, a]] = self.triangles[unset, b]
        self.neighbour = np.where(first >= 0, first, np.arange(len(rest)))
        smooth = self._smooth(rest)
        self.delta = np.einsum("nij,nj->ni", self._frames(smooth), rest - smooth)

    def _smooth(self, points: np.ndarray) -> np.ndarray:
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

    def apply(self, points: np.ndarray) -> np.ndarray:
        smooth = self._smooth(np.asarray(points, dtype=np.float64))
        return smooth + np.einsum("nij,ni->nj", self._frames(smooth), self.delta)
