"""Coordinates of points on a muscle, shared by skin vertices and preview meshes (paper §4.3).

    parameterize(shape_rest, x (n, 3)) -> element (n,) int64, coords (n, 3) float64
    reconstruct(shape_rest, shape_now, element, coords) -> (n, 3)
    project_to_level(shape_now, x (n, 3), target (n,), iterations) -> (n, 3)

Coordinates per kind (docs/DESIGN.md §4):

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
    carried by the minimal rotation alone (docs/DESIGN.md §4).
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

import numba
import numpy as np

from .fields import field_function, smooth_step
from .muscles import (
    ChainShape,
    EllipsoidShape,
    MuscleShape,
    TriangleMeshShape,
    segment_directions,
)
from .primitives import (
    _Triangles,
    _triangle_closest,
    flat_triangles,
    nearest_segment,
    nearest_triangle,
    pack_ellipsoid,
    pack_segments,
    pack_triangles,
    specialized,
)
from .rotations import nearest_rotation, normalized, rotate_minimal
from .tolerances import (
    DEGENERATE_REL,
    GRADIENT_EPS,
    PROJECT_HALVINGS,
    PROJECT_ITERATIONS,
    PROJECT_MAX_STEP,
    PROJECT_RESIDUAL,
)

__all__ = ["parameterize", "project_to_level", "reconstruct", "reconstruct_with_rest_sizes"]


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


def reconstruct_with_rest_sizes(
    shape_rest: MuscleShape, shape_now: MuscleShape, element: np.ndarray, coords: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(reconstruct on shape_now, reconstruct on muscles.with_sizes_of(shape_now, shape_rest)),
    bit for bit, the deformed shape's frames computed once for both (the skin's bulge rebuilds
    every bound vertex on both). The copy with the rest's sizes differs only in its sizes: a
    chain's or a sheet's radius ratio to rest is then r / r = 1 exactly, an ellipsoid's b and c
    are the rest's."""
    element = np.asarray(element, dtype=np.int64).reshape(-1)
    coords = np.asarray(coords, dtype=np.float64).reshape(-1, 3)
    if isinstance(shape_now, EllipsoidShape):
        sized = np.array(shape_now.axes, dtype=np.float64)
        sized[1:] = np.asarray(shape_rest.axes, dtype=np.float64)[1:]
        scaled = _ellipsoid_scaled_units(coords)
        return tuple(shape_now.center + (scaled * axes) @ shape_now.frame for axes in (shape_now.axes, sized))
    if isinstance(shape_now, (ChainShape, TriangleMeshShape)):
        grows = (shape_now.radii / shape_rest.radii, np.ones(len(shape_rest.radii)))
        rebuild = _chain_reconstruct if isinstance(shape_now, ChainShape) else _mesh_reconstruct
        return rebuild(shape_rest, shape_now, element, coords, grows)
    raise TypeError(f"not a muscle shape: {type(shape_now).__name__}")


# --------------------------------------------------------------------------------------------
# ellipsoid


def _ellipsoid_coords(shape: EllipsoidShape, x: np.ndarray) -> np.ndarray:
    q = ((x - shape.center) @ shape.frame.T) / shape.axes
    rho = np.linalg.norm(q, axis=1)
    theta = np.arctan2(np.hypot(q[:, 0], q[:, 1]), q[:, 2])  # robust near the poles
    phi = np.arctan2(q[:, 1], q[:, 0])
    return np.stack([theta, phi, rho], axis=1)


def _ellipsoid_scaled_units(coords: np.ndarray) -> np.ndarray:
    """rho times the unit-sphere direction of (theta, phi), (n, 3): the points before the
    semi-axes and the frame."""
    theta, phi, rho = coords.T
    sin_t = np.sin(theta)
    unit = np.stack([sin_t * np.cos(phi), sin_t * np.sin(phi), np.cos(theta)], axis=1)
    return rho[:, None] * unit


def _ellipsoid_points(shape: EllipsoidShape, coords: np.ndarray) -> np.ndarray:
    return shape.center + (_ellipsoid_scaled_units(coords) * shape.axes) @ shape.frame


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


