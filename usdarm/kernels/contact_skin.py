"""Contact between the skin's body parts: skinned vertices that end up inside another part are
brought back to the contact surface between the two, so the skin meets itself instead of
crossing itself (the forearm pressing the biceps, the upper arm against the chest).

After Vaillant et al., "Implicit Skinning" (2013): one field per body part fitted at bind time to
the rest skin, carried rigidly by the part's joint, and each vertex moved along field gradients
from its skinned position. Here a part is the skin region whose vertices one joint dominates
(largest skinning weight); its field is a signed distance (stage units, negative inside) sampled
on a grid in the rest pose:

    phi_p(y) = max(d(y), c_p(y))

d is the signed distance to the closed rest skin, c_p the signed distance (negative inside) to
the part's cell, the grid points whose nearest rest vertex is the part's (Euclidean distance
transforms): it cuts the body into the part's solid. At a frame, phi_p is read at y = x S_p^-1 (S_p the part
joint's skinning transform), trilinearly. Vertex i of part a lies inside part b when
phi_b < min(phi_b at rest, 0) - tolerance; it then moves by Newton steps on

    g = phi_a - phi_b  toward  g = -gap

the surface where both parts' fields are equal, offset by half a gap to a's own side: the two
sheets of skin stop a gap apart on the contact surface instead of passing through each other.
A vertex that is not deeper inside any other part than at rest does not move, so the rest pose
and any rigid motion of the whole skeleton are exact. After the steps, the moves are averaged
with mesh neighbours a few times (tangential relaxation of the contact zone) and projected
again. Frames are independent.

Arrays: points (n, 3) float64 skeleton space; transforms (J, 4, 4) row-vector skinning
transforms (p' = [p, 1] @ S). No pxr.
"""

from __future__ import annotations

import numba
import numpy as np
import scipy.ndimage
from scipy.spatial import cKDTree

from . import meshes as kmeshes
from . import surface_distance as kdistance

#: Field value returned outside a part's grid (times the grid spacing): "far outside".
OUTSIDE = 1.0e3
#: |grad psi|^2 below this: too flat a field to step on.
WEAK = 0.25
#: A vertex moves when its contact field is this many grid steps below its rest value.
TOLERANCE = 0.05
#: The longest single step, in grid steps.
MAX_STEP = 4.0
#: cos(55 degrees): a contact step stops where the gradient turns more than that.
TURN = 0.574


@numba.njit(cache=True, inline="always")
def _sample(values, offset, origin, dims, h, y0, y1, y2):
    """(phi, dphi/dy (3,)) of one part's grid at rest-space point y, trilinear; OUTSIDE*h off-grid."""
    fx = (y0 - origin[0]) / h
    fy = (y1 - origin[1]) / h
    fz = (y2 - origin[2]) / h
    if not (fx >= 0.0 and fy >= 0.0 and fz >= 0.0 and fx < dims[0] - 1 and fy < dims[1] - 1
            and fz < dims[2] - 1):
        return OUTSIDE * h, 0.0, 0.0, 0.0
    i, j, k = int(fx), int(fy), int(fz)
    u, v, w = fx - i, fy - j, fz - k
    ny, nz = dims[1], dims[2]
    base = offset + (i * ny + j) * nz + k
    c000 = values[base]
    c001 = values[base + 1]
    c010 = values[base + nz]
    c011 = values[base + nz + 1]
    c100 = values[base + ny * nz]
    c101 = values[base + ny * nz + 1]
    c110 = values[base + ny * nz + nz]
    c111 = values[base + ny * nz + nz + 1]
    c00 = c000 + (c001 - c000) * w
    c01 = c010 + (c011 - c010) * w
    c10 = c100 + (c101 - c100) * w
    c11 = c110 + (c111 - c110) * w
    c0 = c00 + (c01 - c00) * v
    c1 = c10 + (c11 - c10) * v
    phi = c0 + (c1 - c0) * u
    gx = (c1 - c0) / h
    gy = ((c01 - c00) * (1.0 - u) + (c11 - c10) * u) / h
    dz0 = (c001 - c000) * (1.0 - v) + (c011 - c010) * v
    dz1 = (c101 - c100) * (1.0 - v) + (c111 - c110) * v
    gz = (dz0 * (1.0 - u) + dz1 * u) / h
    return phi, gx, gy, gz


