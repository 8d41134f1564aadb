"""A regular grid over a muscle's pose coordinates, and multilinear interpolation on it.

A muscle's state (its volume-holding radius scale, its preview points) is a function of its
insertion joint's transform relative to its origin joint, D = M_i M_o^-1 (a rigid (4, 4)
transform, row vectors). ``pose_coordinates`` gives D six coordinates: the rotation vector of
its rotation (radians) and the displacement of a pivot point under D over the muscle's length,
so both halves are dimensionless and of a size (with the pivot at the centre of a hinge the
muscle spans, a hinge's poses have no displacement: one axis). A set of poses (the range of motion a
stage authors) spans a subspace of those six; ``PoseGrid`` keeps its principal axes (at most
MAX_AXES), puts a regular grid over the poses' range along each (at least two nodes per axis),
and answers, for any pose, the nodes of its grid cell and their multilinear weights, or None
when the pose lies off the subspace or outside the range (the caller then computes the state
exactly). No USD.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

__all__ = ["MAX_AXES", "PoseGrid", "add_quantized", "pose_coordinates", "relative_from_coordinates",
           "rotation_vector"]

#: Principal axes of the poses a grid spans at most (2^MAX_AXES nodes per interpolation).
MAX_AXES = 3
#: A principal axis along which the poses' extent is below this (coordinate units) is dropped,
#: and a pose this far off the kept axes is still on them: joint rotations authored in float
#: (quaternions to ~1e-7) compound to ~1e-6 over the few joints a muscle spans.
FLAT_EXTENT = 1e-5


def rotation_vector(rotation: np.ndarray) -> np.ndarray:
    """Rotation vector (3,) radians of a (3, 3) rotation in row-vector convention (v' = v @ R),
    the axis times the angle in [0, pi]: from the skew part (sin) and the trace (cos), and near
    pi, where the skew part vanishes, the axis from the diagonal."""
    m = np.asarray(rotation, dtype=np.float64).T  # column convention
    skew = 0.5 * np.array([m[2, 1] - m[1, 2], m[0, 2] - m[2, 0], m[1, 0] - m[0, 1]])  # sin(angle) axis
    cosine = 0.5 * (np.trace(m) - 1.0)
    sine = float(np.linalg.norm(skew))
    angle = float(np.arctan2(sine, cosine))
    if sine == 0.0 and cosine > 0.0:
        return np.zeros(3)
    if cosine > -0.9:
        return skew * (angle / sine)
    # near pi: axis from the symmetric part, axis axis^T = (m + m^T) / 2 - cos I over (1 - cos)
    outer = (0.5 * (m + m.T) - cosine * np.eye(3)) / (1.0 - cosine)
    j = int(np.argmax(np.diag(outer)))
    axis = outer[j] / np.sqrt(outer[j, j])
    if axis @ skew < 0.0:
        axis = -axis
    return axis * angle


def _rotation_matrix(vector: np.ndarray) -> np.ndarray:
    """(3, 3) row-vector rotation of a rotation vector (Rodrigues)."""
    vector = np.asarray(vector, dtype=np.float64)
    angle = float(np.linalg.norm(vector))
    if angle == 0.0:
        return np.eye(3)
    k = vector / angle
    cross = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    column = np.eye(3) + np.sin(angle) * cross + (1.0 - np.cos(angle)) * (cross @ cross)
    return column.T


def pose_coordinates(relative: np.ndarray, pivot: np.ndarray, length: float) -> np.ndarray:
    """(6,) coordinates of a relative transform D (4, 4): its rotation vector, then
    (pivot D - pivot) / length (pivot (3,) a point, length > 0)."""
    moved = pivot @ relative[:3, :3] + relative[3, :3]
    return np.concatenate([rotation_vector(relative[:3, :3]), (moved - pivot) / length])


def relative_from_coordinates(q: np.ndarray, pivot: np.ndarray, length: float) -> np.ndarray:
    """The rigid D (4, 4) of pose_coordinates q (6,): its inverse."""
    rotation = _rotation_matrix(q[:3])
    out = np.eye(4)
    out[:3, :3] = rotation
    out[3, :3] = pivot + q[3:] * length - pivot @ rotation
    return out


@dataclass(eq=False)
class PoseGrid:
    """A regular grid over the principal axes of a set of pose coordinates.

    center (6,), axes (k, 6) orthonormal rows, low (k,) and counts (k,) int (>= 2) with
    step (k,): node j along axis a lies at low[a] + j step[a]. residual: the largest distance
    (coordinate units) off the axes' subspace a pose may have to be interpolated.
    """

    center: np.ndarray
    axes: np.ndarray
    low: np.ndarray
    step: np.ndarray
    counts: np.ndarray
    residual: float

    @classmethod
    def covering(cls, coordinates: np.ndarray, spacing: float, max_nodes: int,
                 residual: float = FLAT_EXTENT) -> "PoseGrid | None":
        """The grid over poses (n, 6): their principal axes with an extent above FLAT_EXTENT (at
        most MAX_AXES; poses off them by more than ``residual`` are not covered), nodes about
        ``spacing`` apart along each, widened uniformly until there are at most ``max_nodes``.
        None when the poses need more than MAX_AXES axes."""
        coordinates = np.asarray(coordinates, dtype=np.float64).reshape(-1, 6)
        center = coordinates.mean(axis=0)
        _, _, vt = np.linalg.svd(coordinates - center, full_matrices=False)
        z = (coordinates - center) @ vt.T
        extent = np.ptp(z, axis=0)
        keep = extent > FLAT_EXTENT
        if keep.sum() > MAX_AXES:
            off = np.linalg.norm(z[:, MAX_AXES:], axis=1).max()
            if off > residual:
                return None
            keep[MAX_AXES:] = False
        axes = vt[keep]
        z = z[:, keep]
        low, high = z.min(axis=0), z.max(axis=0)
        spacing = float(spacing)
        while True:
            counts = np.maximum(2, np.ceil((high - low) / spacing).astype(np.int64) + 1)
            if int(np.prod(counts)) <= max_nodes or len(counts) == 0:
                break
            spacing *= 1.25
        step = np.where(counts > 1, (high - low) / np.maximum(counts - 1, 1), 0.0)
        step = np.where(step > 0.0, step, 1.0)  # a one-pose axis: any step (its extent is 0)
        return cls(center, axes, low, step, counts, float(residual))

    @property
    def nodes(self) -> int:
        return int(np.prod(self.counts))

    def node_coordinates(self) -> np.ndarray:
        """(nodes, 6) pose coordinates of every node, C order over the axes."""
        if len(self.counts) == 0:
            return self.center[None].copy()
        index = np.stack(np.unravel_index(np.arange(self.nodes), tuple(self.counts)), axis=1)
        return self.center + (self.low + index * self.step) @ self.axes

    def cell(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        """(node numbers (2^k,), weights (2^k,)) of pose coordinates q (6,), multilinear in the
        grid cell holding q's projection; None off the subspace or outside the grid's range."""
        d = np.asarray(q, dtype=np.float64) - self.center
        z = self.axes @ d
        if np.linalg.norm(d - z @ self.axes.reshape(-1, 6)) > self.residual:
            return None
        top = self.counts - 1
        # the range's ends in coordinate units, with the residual's slack: an end pose moved by
        # rounding (the Evaluator's quantized D, ~1e-12) lies outside an axis whose step is
        # 0.002 by 1e-9 of a cell, and is still that pose
        if np.any(z < self.low - self.residual) or np.any(z > self.low + top * self.step + self.residual):
            return None
        u = np.clip((z - self.low) / self.step, 0.0, top)
        base = np.minimum(np.floor(u).astype(np.int64), top - 1)
        frac = u - base
        k = len(self.counts)
        if k == 0:  # the poses never move: one node
            return np.zeros(1, dtype=np.int64), np.ones(1)
        corners = np.stack(np.unravel_index(np.arange(2**k), (2,) * k), axis=1)  # (2^k, k)
        weights = np.prod(np.where(corners == 1, frac, 1.0 - frac), axis=1)
        nodes = np.ravel_multi_index(tuple((base + corners).T), tuple(self.counts))
        return nodes, weights


def add_quantized(points: np.ndarray, steps: np.ndarray, nodes: np.ndarray, weights: np.ndarray,
                  scale: float) -> None:
    """points (v, 3) float64 += the sum over a cell's nodes of weight * float32(steps[node] * scale),
    in place: node values stored as integer steps (nodes, v, 3) of ``scale``, dequantized to float32
    and blended in one pass, without the per-node float copies numpy makes. Nodes of weight 0 are
    skipped. The same numbers, element by element and node by node, as
    ``points += weight * (steps[node] * scale).astype(np.float32)`` for each node of non-zero weight."""
    _add_quantized(points, np.ascontiguousarray(steps), np.asarray(nodes, dtype=np.int64),
                   np.asarray(weights, dtype=np.float64), float(scale))


@numba.njit(cache=True, nogil=True)
def _add_quantized(points, steps, nodes, weights, scale):
    for k in range(nodes.shape[0]):
        weight = weights[k]
        if weight == 0.0:
            continue
        node = steps[nodes[k]]
        for i in range(points.shape[0]):
            for c in range(3):
                points[i, c] += weight * np.float64(np.float32(node[i, c] * scale))
