"""The paper's face binding: UsdSkel joint weights from skin polygons bound to joints.

Min et al. 2000 §3.2 binds every skin polygon to one joint (the nearest by a
point/segment metric with a per-joint offset delta), and a vertex takes the
joints of its faces weighted by how many of its faces each joint holds. The
result is authored as standard UsdSkel ``jointIndices`` / ``jointWeights`` so any
viewer plays the global deformation (kernels/skinning.py skins with them).

Conventions (docs/CONTRACTS.md): points in stage units, float64 inside; joint
positions (J, 3) in the skin's bind space; ``parent`` (J,) int, -1 at a root.
No ``pxr`` here.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse

from .meshes import as_topology, face_centroids, unique_edges, vertex_adjacency

__all__ = [
    "bind_faces_to_joints",
    "dense_joint_weights",
    "face_joint_distances",
    "vertex_weights_from_faces",
]

# Rows of faces per block in face/joint distance matrices: bounds memory at
# roughly 16k x J x 8 bytes per temporary whatever the skin's size.
_FACE_BLOCK = 16384


# ------------------------------------------------------------------ face binding


def _bones(parent: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(parent joints, child joints) of every bone, grouped by parent then child."""
    children = np.flatnonzero(parent >= 0)
    parents = parent[children]
    order = np.lexsort((children, parents))
    return parents[order], children[order]


def _point_segment_distance(
    x: np.ndarray, start: np.ndarray, end: np.ndarray, to_start: np.ndarray, to_end: np.ndarray
) -> np.ndarray:
    """(f, B) distances from points x (f, 3) to segments [start, end] (B, 3).

    to_start, to_end : (f, B) point distances to the endpoints, reused where the
    projection clamps to an end so the result equals them exactly: a face whose
    nearest skeleton feature is a joint then ties exactly between that joint and
    its parent, and the tie rule (not rounding) decides.
    """
    axis = end - start
    length2 = np.einsum("ij,ij->i", axis, axis)
    rel = x[:, None, :] - start[None, :, :]
    along = np.einsum("fbi,bi->fb", rel, axis)
    # A zero-length bone (child at its parent) degenerates to the point distance.
    t = along / np.where(length2 > 0.0, length2, 1.0)
    inside = np.linalg.norm(rel - np.clip(t, 0.0, 1.0)[:, :, None] * axis[None, :, :], axis=2)
    return np.where(t <= 0.0, to_start, np.where(t >= 1.0, to_end, inside))


def face_joint_distances(centroids, joint_positions, parent, delta=None) -> np.ndarray:
    """The paper's distance d(f, v) from every face centroid to every joint.

    centroids       : (F, 3) float face centroids, stage units
    joint_positions : (J, 3) float, joints' bind positions in the skin's space
    parent          : (J,) int, parent joint index, -1 for a root
    delta           : (J,) float offsets added to the bone-segment term (stage
                      units; None = 0). Positive delta pushes faces off a joint's bones.
    returns         : (F, J) float64,
                      d(f, v) = min(|fc - v|, min over children c of
                                    min(|fc - c|, |fc - [v, c]| + delta(v)))
                      and |fc - v| for a leaf joint (no bone leaves it).
    A joint with several children has one segment per child (docs/DESIGN.md §2).
    """
    centroids = np.asarray(centroids, dtype=np.float64).reshape(-1, 3)
    joints = np.asarray(joint_positions, dtype=np.float64).reshape(-1, 3)
    parent = np.asarray(parent, dtype=np.int64).reshape(-1)
    n_joints = joints.shape[0]
    if parent.size != n_joints:
        raise ValueError(f"parent has {parent.size} entries for {n_joints} joints")
    if np.any(parent >= n_joints) or np.any(parent < -1):
        raise ValueError("parent entries must be -1 or a joint index")
    delta = np.zeros(n_joints) if delta is None else np.broadcast_to(
        np.asarray(delta, dtype=np.float64), (n_joints,)
    )
    bone_parent, bone_child = _bones(parent)
    # Bones grouped by parent: one minimum.reduceat per parent over its segments.
    has_children, group_start = np.unique(bone_parent, return_index=True)

    distances = np.empty((centroids.shape[0], n_joints))
    for lo in range(0, centroids.shape[0], _FACE_BLOCK):
        fc = centroids[lo : lo + _FACE_BLOCK]
        d = np.linalg.norm(fc[:, None, :] - joints[None, :, :], axis=2)
        if bone_child.size:
            segment = _point_segment_distance(
                fc, joints[bone_parent], joints[bone_child], d[:, bone_parent], d[:, bone_child]
            )
            per_bone = np.minimum(d[:, bone_child], segment + delta[bone_parent])
            per_parent = np.minimum.reduceat(per_bone, group_start, axis=1)
            d[:, has_children] = np.minimum(d[:, has_children], per_parent)
        distances[lo : lo + _FACE_BLOCK] = d
    return distances


