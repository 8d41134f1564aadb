"""Dual-quaternion skinning as UsdSkel computes it (``skel:skinningMethod = "dualQuaternion"``).

UsdSkel (utils.cpp, UsdSkelSkinPoints with the dualQuaternion method) splits every skinning
transform M (row-vector 4x4, p' = [p, 1] @ M) into a rigid part and a scale/shear part:

    A = M[:3, :3], t = M[3, :3]
    R = sign(det A) * polar(A)          (GfMatrix4d::Factor, then Orthonormalize: a proper rotation)
    S = A @ R^T                         (what R and t leave over: scale and shear, p S R = p A)
    dual quaternion (q, d) of R and t,  d = 1/2 (0, t) q

and, per point p (already through geomBindTransform):

    pivot   = the influence of largest weight (the first of equal ones)
    (Q, D)  = sum_i w_i * sign(q_i . q_pivot) * (q_i, d_i)        (w_i != 0 only)
    p_s     = sum_i w_i * p S_i   if any joint's S differs from identity, else p
    (Q, D)  normalized: Q /= |Q|, D /= |Q|, D -= (Q . D) Q;  |Q| < 1e-10: the identity
    p'      = rotate(Q, p_s) + translation(Q, D)

so weights are used as authored (a point whose weights sum to s is not scaled by s unless some
joint scales), and a joint whose 3x3 part is singular (|det| < 1e-10) contributes nothing.
Conventions of docs/CONTRACTS.md: float64 inside, stage units. No ``pxr`` here.
"""

from __future__ import annotations

import numpy as np

from .skinning import PreparedLbs, prepare_lbs

__all__ = ["joint_dual_quaternions", "skin_points_dqs", "skin_prepared_dqs"]

#: GfMatrix4d::Factor's eps: a joint whose 3x3 part has |det| below this is singular and gets the
#: zero dual quaternion and an identity scale, as UsdSkel gives it.
SINGULAR_DETERMINANT = 1e-10
#: GfDualQuat::Normalize's eps (GF_MIN_VECTOR_LENGTH): a blended rotation shorter than this is
#: replaced by the identity.
MIN_REAL_LENGTH = 1e-10
#: UsdSkel applies the blended scale/shear only when some joint's S differs from the identity by
#: more than this in an element (GfIsClose(S, 1, 1e-6)).
SCALE_IDENTITY_TOLERANCE = 1e-6