def _writable(array) -> np.ndarray:
    """``array`` as a C-contiguous float64 array numba types as writable: a read-only argument
    (a broadcast target, coordinates kept read-only on a shape) would be another signature of
    the same kernel, another compiled overload for a fresh process to load from the cache."""
    array = np.ascontiguousarray(array, dtype=np.float64)
    return array if array.flags.writeable else array.copy()


#: Near a knot of a chain, a point's rebuilt position blends the rebuilds on the two segments
#: that meet there, over this fraction of a segment's length on either side of the knot. The
#: nearest segment changes across the knot's bisector; rebuilt on one segment only, points
#: on the two sides part on the outside of a bend and overlap on its inside (a preview mesh
#: of a chain bent 130 degrees at the elbow then measures +9% volume).
KNOT_BLEND = 0.25


def _chain_now_frames(rest: ChainShape, now: ChainShape):
    """Per-segment (d, e1, e2) of the deformed chain that _chain_reconstruct_on rebuilds on."""
    if now.theta_references is not None:
        return now.theta_frames()
    # a chain built without references: rest frames carried by the minimal rotation
    d_rest, e1_rest, _ = rest.theta_frames()
    d_now, _ = segment_directions(now.points)
    e1_now = normalized(rotate_minimal(e1_rest, d_rest, d_now))
    return d_now, e1_now, np.cross(d_now, e1_now)


def _chain_reconstruct(rest: ChainShape, now: ChainShape, j, coords, grows=None):
    """Rebuild on segment j, blended with the neighbouring segment near a knot (KNOT_BLEND):
    _chain_reconstruct_reference's arithmetic, one point at a time (compiled; the same numbers
    up to the rounding of its sin, cos and atan2). grows: the radius ratios to rebuild with,
    one (m,) array per result (default now.radii / rest.radii alone); a tuple of results then."""
    d_now, e1_now, e2_now = _chain_now_frames(rest, now)
    _, e1_rest, e2_rest = rest.theta_frames()
    d_rr, e1_rr, e2_rr = rest.kept(
        "rest_rebuild_frames", lambda: _chain_now_frames(rest, rest), ("points", "theta_references")
    )
    rest_vec = np.diff(rest.points, axis=0)
    # copies of the (read-only, kept) frames: the kernel's one signature takes writable arrays
    frames = (_writable(coords), rest.points, rest_vec, np.linalg.norm(rest_vec, axis=1),
              np.array(e1_rest), np.array(e2_rest), np.array(d_rr), np.array(e1_rr), np.array(e2_rr),
              now.points, np.diff(now.points, axis=0))
    now_frames = (np.array(d_now), np.array(e1_now), np.array(e2_now), KNOT_BLEND)
    outs = []
    for grow in ((now.radii / rest.radii,) if grows is None else grows):
        out = np.empty((len(j), 3))
        _chain_reconstruct_kernel(j, *frames, np.ascontiguousarray(grow, dtype=np.float64), *now_frames, out)
        outs.append(out)
    return outs[0] if grows is None else tuple(outs)


@numba.njit(cache=True, nogil=True)
def _chain_point_on(j, axial, r, theta, points, vec, rest_length, grow, d, e1, e2):
    """One point of _chain_reconstruct_on on segment j (its operation order)."""
    on_segment = min(max(axial, 0.0), 1.0)
    along = grow[j] * (axial - on_segment) * rest_length[j]
    out = grow[j] * r
    c, s = np.cos(theta), np.sin(theta)
    x = points[j, 0] + on_segment * vec[j, 0] + along * d[j, 0] + out * (c * e1[j, 0] + s * e2[j, 0])
    y = points[j, 1] + on_segment * vec[j, 1] + along * d[j, 1] + out * (c * e1[j, 1] + s * e2[j, 1])
    z = points[j, 2] + on_segment * vec[j, 2] + along * d[j, 2] + out * (c * e1[j, 2] + s * e2[j, 2])
    return x, y, z