def _joint_depths(parent: np.ndarray) -> np.ndarray:
    """(J,) number of ancestors of each joint (roots 0); rejects cycles."""
    if parent.size == 0:
        raise ValueError("a skeleton needs at least one joint")
    if np.any(parent >= parent.size) or np.any(parent < -1):
        raise ValueError("parent entries must be -1 or a joint index")
    depth = np.zeros(parent.size, dtype=np.int64)
    ancestor = parent.copy()
    for _ in range(parent.size + 1):
        climbing = ancestor >= 0
        if not climbing.any():
            return depth
        depth += climbing
        ancestor = np.where(climbing, parent[np.maximum(ancestor, 0)], -1)
    raise ValueError("parent array has a cycle")


def bind_faces_to_joints(
    points, face_vertex_counts, face_vertex_indices, joint_positions, parent, delta=None
) -> np.ndarray:
    """Bind every skin polygon to its nearest joint by the paper's metric (§3.2).

    points              : (m, 3) float, skin rest points, stage units
    face_vertex_counts  : (F,) int, any polygon size >= 1
    face_vertex_indices : (sum(counts),) int
    joint_positions     : (J, 3) float, joints' bind positions in the skin's space
    parent              : (J,) int, -1 for a root
    delta               : (J,) float per-joint offsets (stage units), or None
    returns             : (F,) int64 face_joint, argmin over joints of d(f, v)
                          (face_joint_distances). The centroid f_c is the mean of
                          the polygon's vertices.

    Ties go to the deeper joint (then the higher index). They are not rare: the
    term |f_c - child(v)| gives a parent exactly its child's point distance, so a
    face beyond a leaf (the hand past the wrist) ties between the leaf and its
    parent; the leaf is the joint it should follow.
    """
    parent = np.asarray(parent, dtype=np.int64).reshape(-1)
    centroids = face_centroids(points, face_vertex_counts, face_vertex_indices)
    # Columns from deepest to shallowest, so argmin's first-minimum rule breaks ties
    # towards depth.
    depth = _joint_depths(parent)
    preference = np.lexsort((-np.arange(parent.size), -depth))
    face_joint = np.empty(centroids.shape[0], dtype=np.int64)
    for lo in range(0, centroids.shape[0], _FACE_BLOCK):
        block = face_joint_distances(
            centroids[lo : lo + _FACE_BLOCK], joint_positions, parent, delta
        )
        face_joint[lo : lo + _FACE_BLOCK] = preference[np.argmin(block[:, preference], axis=1)]
    return face_joint


# ---------------------------------------------------------------- vertex weights


def _umbrella_operator(adjacency: scipy.sparse.csr_matrix, step: float) -> scipy.sparse.csr_matrix:
    """(1 - step) I + step D^-1 A; a point with no neighbours keeps its value."""
    degree = np.asarray(adjacency.sum(axis=1)).reshape(-1)
    inv_degree = np.divide(1.0, degree, out=np.zeros_like(degree), where=degree > 0)
    keep = 1.0 - step * (degree > 0)
    return (
        scipy.sparse.diags(keep) + scipy.sparse.diags(step * inv_degree) @ adjacency
    ).tocsr()


