"""Coordinates of points on a muscle, shared by skin vertices and preview meshes (paper §4.3).

    parameterize(shape_rest, x (n, 3)) -> element (n,) int64, coords (n, 3) float64
    reconstruct(shape_rest, shape_now, element, coords) -> (n, 3)
    project_to_level(shape_now, x (n, 3), target (n,), iterations) -> (n, 3)

Coordinates per kind (DESIGN.md §4.2):

S^P ellipsoid (element 0)
    coords = (theta, phi, rho) with q = (x - center) @ frame.T the point in the ellipsoid frame,
    q = rho * (a sin(theta) cos(phi), b sin(theta) sin(phi), c cos(theta)); rho = 1 on the
    ellipsoid. The pole (theta = 0) is the c-axis, as in the paper.
S^L chain (element j, the nearest segment)
    coords = (l, r, theta): l the axial position as a FRACTION of |l_j| (so it follows stretch),
    r the distance to the segment's line, theta the angle about it. Inside the segment (l, r)
    are the paper's projection and distance; l is not clamped, so beyond a segment's ends (the
    chain's end caps, the outside of bends) the overshoot (l - clamp(l)) |l_j| is treated as a
    length, like r, and does not stretch with the segment. theta is measured from the chain's
    angle-0 directions (ChainShape.theta_frames): at rest parallel-transported along the chain;
    on a deformed chain from deform_chain they follow the joints' rotations (so a rigid motion
    or a twist of the limb carries the skin around the muscle) and are then carried onto the
    current segment directions by the minimal rotation; on a chain without them, the rest ones
    carried by the minimal rotation alone (DESIGN.md §4).
S^T mesh (element k, the nearest triangle)
    coords = (beta, gamma, h): barycentric weights of corners b and c of the projection of x onto
    the triangle's PLANE (weight of a = 1 - beta - gamma) and the signed offset h along the unit
    normal (b - a) x (c - a). The triangle is the one with the nearest (clamped) point, as the
    field uses. Reconstruction clamps consistently: the plane projection clamped into the rest
    triangle (= the nearest point of x on it) follows the triangle's affine map, and the offset
    of x from that point turns with the triangle's rotation (polar part of the map), so a point
    beyond an edge does not stretch with the triangle.
    Degenerate triangles are never chosen.

Offsets from the primitive scale with the element's radius on reconstruction: rho is
normalized for the ellipsoid, and a chain's r (and axial overshoot) and a mesh's offset from the
nearest point are multiplied by r_now / r_rest of their segment / triangle. For an isolated
primitive this puts a point exactly on its rest field value after the paper's rule or a volume
correction, leaving project_to_level only the blending between primitives to fix; and it keeps
points that lay inside the rest support inside the (thinner) deformed one, where the field has a
gradient to follow. The stored coordinates stay absolute rest lengths.

Identity: reconstruct(rest, rest, *parameterize(rest, x)) == x up to rounding (1e-12 relative).
"""

from __future__ import annotations

import numpy as np

from .muscles import (
    ChainShape,
    EllipsoidShape,
    MuscleShape,
    TriangleMeshShape,
    segment_directions,
)
from .primitives import flat_triangles, nearest_segment, nearest_triangle, triangle_nearest_paired
from .rotations import nearest_rotation, normalized, rotate_minimal
from .tolerances import (
    DEGENERATE_REL,
    GRADIENT_EPS,
    PROJECT_HALVINGS,
    PROJECT_ITERATIONS,
    PROJECT_MAX_STEP,
    PROJECT_RESIDUAL,
)

__all__ = ["parameterize", "project_to_level", "reconstruct"]