@numba.njit(cache=True, inline="always")
def _field_now(values, offsets, origins, dims, h, inverse, part, x):
    """(phi, gradient in skeleton space (3,)) of part ``part`` at skeleton-space point x now."""
    m = inverse[part]
    y0 = x[0] * m[0, 0] + x[1] * m[1, 0] + x[2] * m[2, 0] + m[3, 0]
    y1 = x[0] * m[0, 1] + x[1] * m[1, 1] + x[2] * m[2, 1] + m[3, 1]
    y2 = x[0] * m[0, 2] + x[1] * m[1, 2] + x[2] * m[2, 2] + m[3, 2]
    phi, a, b, c = _sample(values, offsets[part], origins[part], dims[part], h, y0, y1, y2)
    g = np.empty(3)
    # y = x A + t: d phi / d x = A @ d phi / d y
    g[0] = m[0, 0] * a + m[0, 1] * b + m[0, 2] * c
    g[1] = m[1, 0] * a + m[1, 1] * b + m[1, 2] * c
    g[2] = m[2, 0] * a + m[2, 1] * b + m[2, 2] * c
    return phi, g


@numba.njit(cache=True)
def _psi(values, offsets, origins, dims, h, inverse, gap, a, x):
    """(psi, gradient (3,), whether a contact term is the max) of part a's contact field at x:
    psi = max(phi_a, max_b phi_a - phi_b + gap)."""
    phi_a, grad_a = _field_now(values, offsets, origins, dims, h, inverse, a, x)
    psi = phi_a
    grad = grad_a.copy()
    contact = False
    if phi_a > 0.5 * OUTSIDE * h:
        return psi, grad, contact
    for b in range(offsets.shape[0] - 1):
        if b == a:
            continue
        phi_b, grad_b = _field_now(values, offsets, origins, dims, h, inverse, b, x)
        t = phi_a - phi_b + gap
        if t > psi:
            psi = t
            grad = grad_a - grad_b
            contact = True
    return psi, grad, contact


@numba.njit(cache=True, parallel=True)
def _resolve(points, rows, own, target, values, offsets, origins, dims, h, inverse, gap, tolerance,
             max_step, steps, moved):
    for r in numba.prange(rows.shape[0]):
        x = points[rows[r]].copy()
        a = own[r]
        previous = np.zeros(3)
        for _ in range(steps):
            psi, d, contact = _psi(values, offsets, origins, dims, h, inverse, gap, a, x)
            # on a contact, to the contact surface from either side; elsewhere out only
            if psi > 0.5 * OUTSIDE * h or psi >= target[r] - tolerance and not contact:
                break
            if contact and abs(psi - target[r]) < tolerance:
                break
            dd = d @ d
            if dd < WEAK:
                break
            # the gradient turning from the previous step's: another part's surface; stop there
            pp = previous @ previous
            if pp > 0.0 and (d @ previous) < TURN * np.sqrt(dd * pp):
                break
            previous = d
            step = (target[r] - psi) / dd * d
            length = np.sqrt(step @ step)
            if length > max_step:
                step *= max_step / length
            x += step
            moved[r] = True
        points[rows[r]] = x


@numba.njit(cache=True)
def _relax(points, before, rows, moved, ptr, nbr, iterations):
    """Average the move (points - before) of the contact zone with its mesh neighbours."""
    n_rows = rows.shape[0]
    disp = np.zeros((n_rows, 3))
    for r in range(n_rows):
        disp[r] = points[rows[r]] - before[r]
    active = moved.copy()
    for _ in range(iterations):
        grown = active.copy()
        for r in range(n_rows):
            if active[r]:
                for s in range(ptr[r], ptr[r + 1]):
                    grown[nbr[s]] = True
        new = disp.copy()
        for r in range(n_rows):
            if not grown[r]:
                continue
            acc = disp[r].copy()
            count = 1.0
            for s in range(ptr[r], ptr[r + 1]):
                acc += disp[nbr[s]]
                count += 1.0
            new[r] = acc / count
        disp = new
        active = grown
    for r in range(n_rows):
        if active[r]:
            points[rows[r]] = before[r] + disp[r]
    return active