@numba.njit(cache=True, nogil=True)
def _chain_reconstruct_kernel(
    j, coords, rest_points, rest_vec, rest_length, e1_rest, e2_rest, d_rr, e1_rr, e2_rr,
    now_points, now_vec, grow, d_now, e1_now, e2_now, knot_blend, out,
):
    """_chain_reconstruct per point: the rebuild on its segment and, near a knot, the rebuild
    through the neighbouring segment's coordinates of its rest position, blended in. (e1, e2)
    _rest: the rest chain's theta frames (the coordinates' angle 0); (d, e1, e2) _rr: the frames
    a rest point is rebuilt with on the rest chain (_chain_now_frames(rest, rest))."""
    n = rest_length.shape[0]
    ones = np.ones(n)
    for i in range(j.shape[0]):
        s = j[i]
        axial, r, theta = coords[i, 0], coords[i, 1], coords[i, 2]
        x, y, z = _chain_point_on(
            s, axial, r, theta, now_points, now_vec, rest_length, grow, d_now, e1_now, e2_now
        )
        out[i, 0], out[i, 1], out[i, 2] = x, y, z
        if n < 2:
            continue
        before = axial < knot_blend and s > 0
        after = axial > 1.0 - knot_blend and s < n - 1 and not before
        if not (before or after):
            continue
        k = s - 1 if before else s + 1
        near = axial if before else 1.0 - axial
        u = min(max(max(near, 0.0) / knot_blend, 0.0), 1.0)
        weight = 0.5 * (1.0 - u * u * (3.0 - 2.0 * u))
        # the rest position (on the rest chain, grow 1) in segment k's cylindrical coordinates
        rx, ry, rz = _chain_point_on(
            s, axial, r, theta, rest_points, rest_vec, rest_length, ones, d_rr, e1_rr, e2_rr
        )
        wx, wy, wz = rx - rest_points[k, 0], ry - rest_points[k, 1], rz - rest_points[k, 2]
        vx, vy, vz = rest_vec[k, 0], rest_vec[k, 1], rest_vec[k, 2]
        axial_k = (wx * vx + wy * vy + wz * vz) / (vx * vx + vy * vy + vz * vz)
        px, py, pz = wx - axial_k * vx, wy - axial_k * vy, wz - axial_k * vz
        r_k = np.sqrt(px * px + py * py + pz * pz)
        theta_k = np.arctan2(
            px * e2_rest[k, 0] + py * e2_rest[k, 1] + pz * e2_rest[k, 2],
            px * e1_rest[k, 0] + py * e1_rest[k, 1] + pz * e1_rest[k, 2],
        )
        kx, ky, kz = _chain_point_on(
            k, axial_k, r_k, theta_k, now_points, now_vec, rest_length, grow, d_now, e1_now, e2_now
        )
        out[i, 0] += weight * (kx - x)
        out[i, 1] += weight * (ky - y)
        out[i, 2] += weight * (kz - z)


def _chain_reconstruct_reference(rest: ChainShape, now: ChainShape, j, coords):
    """The array version of _chain_reconstruct, which it is tested against."""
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
    weight = 0.5 * (1.0 - smooth_step(np.maximum(near, 0.0) / KNOT_BLEND))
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
    """Points (n, 3) rebuilt from cylindrical coords (n, 3) on segments j (n,) of ``now``."""
    d_now, e1_now, e2_now = _chain_now_frames(rest, now)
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


def _mesh_rest_frames(rest: TriangleMeshShape):
    """_mesh_reconstruct's arrays of the rest shape: _triangle_frames, the rows of its affine
    maps and the triangles as triangle_nearest_paired sees them (edges from the corners)."""
    a_r, e0_r, e1_r, n_r, flat_r = _triangle_frames(rest)
    rest_rows = np.where(flat_r[:, None, None], np.stack([e0_r, e1_r, n_r], axis=1), np.eye(3))
    near = _Triangles(a_r, a_r + e0_r, a_r + e1_r)
    return (
        *(np.ascontiguousarray(v) for v in (a_r, e0_r, e1_r, n_r)), flat_r, rest_rows,
        near.a, near.e0, near.e1, near.flat,
    )


