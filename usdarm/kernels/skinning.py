"""Skeleton-layer skinning: linear blend skinning as UsdSkel computes it.

``skin_points_lbs`` reproduces ``UsdSkel.SkinPointsLBS`` for the frames the
evaluator computes itself (``prepare_lbs`` once per skin, ``skin_prepared_lbs``
per frame); ``skin_normals_lbs`` its normals; ``displacement_smoothing`` the
rest-space averaging weights of the skin's local displacement. The weights
themselves come from the paper's face binding (kernels/joint_weights.py) or
from the stage.

Conventions (docs/CONTRACTS.md): points in stage units, float64 inside; 4x4
float64 matrices in USD's row-vector convention, p' = [p, 1] @ M (translation in
the last row). Skinning transforms are ``inverse(bind) @ joint skel-space``
transforms, as UsdSkel's ``ComputeSkinningTransforms`` returns them. No ``pxr``
here.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
import scipy.sparse

from .tolerances import NORMAL_MIN_LENGTH

try:  # numba is optional: the numpy path gives the same numbers, just slower.
    import numba
except ImportError:  # pragma: no cover - exercised only where numba is absent
    numba = None

__all__ = [
    "PreparedLbs",
    "displacement_smoothing",
    "kernel_weights",
    "prepare_lbs",
    "rigid_influence",
    "skin_normals_lbs",
    "skin_points_lbs",
    "skin_prepared_lbs",
]

# --------------------------------------------------------------------------- LBS


@dataclass(frozen=True, eq=False)
class PreparedLbs:
    """Frame-independent part of linear blend skinning, computed once per skin.

    bind_points   : (n, 3) float64, rest points already multiplied by geomBindTransform (the
                    points prepare_lbs was given where that changes no bit)
    joint_indices : (n, k) int32, all >= 0 (the caller's array where it is one)
    joint_weights : (n, k) float32 or float64, as authored (UsdSkel does not normalize them); the
                    caller's array where it is one: float32 weights are widened (exactly)
                    where they are used, not copied (a skin's evaluator holds them all
                    through a bake: a float64 copy is 15 MB at 490k vertices of 4 influences)
    min_joints    : number of skinning transforms a frame must supply (max index + 1)
    """

    bind_points: np.ndarray
    joint_indices: np.ndarray
    joint_weights: np.ndarray
    min_joints: int

    @cached_property
    def by_joint(self) -> "_InfluencesByJoint":
        """Influences regrouped per joint, for the numpy path (built on first use)."""
        return _group_by_joint(self)


@dataclass(frozen=True, eq=False)
class _InfluencesByJoint:
    """Non-zero influences sorted by joint, so a frame is one matrix product per joint.

    joints               : (J_used,) int64 joints carrying any weight
    starts               : (J_used + 1,) int64 slice bounds of each joint's rows
    weighted_homogeneous : (nnz, 4) float64, w * [p, 1] (blending is linear, so the
                           weight can be folded into the point once)
    point                : (nnz,) int64, the point each row belongs to
    """

    joints: np.ndarray
    starts: np.ndarray
    weighted_homogeneous: np.ndarray
    point: np.ndarray


def _transform_points(points: np.ndarray, matrix: np.ndarray) -> np.ndarray:
    """[p, 1] @ M with the homogeneous divide, as GfMatrix4d::Transform does."""
    # einsum, not matmul: threaded OpenBLAS on a tall (n, 3) @ (3, 3) product was
    # measured erratic here (1 to 100 ms for 200k points); einsum stays ~3 ms.
    out = np.einsum("ni,ij->nj", points, matrix[:3, :3]) + matrix[3, :3]
    if not np.array_equal(matrix[:3, 3], np.zeros(3)) or matrix[3, 3] != 1.0:
        w = np.einsum("ni,i->n", points, matrix[:3, 3]) + matrix[3, 3]
        # GfProject leaves a point with w == 0 undivided.
        out /= np.where(w != 0.0, w, 1.0)[:, None]
    return out


def _influences(n: int, joint_indices, joint_weights) -> tuple[np.ndarray, np.ndarray]:
    """(n, k) int32 indices and float32 or float64 weights; flat (n*k,) USD arrays are accepted."""
    indices = np.asarray(joint_indices)
    if indices.size and indices.dtype != np.int32:
        limits = np.iinfo(np.int32)
        if not limits.min <= indices.min() <= indices.max() <= limits.max:
            raise ValueError("joint indices must fit in 32 bits (UsdSkel's int)")
    # int32 as UsdSkel stores them: the caller's array, not a copy, where it is one already
    # (an int64 copy is 15 MB at 490k vertices of 4 influences, held all through a bake)
    indices = indices.astype(np.int32, copy=False)
    weights = np.asarray(joint_weights)
    if weights.dtype not in (np.float32, np.float64):
        weights = weights.astype(np.float64)
    if indices.size != weights.size:
        raise ValueError(
            f"jointIndices has {indices.size} entries but jointWeights has {weights.size}"
        )
    if n == 0:
        return np.zeros((0, 1), dtype=np.int32), np.zeros((0, 1))
    if indices.size % n:
        raise ValueError(f"{indices.size} influences do not divide among {n} points")
    # Contiguous (n, k) so the numba kernel compiles one specialization.
    return (
        np.ascontiguousarray(indices.reshape(n, -1)),
        np.ascontiguousarray(weights.reshape(n, -1)),
    )


def prepare_lbs(points, joint_indices, joint_weights, geom_bind=None) -> PreparedLbs:
    """Precompute what linear blend skinning does not need to redo per frame.

    points        : (n, 3) float, the skin's rest points, stage units
    joint_indices : (n, k) int (or flat (n*k,) as USD stores it with elementSize k)
    joint_weights : (n, k) float, same shape; used as authored, not normalized
    geom_bind     : (4, 4) float geomBindTransform, None for identity
    returns       : PreparedLbs for skin_prepared_lbs
    """
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    geom_bind = np.eye(4) if geom_bind is None else np.asarray(geom_bind, dtype=np.float64)
    if geom_bind.shape != (4, 4):
        raise ValueError(f"geom_bind must be (4, 4), got {geom_bind.shape}")
    indices, weights = _influences(points.shape[0], joint_indices, joint_weights)
    # UsdSkel rejects any out-of-range index, weighted or not; so do we (the upper
    # bound at skin time, once the number of joints is known).
    lowest = int(indices.min()) if indices.size else 0
    if lowest < 0:
        point = int(np.argwhere(indices < 0)[0, 0])
        raise ValueError(f"negative joint index {lowest} at point {point}")
    bind_points = _transform_points(points, geom_bind)
    if points.flags.c_contiguous and np.array_equal(bind_points.view(np.int64), points.view(np.int64)):
        # an identity geomBindTransform: the caller's points themselves, not a copy of them
        # (a skin's evaluator holds them all through a bake: 11 MB at 490k vertices)
        bind_points = points
    return PreparedLbs(
        bind_points=bind_points,
        joint_indices=indices,
        joint_weights=weights,
        min_joints=int(indices.max()) + 1 if indices.size else 0,
    )


def _group_by_joint(prepared: PreparedLbs) -> _InfluencesByJoint:
    flat_joint = prepared.joint_indices.reshape(-1)
    flat_weight = prepared.joint_weights.reshape(-1)
    nonzero = np.flatnonzero(flat_weight != 0.0)
    joint_of_nonzero = flat_joint[nonzero]
    # Joint ids are small: a stable sort on int16 is numpy's radix sort (much
    # faster than timsort on int64 for 10^6 entries).
    key = joint_of_nonzero.astype(np.int16) if prepared.min_joints <= 32767 else joint_of_nonzero
    order = nonzero[np.argsort(key, kind="stable")]
    per_joint = np.bincount(joint_of_nonzero, minlength=prepared.min_joints)
    joints = np.flatnonzero(per_joint)
    starts = np.concatenate([[0], np.cumsum(per_joint[joints])]).astype(np.int64)
    point = order // prepared.joint_indices.shape[1]
    weighted_homogeneous = np.empty((order.size, 4))
    weighted_homogeneous[:, :3] = prepared.bind_points[point]
    weighted_homogeneous[:, 3] = 1.0
    weighted_homogeneous *= flat_weight[order, None]
    return _InfluencesByJoint(
        joints=joints.astype(np.int64),
        starts=starts,
        weighted_homogeneous=weighted_homogeneous,
        point=point,
    )


def _affine_rows(skinning_xforms, min_joints: int) -> np.ndarray:
    """(J, 4, 3): the affine columns of each 4x4 (UsdSkel uses TransformAffine)."""
    xforms = np.asarray(skinning_xforms, dtype=np.float64)
    if xforms.ndim != 3 or xforms.shape[1:] != (4, 4):
        raise ValueError(f"skinning_xforms must be (J, 4, 4), got {xforms.shape}")
    if xforms.shape[0] < min_joints:
        raise ValueError(
            f"joint index {min_joints - 1} is out of range for {xforms.shape[0]} "
            "skinning transforms"
        )
    return np.ascontiguousarray(xforms[:, :, :3])


def _blend_numpy(prepared: PreparedLbs, affine: np.ndarray) -> np.ndarray:
    """sum_j w_j [p, 1] @ A_j: one (nnz_j, 4) @ (4, 3) product per joint, then a scatter-add."""
    grouped = prepared.by_joint
    n = prepared.bind_points.shape[0]
    contributions = np.empty((grouped.point.size, 3))
    for slot, joint in enumerate(grouped.joints):
        lo, hi = grouped.starts[slot], grouped.starts[slot + 1]
        # einsum rather than BLAS matmul for the same reason as in _transform_points.
        rows = slice(lo, hi)
        np.einsum(
            "ni,ij->nj", grouped.weighted_homogeneous[rows], affine[joint], out=contributions[rows]
        )
    out = np.empty((n, 3))
    for axis in range(3):
        out[:, axis] = np.bincount(grouped.point, weights=contributions[:, axis], minlength=n)
    return out


if numba is not None:

    @numba.njit(cache=True, nogil=True, inline="always")
    def _blend_point(i, bind_points, joint_indices, joint_weights, affine):
        """Skinned point i, sum_c w_c [p, 1] @ A_j (stage units): one pass over its influences,
        like UsdSkel's inner loop, zero weights skipped."""
        x = bind_points[i, 0]
        y = bind_points[i, 1]
        z = bind_points[i, 2]
        ox = 0.0
        oy = 0.0
        oz = 0.0
        for c in range(joint_indices.shape[1]):
            w = joint_weights[i, c]
            if w != 0.0:
                j = joint_indices[i, c]
                ox += w * (x * affine[j, 0, 0] + y * affine[j, 1, 0] + z * affine[j, 2, 0] + affine[j, 3, 0])
                oy += w * (x * affine[j, 0, 1] + y * affine[j, 1, 1] + z * affine[j, 2, 1] + affine[j, 3, 1])
                oz += w * (x * affine[j, 0, 2] + y * affine[j, 1, 2] + z * affine[j, 2, 2] + affine[j, 3, 2])
        return ox, oy, oz

    @numba.njit(cache=True, nogil=True)
    def _blend_numba_kernel(bind_points, joint_indices, joint_weights, affine, out):
        """out (n, 3) = _blend_point of every point, one thread."""
        for i in range(joint_indices.shape[0]):
            out[i, 0], out[i, 1], out[i, 2] = _blend_point(i, bind_points, joint_indices, joint_weights, affine)

    @numba.njit(cache=True, nogil=True, parallel=True)
    def _blend_numba_parallel(bind_points, joint_indices, joint_weights, affine, out):
        """_blend_numba_kernel with the points spread over the cores (each point's sum is the same)."""
        for i in numba.prange(joint_indices.shape[0]):
            out[i, 0], out[i, 1], out[i, 2] = _blend_point(i, bind_points, joint_indices, joint_weights, affine)


#: From this many points on, the numba backend skins them on all cores (1.6x on the sample's
#: 29,670 points with 2; below, starting the threads costs more than it saves).
PARALLEL_POINTS = 16384


def _blend(prepared: PreparedLbs, affine: np.ndarray, backend: str) -> np.ndarray:
    if backend not in ("auto", "numpy", "numba"):
        raise ValueError(f"backend must be 'auto', 'numpy' or 'numba', got {backend!r}")
    if backend == "numba" and numba is None:
        raise ValueError("backend 'numba' requested but numba is not installed")
    if backend == "numpy" or numba is None:
        return _blend_numpy(prepared, affine)
    out = np.empty_like(prepared.bind_points)
    kernel = _blend_numba_parallel if len(out) >= PARALLEL_POINTS else _blend_numba_kernel
    kernel(prepared.bind_points, prepared.joint_indices, prepared.joint_weights, affine, out)
    return out


def rigid_influence(joint_indices, joint_weights) -> np.ndarray:
    """(n,) int64: per point the one joint that moves it rigidly under LBS (one weight exactly 1,
    every other exactly 0: its skinned point is that joint's transform of it, bitwise), -1
    where the point blends joints. joint_indices / weights (n, k), as PreparedLbs holds them."""
    indices = np.asarray(joint_indices, dtype=np.int64)
    weights = np.asarray(joint_weights, dtype=np.float64)
    if indices.ndim != 2 or weights.shape != indices.shape:
        raise ValueError(f"joint_indices and joint_weights must be (n, k) alike, got {indices.shape}, {weights.shape}")
    one = (weights == 1.0).sum(axis=1) == 1
    one &= (weights == 0.0).sum(axis=1) == weights.shape[1] - 1
    best = np.argmax(weights, axis=1) if weights.shape[1] else np.zeros(len(weights), dtype=np.int64)
    joint = indices[np.arange(len(indices)), best] if weights.shape[1] else np.full(len(weights), -1)
    return np.where(one, joint, -1).astype(np.int64)


def skin_prepared_lbs(
    prepared: PreparedLbs, skinning_xforms, *, backend: str = "auto"
) -> np.ndarray:
    """Linear blend skinning of prepared points for one frame.

    prepared        : PreparedLbs from prepare_lbs
    skinning_xforms : (J, 4, 4) float, inverse bind @ current skel-space transform
                      per joint, row-vector convention; only the affine part is used
    backend         : "auto" (numba when installed), "numpy" or "numba"; same numbers
    returns         : (n, 3) float64 skinned points, stage units (skeleton space)
    """
    affine = _affine_rows(skinning_xforms, prepared.min_joints)
    return _blend(prepared, affine, backend)


def skin_points_lbs(
    points, joint_indices, joint_weights, skinning_xforms, geom_bind=None, *, backend: str = "auto"
) -> np.ndarray:
    """Linear blend skinning exactly as ``UsdSkel.SkinPointsLBS`` computes it.

    points          : (n, 3) float, rest points, stage units
    joint_indices   : (n, k) int (or flat (n*k,)); every index must be < J
    joint_weights   : (n, k) float; used as authored: UsdSkel does not normalize at
                      skinning time, so weights summing to s scale the result by s
    skinning_xforms : (J, 4, 4) float, inverse bind @ skel-space transform per joint
    geom_bind       : (4, 4) float geomBindTransform (None = identity), applied
                      first with the homogeneous divide, as Gf's Transform does
    returns         : (n, 3) float64, p' = sum_j w_j [p @ G, 1] @ S_j

    UsdSkel computes in float32; this computes in float64, so results agree to
    float32 rounding (about 1e-7 of the coordinates' magnitude). For many frames
    of one skin, call prepare_lbs once and skin_prepared_lbs per frame.
    """
    prepared = prepare_lbs(points, joint_indices, joint_weights, geom_bind)
    return skin_prepared_lbs(prepared, skinning_xforms, backend=backend)


def _normal_matrices(xforms: np.ndarray) -> np.ndarray:
    """Inverse-transpose of the upper 3x3 (normals co-vary with row-vector points)."""
    return np.swapaxes(np.linalg.inv(xforms[..., :3, :3]), -1, -2)


def skin_normals_lbs(
    normals, joint_indices, joint_weights, skinning_xforms, geom_bind=None, *, backend: str = "auto"
) -> np.ndarray:
    """Skin vertex normals as ``UsdSkelSkinningQuery.ComputeSkinnedNormals`` does.

    normals         : (n, 3) float, rest normals (vertex interpolation)
    joint_indices   : (n, k) int;   joint_weights : (n, k) float
    skinning_xforms : (J, 4, 4) float, the same transforms as for the points
    geom_bind       : (4, 4) float or None
    returns         : (n, 3) float64 unit normals (zero stays zero)

    Each normal goes through the inverse-transpose of geomBind's 3x3, then the
    weighted sum of the joints' inverse-transposed 3x3s, then is renormalized;
    this is ``UsdSkel.SkinNormalsLBS`` fed the matrices the skinning query builds.
    """
    normals = np.asarray(normals, dtype=np.float64).reshape(-1, 3)
    geom_bind = np.eye(4) if geom_bind is None else np.asarray(geom_bind, dtype=np.float64)
    xforms = np.asarray(skinning_xforms, dtype=np.float64)
    if xforms.ndim != 3 or xforms.shape[1:] != (4, 4):
        raise ValueError(f"skinning_xforms must be (J, 4, 4), got {xforms.shape}")
    # Translation-free 4x4s let the point machinery do the 3x3 blend.
    normal_xforms = np.zeros_like(xforms)
    normal_xforms[:, :3, :3] = _normal_matrices(xforms)
    normal_xforms[:, 3, 3] = 1.0
    normal_bind = np.eye(4)
    normal_bind[:3, :3] = _normal_matrices(geom_bind)
    blended = skin_points_lbs(
        normals, joint_indices, joint_weights, normal_xforms, normal_bind, backend=backend
    )
    length = np.linalg.norm(blended, axis=1, keepdims=True)
    return blended / np.maximum(length, NORMAL_MIN_LENGTH)


# ---------------------------------------------------------------- displacement smoothing


def displacement_smoothing(points, edges, bound, radius_edges: float):
    """Weights that average a displacement known on some vertices over a rest-space neighbourhood.

    points       : (n, 3) rest points.   edges : (e, 2) mesh edges (their median length sets h).
    bound        : (b,) sorted vertices that carry a displacement (elsewhere it is 0).
    radius_edges : h in median edge lengths.
    returns      : (rows (r,), bound (b,), weights (r, b) CSR): rows are every vertex within h of a
                   bound one (the bound ones included); row i of weights is the normalized kernel
                   (1 - (d/h)^2)^3 over the vertices within h of i, restricted to the bound columns
                   (the others' displacement is 0, which the normalization still counts), so
                   displacement[rows] = weights @ displacement[bound]. A kernel in space rather
                   than over mesh neighbours: the short edges of an irregular mesh then get nearly
                   equal displacements at both ends. Zero displacement stays zero.
    """
    x = np.asarray(points, dtype=np.float64)
    bound = np.asarray(bound, dtype=np.int64)
    length = np.linalg.norm(x[edges[:, 0]] - x[edges[:, 1]], axis=1)
    h = radius_edges * float(np.median(length[length > 0])) if np.any(length > 0) else 0.0
    if not h > 0.0:
        return bound, bound, scipy.sparse.identity(len(bound), format="csr")
    from scipy.spatial import cKDTree  # imported here: skinning alone (global_skinning) needs no tree

    # every vertex within h of a bound one: its nearest bound vertex is (one query per vertex,
    # not a Python list of neighbours per bound vertex, which took most of this function's time)
    nearest, _ = cKDTree(x[bound]).query(x, k=1, distance_upper_bound=np.nextafter(h, np.inf))
    region = np.flatnonzero(np.isfinite(nearest))
    weights = kernel_weights(x, bound, region, np.full(len(region), h))
    return region, bound, weights


def kernel_weights(points, bound, region, width):
    """(r, b) CSR: row i the normalized kernel (1 - (d / w_i)^2)^3 of region[i] over the vertices
    within w_i of it, restricted to the bound columns (the others' displacement is 0, which the
    normalization still counts; the vertex itself counts with weight 1).

    points : (n, 3) rest points.  bound : (b,) sorted vertex ids.  region : (r,) vertex ids.
    width  : (r,) kernel width per row, > 0, stage units.
    """
    from scipy.spatial import cKDTree  # see displacement_smoothing

    x = np.asarray(points, dtype=np.float64)
    width = np.asarray(width, dtype=np.float64)
    reach = float(width.max(initial=0.0))
    pairs = cKDTree(x).sparse_distance_matrix(cKDTree(x[region]), reach, output_type="coo_matrix").T.tocoo()
    rows, cols, d = pairs.row, pairs.col, pairs.data  # (region row, vertex, distance)
    w_row = width[rows]
    near = d < w_row
    rows, cols = rows[near], cols[near]
    kernel = (1.0 - (d[near] / w_row[near]) ** 2) ** 3
    total = np.bincount(rows, weights=kernel, minlength=len(region)) + 1.0  # + the vertex itself
    column = np.full(len(x), -1, dtype=np.int64)
    column[bound] = np.arange(len(bound))
    keep = column[cols] >= 0
    self_rows = np.flatnonzero(column[region] >= 0)
    data = np.concatenate([kernel[keep], np.ones(len(self_rows))])
    r_idx = np.concatenate([rows[keep], self_rows])
    c_idx = np.concatenate([column[cols[keep]], column[region[self_rows]]])
    return scipy.sparse.csr_matrix((data / total[r_idx], (r_idx, c_idx)), shape=(len(region), len(bound)))