def vertex_weights_from_faces(
    n_points: int,
    face_vertex_counts,
    face_vertex_indices,
    face_joint,
    n_joints: int,
    max_influences: int = 4,
    smoothing_iterations: int = 0,
    *,
    smoothing_step: float = 0.5,
    fallback_joint: int = 0,
) -> tuple[np.ndarray, np.ndarray]:
    """Per-vertex UsdSkel influences from a per-face joint binding.

    n_points             : m, number of skin points
    face_vertex_counts   : (F,) int;  face_vertex_indices : (sum(counts),) int
    face_joint           : (F,) int, from bind_faces_to_joints
    n_joints             : J
    max_influences       : k, influences kept per vertex (the output width)
    smoothing_iterations : umbrella passes over mesh neighbours (polygon edges)
    smoothing_step       : each pass moves a vertex's weight vector this fraction
                           of the way to its neighbours' mean (0.5 cannot
                           oscillate on a checkerboard the way 1.0 can)
    fallback_joint       : joint of points no face uses, weight 1 (a zero weight
                           sum would send them to the origin under LBS)
    returns              : (joint_indices (m, k) int32, joint_weights (m, k) float32),
                           rows sorted by weight descending (ties: lower joint
                           first), summing to 1, padded with index 0 weight 0.

    The paper's rule: a vertex's weight for joint j is the fraction of its faces
    bound to j. That is nearly rigid (weights change only in the one ring at a
    binding seam), which tears an elbow at deep flexion; smoothing spreads the
    transition over more rings before the top k are kept.
    """
    counts, indices = as_topology(face_vertex_counts, face_vertex_indices)
    face_joint = np.asarray(face_joint, dtype=np.int64).reshape(-1)
    if face_joint.size != counts.size:
        raise ValueError(f"face_joint has {face_joint.size} entries for {counts.size} faces")
    if face_joint.size and (face_joint.min() < 0 or face_joint.max() >= n_joints):
        raise ValueError(f"face_joint entries must lie in [0, {n_joints})")
    if indices.size and indices.max() >= n_points:
        raise ValueError(f"face_vertex_indices refer past {n_points} points")
    if max_influences < 1:
        raise ValueError("max_influences must be >= 1")
    if not 0.0 < smoothing_step <= 1.0:
        raise ValueError("smoothing_step must lie in (0, 1]")

    corner_joint = np.repeat(face_joint, counts)
    face_counts = scipy.sparse.coo_matrix(
        (np.ones(indices.size), (indices, corner_joint)), shape=(n_points, n_joints)
    ).tocsr()
    faces_per_point = np.asarray(face_counts.sum(axis=1)).reshape(-1)
    orphan = faces_per_point == 0
    if np.any(orphan):
        orphans = np.flatnonzero(orphan)
        face_counts = face_counts + scipy.sparse.coo_matrix(
            (np.ones(orphans.size), (orphans, np.full(orphans.size, fallback_joint))),
            shape=(n_points, n_joints),
        ).tocsr()
        faces_per_point = np.where(orphan, 1.0, faces_per_point)
    weights = (scipy.sparse.diags(1.0 / faces_per_point) @ face_counts).tocsr()

    if smoothing_iterations > 0:
        edges = unique_edges(counts, indices)
        smooth = _umbrella_operator(vertex_adjacency(n_points, edges), smoothing_step)
        for _ in range(smoothing_iterations):
            weights = (smooth @ weights).tocsr()

    return _top_influences(weights, max_influences)


def _top_influences(weights: scipy.sparse.csr_matrix, k: int) -> tuple[np.ndarray, np.ndarray]:
    """Keep the k largest weights per row, renormalized, sorted, zero-padded."""
    coo = weights.tocoo()
    keep = coo.data > 0.0
    row, col, val = coo.row[keep].astype(np.int64), coo.col[keep].astype(np.int64), coo.data[keep]
    # Deterministic: by row, then weight descending, then joint index ascending.
    order = np.lexsort((col, -val, row))
    row, col, val = row[order], col[order], val[order]
    row_start = np.searchsorted(row, np.arange(weights.shape[0]))
    rank = np.arange(row.size) - row_start[row]
    top = rank < k
    row, col, val, rank = row[top], col[top], val[top], rank[top]

    joint_indices = np.zeros((weights.shape[0], k), dtype=np.int32)
    joint_weights = np.zeros((weights.shape[0], k), dtype=np.float64)
    joint_indices[row, rank] = col
    joint_weights[row, rank] = val
    total = joint_weights.sum(axis=1, keepdims=True)
    joint_weights /= np.where(total > 0.0, total, 1.0)
    return joint_indices, joint_weights.astype(np.float32)


def dense_joint_weights(joint_indices, joint_weights, n_joints: int) -> np.ndarray:
    """Scatter sparse influences into a dense per-vertex weight matrix.

    joint_indices : (n, k) int;  joint_weights : (n, k) float
    returns       : (n, J) float64, W[i, j] = sum of point i's weights on joint j
    """
    indices = np.asarray(joint_indices, dtype=np.int64)
    weights = np.asarray(joint_weights, dtype=np.float64)
    n = indices.shape[0]
    dense = np.zeros((n, n_joints))
    rows = np.repeat(np.arange(n), indices.shape[1])
    np.add.at(dense, (rows, indices.reshape(-1)), weights.reshape(-1))
    return dense