def _mesh_reconstruct(rest: TriangleMeshShape, now: TriangleMeshShape, k, coords, grows=None):
    """grows: the radius ratios to rebuild with, one (k,) array per result (default
    now.radii / rest.radii alone); a tuple of results then, on one computation of the frames."""
    # the rest shape's arrays are the same every frame: kept on it (read-only; the kernel gets
    # copies, its one signature takes writable arrays)
    a_r, e0_r, e1_r, n_r, flat_r, rest_rows, near_a, near_e0, near_e1, near_flat = rest.kept(
        "mesh_rest_frames", lambda: _mesh_rest_frames(rest), ("points", "triangles")
    )
    a_n, e0_n, e1_n, n_n, flat_n = _triangle_frames(now)
    # a triangle squeezed flat has no normal of its own: it keeps the rest one
    n_n = np.where(flat_n[:, None], n_n, n_r)
    # the nearest point (the projection clamped into the triangle) follows the triangle's
    # affine map; the offset from it turns with the triangle's rotation (polar part of that
    # map) and scales with its radius, so points beyond an edge do not stretch with the triangle
    # F (k, 3, 3) with rest_rows @ F = now_rows (rows e0, e1, n); identity for the degenerate
    # rest triangles, which parameterize never chooses
    now_rows = np.where(flat_r[:, None, None], np.stack([e0_n, e1_n, n_n], axis=1), np.eye(3))
    rotation = np.ascontiguousarray(nearest_rotation(np.linalg.solve(rest_rows, now_rows)))
    frames = (
        _writable(coords), np.array(a_r), np.array(e0_r), np.array(e1_r),
        np.array(n_r), np.array(near_a), np.array(near_e0), np.array(near_e1), np.array(near_flat),
        np.ascontiguousarray(a_n), np.ascontiguousarray(e0_n), np.ascontiguousarray(e1_n), rotation,
    )
    outs = []
    for grow in ((now.radii / rest.radii,) if grows is None else grows):
        out = np.empty((len(k), 3))
        _mesh_reconstruct_kernel(k, *frames, np.ascontiguousarray(grow, dtype=np.float64), out)
        outs.append(out)
    return outs[0] if grows is None else tuple(outs)