def parameterize(shape_rest: MuscleShape, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Element (n,) int64 and coords (n, 3) of points x (n, 3) on a rest shape (module doc)."""
    x = np.asarray(x, dtype=np.float64).reshape(-1, 3)
    if isinstance(shape_rest, EllipsoidShape):
        return np.zeros(len(x), dtype=np.int64), _ellipsoid_coords(shape_rest, x)
    if isinstance(shape_rest, ChainShape):
        return _chain_parameterize(shape_rest, x)
    if isinstance(shape_rest, TriangleMeshShape):
        return _mesh_parameterize(shape_rest, x)
    raise TypeError(f"not a muscle shape: {type(shape_rest).__name__}")


def reconstruct(
    shape_rest: MuscleShape, shape_now: MuscleShape, element: np.ndarray, coords: np.ndarray
) -> np.ndarray:
    """Points (n, 3) on the deformed shape from rest-shape (element, coords) (module doc).

    shape_now must have the topology of shape_rest (same number of segments / triangles).
    """
    element = np.asarray(element, dtype=np.int64).reshape(-1)
    coords = np.asarray(coords, dtype=np.float64).reshape(-1, 3)
    if isinstance(shape_now, EllipsoidShape):
        return _ellipsoid_points(shape_now, coords)
    if isinstance(shape_now, ChainShape):
        return _chain_reconstruct(shape_rest, shape_now, element, coords)
    if isinstance(shape_now, TriangleMeshShape):
        return _mesh_reconstruct(shape_rest, shape_now, element, coords)
    raise TypeError(f"not a muscle shape: {type(shape_now).__name__}")


# --------------------------------------------------------------------------------------------
# ellipsoid


def _ellipsoid_coords(shape: EllipsoidShape, x: np.ndarray) -> np.ndarray:
    q = ((x - shape.center) @ shape.frame.T) / shape.axes
    rho = np.linalg.norm(q, axis=1)
    theta = np.arctan2(np.hypot(q[:, 0], q[:, 1]), q[:, 2])  # robust near the poles
    phi = np.arctan2(q[:, 1], q[:, 0])
    return np.stack([theta, phi, rho], axis=1)


def _ellipsoid_points(shape: EllipsoidShape, coords: np.ndarray) -> np.ndarray:
    theta, phi, rho = coords.T
    sin_t = np.sin(theta)
    unit = np.stack([sin_t * np.cos(phi), sin_t * np.sin(phi), np.cos(theta)], axis=1)
    return shape.center + ((rho[:, None] * unit) * shape.axes) @ shape.frame


# --------------------------------------------------------------------------------------------
# chain


def _chain_parameterize(shape: ChainShape, x: np.ndarray):
    p = shape.points
    vec = np.diff(p, axis=0)
    length2 = np.einsum("ij,ij->i", vec, vec)
    # never bind to a zero-length segment: its axis is undefined
    usable = np.flatnonzero(length2 > DEGENERATE_REL * max(length2.max(), np.finfo(float).tiny))
    if len(usable) == 0:
        raise ValueError("chain has no segment of non-zero length")
    local, _, _ = nearest_segment(x, p[:-1][usable], p[1:][usable])
    j = usable[local]
    _, e1, e2 = shape.theta_frames()
    w = x - p[j]
    axial = np.einsum("ij,ij->i", w, vec[j]) / length2[j]  # unclamped fraction
    radial = w - axial[:, None] * vec[j]
    r = np.linalg.norm(radial, axis=1)
    theta = np.arctan2(np.einsum("ij,ij->i", radial, e2[j]), np.einsum("ij,ij->i", radial, e1[j]))
    return j, np.stack([axial, r, theta], axis=1)


#: Near a knot of a chain, a point's rebuilt position blends the rebuilds on the two segments
#: that meet there, over this fraction of a segment's length on either side of the knot. The
#: nearest segment changes across the knot's bisector; rebuilt on one segment only, points
#: on the two sides part on the outside of a bend and overlap on its inside (a preview mesh
#: of a chain bent 130 degrees at the elbow then measures +9% volume).
KNOT_BLEND = 0.25


def _smooth01(u):
    u = np.clip(u, 0.0, 1.0)
    return u * u * (3.0 - 2.0 * u)


def _chain_reconstruct(rest: ChainShape, now: ChainShape, j, coords):
    """Rebuild on segment j, blended with the neighbouring segment near a knot (KNOT_BLEND)."""
    x = _chain_reconstruct_on(rest, now, j, coords)
    n = len(rest.radii)
    if n < 2:
        return x
    axial = coords[:, 0]
    # weight of the neighbour: 1/2 at the knot, 0 at KNOT_BLEND of the segment from it
    before = (axial < KNOT_BLEND) & (j > 0)
    after = (axial > 1.0 - KNOT_BLEND) & (j < n - 1) & ~before
    rows = np.flatnonzero(before | after)
    if rows.size == 0:
        return x
    k = np.where(before[rows], j[rows] - 1, j[rows] + 1)
    near = np.where(before[rows], axial[rows], 1.0 - axial[rows])
    weight = 0.5 * (1.0 - _smooth01(np.maximum(near, 0.0) / KNOT_BLEND))
    x_rest = _chain_reconstruct_on(rest, rest, j[rows], coords[rows])
    coords_k = _chain_coords_on(rest, k, x_rest)
    x_k = _chain_reconstruct_on(rest, now, k, coords_k)
    x[rows] += weight[:, None] * (x_k - x[rows])
    return x


def _chain_coords_on(shape: ChainShape, j, x):
    """Cylindrical coordinates (axial fraction, r, theta) of points x on given segments j."""
    p = shape.points
    vec = np.diff(p, axis=0)[j]
    length2 = np.einsum("ij,ij->i", vec, vec)
    _, e1, e2 = shape.theta_frames()
    w = x - p[j]
    axial = np.einsum("ij,ij->i", w, vec) / length2
    radial = w - axial[:, None] * vec
    r = np.linalg.norm(radial, axis=1)
    theta = np.arctan2(np.einsum("ij,ij->i", radial, e2[j]), np.einsum("ij,ij->i", radial, e1[j]))
    return np.stack([axial, r, theta], axis=1)


def _chain_reconstruct_on(rest: ChainShape, now: ChainShape, j, coords):
    if now.theta_references is not None:
        d_now, e1_now, e2_now = now.theta_frames()
    else:
        # a chain built without references: rest frames carried by the minimal rotation
        d_rest, e1_rest, _ = rest.theta_frames()
        d_now, _ = segment_directions(now.points)
        e1_now = normalized(rotate_minimal(e1_rest, d_rest, d_now))
        e2_now = np.cross(d_now, e1_now)
    axial, r, theta = coords.T
    # the part of the axial coordinate on the segment follows its stretch; the overshoot beyond
    # a segment end is a length, like r: both scale with the segment's radius (see module doc)
    on_segment = np.clip(axial, 0.0, 1.0)
    grow = (now.radii / rest.radii)[j]
    rest_length = np.linalg.norm(np.diff(rest.points, axis=0), axis=1)[j]
    vec = np.diff(now.points, axis=0)[j]
    around = np.cos(theta)[:, None] * e1_now[j] + np.sin(theta)[:, None] * e2_now[j]
    return (
        now.points[j]
        + on_segment[:, None] * vec
        + (grow * (axial - on_segment) * rest_length)[:, None] * d_now[j]
        + (grow * r)[:, None] * around
    )


# --------------------------------------------------------------------------------------------
# triangle mesh


def _triangle_frames(shape: TriangleMeshShape):
    """Corner a, edges e0 = b - a, e1 = c - a, unit normal (each (k, 3)), flat (k,) bool."""
    p = shape.points[shape.triangles]
    a, e0, e1 = p[:, 0], p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]
    return a, e0, e1, normalized(np.cross(e0, e1)), flat_triangles(e0, e1)


def _mesh_parameterize(shape: TriangleMeshShape, x: np.ndarray):
    a, e0, e1, normal, flat = _triangle_frames(shape)
    usable = np.flatnonzero(flat)  # never bind to a degenerate triangle: it has no plane
    if len(usable) == 0:
        raise ValueError("triangle mesh has no triangle of non-zero area")
    local, _, _ = nearest_triangle(x, a[usable], (a + e0)[usable], (a + e1)[usable])
    k = usable[local]
    w = x - a[k]
    h = np.einsum("ij,ij->i", w, normal[k])
    # barycentric of the plane projection by Cramer's rule on the triangle's edges
    d00 = np.einsum("ij,ij->i", e0[k], e0[k])
    d01 = np.einsum("ij,ij->i", e0[k], e1[k])
    d11 = np.einsum("ij,ij->i", e1[k], e1[k])
    d20 = np.einsum("ij,ij->i", w, e0[k])
    d21 = np.einsum("ij,ij->i", w, e1[k])
    denom = d00 * d11 - d01 * d01
    beta = (d11 * d20 - d01 * d21) / denom
    gamma = (d00 * d21 - d01 * d20) / denom
    return k, np.stack([beta, gamma, h], axis=1)


def _mesh_reconstruct(rest: TriangleMeshShape, now: TriangleMeshShape, k, coords):
    a_r, e0_r, e1_r, n_r, flat_r = _triangle_frames(rest)
    a_n, e0_n, e1_n, n_n, flat_n = _triangle_frames(now)
    # a triangle squeezed flat has no normal of its own: it keeps the rest one
    n_n = np.where(flat_n[:, None], n_n, n_r)
    beta, gamma, h = coords.T
    x_rest = a_r[k] + beta[:, None] * e0_r[k] + gamma[:, None] * e1_r[k] + h[:, None] * n_r[k]
    # the nearest point (the projection clamped into the triangle) follows the triangle's
    # affine map; the offset from it turns with the triangle's rotation (polar part of that
    # map) and scales with its radius, so points beyond an edge do not stretch with the triangle
    bary, nearest_rest = triangle_nearest_paired(
        x_rest, a_r[k], a_r[k] + e0_r[k], a_r[k] + e1_r[k]
    )
    nearest_now = a_n[k] + bary[:, 1:2] * e0_n[k] + bary[:, 2:3] * e1_n[k]
    # F (k, 3, 3) with rest_rows @ F = now_rows (rows e0, e1, n); identity for the degenerate
    # rest triangles, which parameterize never chooses
    rest_rows = np.where(flat_r[:, None, None], np.stack([e0_r, e1_r, n_r], axis=1), np.eye(3))
    now_rows = np.where(flat_r[:, None, None], np.stack([e0_n, e1_n, n_n], axis=1), np.eye(3))
    rotation = nearest_rotation(np.linalg.solve(rest_rows, now_rows))
    offset = np.einsum("ni,nij->nj", x_rest - nearest_rest, rotation[k])
    return nearest_now + (now.radii / rest.radii)[k][:, None] * offset


# --------------------------------------------------------------------------------------------
# projection onto a level of the field


def project_to_level(
    shape_now: MuscleShape,
    x: np.ndarray,
    target: np.ndarray | float,
    iterations: int = PROJECT_ITERATIONS,
    *,
    max_step: float | None = None,
) -> np.ndarray:
    """Points moved along the field gradient until f(x) = target (damped Newton).

    Each iteration takes the Newton step (target - f) grad / |grad|^2, at most ``max_step`` long
    (default PROJECT_MAX_STEP times the shape's smallest support radius), and halves it (up to
    PROJECT_HALVINGS times) until |target - f| decreases; a point whose step never decreases it
    stays where it is for that iteration. Points whose gradient is ~zero (outside the support,
    or at a critical point) or already within PROJECT_RESIDUAL of the target stay put. Never
    produces NaN for finite input.

    Parameters
    ----------
    shape_now : the shape whose field is used.   x : (n, 3) start points.
    target : (n,) or scalar field values to reach (e.g. T for a preview mesh, each skin vertex's
        rest field value for the skin).
    iterations : Newton iterations.

    Returns
    -------
    (n, 3) projected points (a new array).
    """
    x = np.array(x, dtype=np.float64).reshape(-1, 3)
    target = np.broadcast_to(np.asarray(target, dtype=np.float64), (len(x),))
    scale = float(np.min(shape_now.support))
    if max_step is None:
        max_step = PROJECT_MAX_STEP * scale
    f, g = shape_now.field_and_gradient(x)
    for _ in range(iterations):
        residual = target - f
        g2 = np.einsum("ij,ij->i", g, g)
        moving = np.flatnonzero(
            (np.abs(residual) > PROJECT_RESIDUAL) & (np.sqrt(g2) * scale > GRADIENT_EPS)
        )
        if len(moving) == 0:
            break
        step = (residual[moving] / g2[moving])[:, None] * g[moving]
        length = np.linalg.norm(step, axis=1)
        step *= np.minimum(1.0, max_step / np.maximum(length, np.finfo(float).tiny))[:, None]
        pending = moving
        for _ in range(PROJECT_HALVINGS + 1):
            trial = x[pending] + step
            f_trial, g_trial = shape_now.field_and_gradient(trial)
            better = np.abs(target[pending] - f_trial) < np.abs(residual[pending])
            done = pending[better]
            x[done], f[done], g[done] = trial[better], f_trial[better], g_trial[better]
            pending, step = pending[~better], 0.5 * step[~better]
            if len(pending) == 0:
                break
    return x