def _quaternions_of(rotations: np.ndarray) -> np.ndarray:
    """(J, 4) unit quaternions (w, x, y, z) of (J, 3, 3) row-vector rotations (p' = p R).

    The column-vector matrix is C = R^T; Shepperd's branches on the largest of w, x, y, z keep
    the division well conditioned. The sign is arbitrary (q and -q rotate alike): the blend
    aligns every quaternion with its pivot's.
    """
    c = np.transpose(rotations, (0, 2, 1))
    trace = c[:, 0, 0] + c[:, 1, 1] + c[:, 2, 2]
    q = np.empty((len(c), 4))
    squares = np.stack([trace, c[:, 0, 0], c[:, 1, 1], c[:, 2, 2]], axis=1)
    largest = np.argmax(squares, axis=1)
    for j in range(len(c)):
        m = c[j]
        if largest[j] == 0:
            s = 2.0 * np.sqrt(max(1.0 + trace[j], 0.0))
            q[j] = (0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s)
        elif largest[j] == 1:
            s = 2.0 * np.sqrt(max(1.0 + m[0, 0] - m[1, 1] - m[2, 2], 0.0))
            q[j] = ((m[2, 1] - m[1, 2]) / s, 0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s)
        elif largest[j] == 2:
            s = 2.0 * np.sqrt(max(1.0 - m[0, 0] + m[1, 1] - m[2, 2], 0.0))
            q[j] = ((m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s)
        else:
            s = 2.0 * np.sqrt(max(1.0 - m[0, 0] - m[1, 1] + m[2, 2], 0.0))
            q[j] = ((m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s)
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def _quaternion_products(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton products a b of (..., 4) quaternions (w, x, y, z)."""
    aw, av = a[..., :1], a[..., 1:]
    bw, bv = b[..., :1], b[..., 1:]
    w = aw * bw - np.sum(av * bv, axis=-1, keepdims=True)
    v = aw * bv + bw * av + np.cross(av, bv)
    return np.concatenate([w, v], axis=-1)


def joint_dual_quaternions(skinning_xforms) -> tuple[np.ndarray, np.ndarray, np.ndarray, bool]:
    """UsdSkel's split of skinning transforms (J, 4, 4) into dual quaternions and scales.

    returns (real (J, 4), dual (J, 4)) quaternions (w, x, y, z) of each joint's rotation and
    translation, scales (J, 3, 3) S = A R^T (row-vector), and whether any S is not the identity.
    """
    xforms = np.asarray(skinning_xforms, dtype=np.float64).reshape(-1, 4, 4)
    a = xforms[:, :3, :3]
    translation = xforms[:, 3, :3]
    det = np.linalg.det(a)
    singular = np.abs(det) < SINGULAR_DETERMINANT
    u, _, vt = np.linalg.svd(np.where(singular[:, None, None], np.eye(3), a))
    rotations = (u @ vt) * np.where(det < 0.0, -1.0, 1.0)[:, None, None]
    real = _quaternions_of(rotations)
    pure = np.concatenate([np.zeros((len(xforms), 1)), 0.5 * translation], axis=1)
    dual = _quaternion_products(pure, real)
    scales = a @ np.transpose(rotations, (0, 2, 1))
    real[singular] = 0.0
    dual[singular] = 0.0
    scales[singular] = np.eye(3)
    has_scale = bool(np.any(np.abs(scales - np.eye(3)) > SCALE_IDENTITY_TOLERANCE))
    return real, dual, scales, has_scale


def skin_prepared_dqs(prepared: PreparedLbs, skinning_xforms) -> np.ndarray:
    """(n, 3) float64 points, dual-quaternion skinned as UsdSkel does (module docstring).

    prepared: skinning.prepare_lbs(points, joint_indices, joint_weights, geom_bind) (the same
    frame-independent data as linear blend skinning); skinning_xforms (J, 4, 4) in the order
    the joint indices refer to. An index >= J raises ValueError, as UsdSkel refuses the call.
    """
    xforms = np.asarray(skinning_xforms, dtype=np.float64).reshape(-1, 4, 4)
    if prepared.min_joints > len(xforms):
        raise ValueError(f"joint index {prepared.min_joints - 1} needs {prepared.min_joints} skinning "
                         f"transforms, got {len(xforms)}")
    points = prepared.bind_points
    n = len(points)
    if n == 0:
        return np.zeros((0, 3))
    real, dual, scales, has_scale = joint_dual_quaternions(xforms)
    # (float32 weights as given are blended in float64, as the LBS kernel blends them)
    indices, weights = prepared.joint_indices, prepared.joint_weights.astype(np.float64, copy=False)
    rows = np.arange(n)
    pivot = real[indices[rows, np.argmax(weights, axis=1)]]  # (n, 4)
    q = real[indices]  # (n, k, 4)
    aligned = np.where(np.einsum("nkc,nc->nk", q, pivot) < 0.0, -weights, weights)
    blended_real = np.einsum("nk,nkc->nc", aligned, q)
    blended_dual = np.einsum("nk,nkc->nc", aligned, dual[indices])
    if has_scale:
        scaled = np.einsum("nk,nki->ni", weights, np.einsum("ni,nkij->nkj", points, scales[indices]))
    else:
        scaled = points
    length = np.linalg.norm(blended_real, axis=1)
    short = length < MIN_REAL_LENGTH
    length[short] = 1.0
    blended_real /= length[:, None]
    blended_dual /= length[:, None]
    blended_dual -= np.sum(blended_real * blended_dual, axis=1, keepdims=True) * blended_real
    blended_real[short] = (1.0, 0.0, 0.0, 0.0)
    blended_dual[short] = 0.0
    w, v = blended_real[:, :1], blended_real[:, 1:]
    uv = np.cross(v, scaled)
    rotated = scaled + 2.0 * (w * uv + np.cross(v, uv))
    dw, dv = blended_dual[:, :1], blended_dual[:, 1:]
    translation = -2.0 * (dw * v - w * dv + np.cross(dv, v))
    return rotated + translation


def skin_points_dqs(points, joint_indices, joint_weights, skinning_xforms, geom_bind=None) -> np.ndarray:
    """prepare_lbs and skin_prepared_dqs in one call (UsdSkel.SkinPoints with "dualQuaternion")."""
    return skin_prepared_dqs(prepare_lbs(points, joint_indices, joint_weights, geom_bind), skinning_xforms)