@numba.njit(cache=True, nogil=True)
def _mesh_reconstruct_kernel(
    k, coords, a_r, e0_r, e1_r, n_r, near_a, near_e0, near_e1, near_flat, a_n, e0_n, e1_n, rotation,
    grow, out,
):
    """_mesh_reconstruct per point: x_rest from (beta, gamma, h), its nearest point on the rest
    triangle (barycentric v, w), that point on the current triangle plus the offset turned and
    scaled."""
    for i in range(k.shape[0]):
        t = k[i]
        beta, gamma, h = coords[i, 0], coords[i, 1], coords[i, 2]
        x = a_r[t, 0] + beta * e0_r[t, 0] + gamma * e1_r[t, 0] + h * n_r[t, 0]
        y = a_r[t, 1] + beta * e0_r[t, 1] + gamma * e1_r[t, 1] + h * n_r[t, 1]
        z = a_r[t, 2] + beta * e0_r[t, 2] + gamma * e1_r[t, 2] + h * n_r[t, 2]
        v, w, _ = _triangle_closest(x, y, z, near_a, near_e0, near_e1, near_flat, t)
        dx = x - (near_a[t, 0] + v * near_e0[t, 0] + w * near_e1[t, 0])
        dy = y - (near_a[t, 1] + v * near_e0[t, 1] + w * near_e1[t, 1])
        dz = z - (near_a[t, 2] + v * near_e0[t, 2] + w * near_e1[t, 2])
        g = grow[t]
        for j in range(3):
            offset = dx * rotation[t, 0, j] + dy * rotation[t, 1, j] + dz * rotation[t, 2, j]
            out[i, j] = a_n[t, j] + v * e0_n[t, j] + w * e1_n[t, j] + g * offset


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
    produces NaN for finite input. Each point's iterations are independent of the others', so
    the loop is compiled one point at a time (numba, specialized per primitive kind: about 3x
    faster than an array version on the sample's sheets, same results to rounding).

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
    target = _writable(np.broadcast_to(np.asarray(target, dtype=np.float64), (len(x),)))
    scale = float(np.min(shape_now.support))
    if max_step is None:
        max_step = PROJECT_MAX_STEP * scale
    if len(x) == 0:
        return x
    kind, geometry, support, centers, reach2 = packed_field(shape_now)
    specialized(_project_impl, kind, project_point=point_projector(kind))(
        x, target, int(iterations), float(max_step), scale, PROJECT_RESIDUAL, GRADIENT_EPS,
        PROJECT_HALVINGS, geometry, support, centers, reach2,
        field_function(shape_now.field_function).code,
    )
    return x


def packed_field(shape: MuscleShape):
    """The shape's primitives packed for the compiled field_at (primitives.pack_*).

    A chain's or mesh's packing is kept on the shape (its projection and FoldRelax pack the
    same one); the caller gets writable copies (the kernels' one signature)."""
    if isinstance(shape, ChainShape):
        depends = ("points", "radii", "field_function", "threshold")
    elif isinstance(shape, TriangleMeshShape):
        if shape.smooth:
            kind, *arrays = shape.shells()
            return (kind, *(np.array(a) for a in arrays))
        depends = ("points", "triangles", "radii", "field_function", "threshold")
    else:
        return _pack(shape)
    kind, *arrays = shape.kept("packed_field", lambda: _pack(shape), depends)
    return (kind, *(np.array(a) for a in arrays))


def _pack(shape: MuscleShape):
    if isinstance(shape, ChainShape):
        return pack_segments(shape.points[:-1], shape.points[1:], shape.support)
    if isinstance(shape, TriangleMeshShape):
        a, b, c = shape.corners
        return pack_triangles(a, b, c, shape.support)
    if isinstance(shape, EllipsoidShape):
        return pack_ellipsoid(shape.center, shape.frame, shape.axes, shape.level)
    raise TypeError(f"not a muscle shape: {type(shape).__name__}")


def _project_point_impl(
    px, py, pz, goal, iterations, max_step, scale, residual_tol, gradient_eps, halvings,
    geometry, support, centers, reach2, code,
):
    """One point's damped Newton steps toward f = goal (project_to_level's rule): the point
    reached and the field and gradient there, (px, py, pz, f, gx, gy, gz)."""
    tiny = np.finfo(np.float64).tiny
    f, gx, gy, gz = field_at(px, py, pz, geometry, support, centers, reach2, code, True)  # noqa: F821
    for _ in range(iterations):
        residual = goal - f
        g2 = gx * gx + gy * gy + gz * gz
        if not (abs(residual) > residual_tol and np.sqrt(g2) * scale > gradient_eps):
            break
        c = residual / g2
        sx, sy, sz = c * gx, c * gy, c * gz
        length = np.sqrt(sx * sx + sy * sy + sz * sz)
        shrink = min(1.0, max_step / max(length, tiny))
        sx, sy, sz = sx * shrink, sy * shrink, sz * shrink
        moved = False
        for _ in range(halvings + 1):
            tx, ty, tz = px + sx, py + sy, pz + sz
            ft, tgx, tgy, tgz = field_at(  # noqa: F821  (bound by specialized)
                tx, ty, tz, geometry, support, centers, reach2, code, True
            )
            if abs(goal - ft) < abs(residual):
                px, py, pz, f, gx, gy, gz = tx, ty, tz, ft, tgx, tgy, tgz
                moved = True
                break
            sx, sy, sz = 0.5 * sx, 0.5 * sy, 0.5 * sz
        if not moved:
            break  # the same step would fail again: the point stays
    return px, py, pz, f, gx, gy, gz


def point_projector(kind: int):
    """_project_point_impl compiled for one primitive kind, for kernels that project points
    inside their own loops (bind it into them with primitives.specialized(..., project_point=))."""
    return specialized(_project_point_impl, kind)


def _project_impl(
    x, target, iterations, max_step, scale, residual_tol, gradient_eps, halvings,
    geometry, support, centers, reach2, code,
):
    """project_to_level, one point at a time (each point's iterations are independent)."""
    for i in range(x.shape[0]):
        px, py, pz, _, _, _, _ = project_point(  # noqa: F821  (bound by specialized)
            x[i, 0], x[i, 1], x[i, 2], target[i], iterations, max_step, scale, residual_tol,
            gradient_eps, halvings, geometry, support, centers, reach2, code,
        )
        x[i, 0], x[i, 1], x[i, 2] = px, py, pz