class ContactSkin:
    """Bind-time part fields of one skin and the per-frame contact pass (see the module doc).

    bind_points (n, 3) skeleton-space rest points; triangles (t, 3); dominant (n,) the joint
    (skin joint index) each vertex's largest weight belongs to; region (n,) bool: the vertices
    that form parts (others move as given and form no part). spacing: grid step, stage units.
    gap: the distance two sheets of skin keep at a contact. relax: neighbour averagings.
    """

    def __init__(self, bind_points, triangles, edges, dominant, region, *, spacing: float, gap: float,
                 min_part_vertices: int = 30, steps: int = 8, relax: int = 3):
        x = np.ascontiguousarray(bind_points, dtype=np.float64)
        self.spacing = float(spacing)
        self.gap = float(gap)
        self.steps = int(steps)
        self.relax_iterations = int(relax)
        region = np.asarray(region, dtype=bool)
        joints, counts = np.unique(dominant[region], return_counts=True)
        self.part_joints = joints[counts >= min_part_vertices].astype(np.int64)
        part_of = np.full(len(x), -1, dtype=np.int64)
        for p, j in enumerate(self.part_joints):
            part_of[region & (dominant == j)] = p
        self.rows = np.flatnonzero(part_of >= 0)
        self.own = part_of[self.rows]
        h = self.spacing
        pad = 4.0 * h
        origins, dims, offsets, values = [], [], [0], []
        region_rows = np.flatnonzero(region)
        # every region vertex's part (-1: a region vertex of no part), for the nearest-vertex labels
        tree = cKDTree(x[region_rows])
        labels_of = part_of[region_rows]
        for p in range(len(self.part_joints)):
            mine = x[part_of == p]
            lo = mine.min(axis=0) - pad
            hi = mine.max(axis=0) + pad
            n = np.maximum(np.ceil((hi - lo) / h).astype(np.int64) + 1, 2)
            axes = [lo[k] + h * np.arange(n[k]) for k in range(3)]
            grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
            d = kdistance.signed_distance(x, triangles, grid)
            # the part's cell: grid points whose nearest rest vertex is the part's; its signed
            # distance (negative inside) by Euclidean distance transforms of the cell and the rest
            cell = (labels_of[tree.query(grid)[1]] == p).reshape(tuple(n))
            cut = (scipy.ndimage.distance_transform_edt(cell, sampling=h)
                   - scipy.ndimage.distance_transform_edt(~cell, sampling=h))
            values.append(np.maximum(d, -cut.reshape(-1)).astype(np.float64))
            origins.append(lo)
            dims.append(n)
            offsets.append(offsets[-1] + len(grid))
        self.values = np.concatenate(values) if values else np.zeros(0)
        self.origins = np.array(origins, dtype=np.float64).reshape(-1, 3)
        self.dims = np.array(dims, dtype=np.int64).reshape(-1, 3)
        self.offsets = np.array(offsets, dtype=np.int64)
        # every part's field at every part vertex at rest
        identity = np.repeat(np.eye(4)[None], max(len(self.part_joints), 1), axis=0)
        self.rest_psi = _psi_all(x[self.rows], self.own, self.values, self.offsets, self.origins, self.dims,
                                 self.spacing, identity, self.gap)
        # the contact zone's mesh neighbours, in row numbers
        slot = np.full(len(x), -1, dtype=np.int64)
        slot[self.rows] = np.arange(len(self.rows))
        e = slot[np.asarray(edges, dtype=np.int64)]
        e = e[(e >= 0).all(axis=1)]
        adjacency = kmeshes.vertex_adjacency(len(self.rows), e)
        self.ptr = adjacency.indptr.astype(np.int64)
        self.nbr = adjacency.indices.astype(np.int64)

    def contact_field(self, points, transforms):
        """(r,) psi of every part vertex's own part at points (r, 3) (the rows' points), this frame."""
        inverse = np.linalg.inv(transforms[self.part_joints])
        return _psi_all(points, self.own, self.values, self.offsets, self.origins, self.dims, self.spacing,
                        inverse, self.gap)

    def apply(self, points: np.ndarray, transforms: np.ndarray) -> np.ndarray:
        """Resolve contacts in points (n, 3) skeleton space, in place; transforms (J, 4, 4) skin joints'."""
        if len(self.rows) == 0:
            return points
        inverse = np.linalg.inv(transforms[self.part_joints])
        before = points[self.rows].copy()
        moved = np.zeros(len(self.rows), dtype=np.bool_)
        args = (points, self.rows, self.own, self.rest_psi, self.values, self.offsets, self.origins, self.dims,
                self.spacing, inverse, self.gap, TOLERANCE * self.spacing, MAX_STEP * self.spacing, self.steps)
        _resolve(*args, moved)
        if self.relax_iterations and moved.any():
            _relax(points, before, self.rows, moved, self.ptr, self.nbr, self.relax_iterations)
            _resolve(*args, np.zeros_like(moved))
        return points


@numba.njit(cache=True, parallel=True)
def _psi_all(points, own, values, offsets, origins, dims, h, inverse, gap):
    out = np.empty(points.shape[0])
    for i in numba.prange(points.shape[0]):
        out[i] = _psi(values, offsets, origins, dims, h, inverse, gap, own[i], points[i])[0]
    return out
