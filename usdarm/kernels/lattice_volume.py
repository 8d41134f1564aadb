"""V(s): the volume inside f = T of a chain or sheet muscle with its radii scaled by s,
measured on the world lattice without building a mesh (docs/DESIGN.md §3).

``LatticeVolume``    built once per shape: the lattice points near each primitive with their
                     squared normalized distances; each V(s) is then a re-sum of the field
                     function and a cut of the cells at the surface (marching tetrahedra), about
                     20x cheaper per evaluation than polygonize. volume_hold's default measure.
``lattice_spacing``  the cell size of that measure for a rest shape.
"""

from __future__ import annotations

import threading

import numba
import numpy as np

from .fields import field_function, field_of_squared
from .muscles import ChainShape, EllipsoidShape, MuscleShape
from .polygonize import PAD_CELLS
from .tolerances import PLANE_SLOPE_EPS, SCALE_SLACK_REL
from .primitives import (
    PACKED_SEGMENTS,
    PACKED_SHELLS,
    PACKED_TRIANGLES,
    _packed_segment_to,
    _packed_shell,
    _packed_triangle,
    pack_segments,
    pack_triangles,
    specialized,
)

__all__ = [
    "LATTICE_CELLS_ACROSS",
    "LATTICE_MAX_RESOLUTION",
    "LATTICE_MIN_RESOLUTION",
    "LATTICE_REACH",
    "LatticeVolume",
    "lattice_spacing",
]

#: A LatticeVolume is built for scales up to this (then rebuilt for a larger one): the paper's
#: rule leaves the sample's muscles within a few per cent of their volume.
LATTICE_REACH = 1.15
#: Cells across the thinnest radius of a muscle, and the coarsest and finest lattices (cells
#: along the solid's longest side; the finest binds for a 0.4 cm tendon end on a 34 cm chain).
#: At these spacings the sample's volume ratios agree with a 10-cells-per-radius reference
#: within 0.41 % (brachioradialis; the sheets 0.02 to 0.31 %).
LATTICE_CELLS_ACROSS = 1.7
LATTICE_MIN_RESOLUTION = 27
LATTICE_MAX_RESOLUTION = 110


def lattice_spacing(shape: MuscleShape) -> float:
    """Cell size (stage units) of the lattice measure for a (rest) shape: LATTICE_CELLS_ACROSS
    cells across its thinnest radius, between LATTICE_MIN_RESOLUTION and
    LATTICE_MAX_RESOLUTION cells along the solid's longest side."""
    box = shape.bounds(shape.threshold)
    longest = float(np.max(box[1] - box[0]))
    sizes = shape.axes[1:] if isinstance(shape, EllipsoidShape) else shape.radii
    wanted = float(np.min(sizes)) / LATTICE_CELLS_ACROSS
    return float(np.clip(wanted, longest / LATTICE_MAX_RESOLUTION, longest / LATTICE_MIN_RESOLUTION))


# lattice volume: marching tetrahedra on the world lattice, vertices on the surface
#
# The cube of every lattice cell is cut into the six tetrahedra of its Kuhn (Freudenthal)
# decomposition along the diagonal corner 0 -> corner 7; where f - T changes sign along one of
# their edges, the surface crosses it at the root of the cubic Hermite interpolant of f and
# df/dt at the edge's ends (a linear guess and _CROSSING_ITERATIONS bracketed Newton steps).
# Inside each tetrahedron the part with f > T is then a corner tetrahedron, its complement, or
# a prism, whose volume is a product of the edge fractions (the 2-above formula is the prism
# cut into three tetrahedra). The result is the volume of a closed polyhedron whose vertices
# lie on the surface (to the cubic's accuracy), continuous in the field values.
#
# The field at the lattice points comes from pairs (lattice point, primitive) within reach of
# the primitive's support, found once per shape with their squared normalized distance u and
# its gradient: for any scale s of the radii, G(u / s^2) is the primitive's term, so V(s) is a
# re-sum of G over the pairs and a cut of the cells (no distance is computed again).

#: Cube corners 0..7 as (x, y, z) bits; the 19 edges of its Kuhn decomposition (12 cube
#: edges, 6 face diagonals, the body diagonal) as corner pairs; its six tetrahedra as corners.
_CUBE_OFFSETS = np.array([[(c >> 0) & 1, (c >> 1) & 1, (c >> 2) & 1] for c in range(8)], np.float64)
_KUHN_TETS = np.array(
    [[0, 1, 3, 7], [0, 1, 5, 7], [0, 2, 3, 7], [0, 2, 6, 7], [0, 4, 5, 7], [0, 4, 6, 7]], np.int64
)
_KUHN_EDGES = np.array(
    sorted({(min(a, b), max(a, b)) for t in _KUHN_TETS for a in t for b in t if a != b}), np.int64
)
_EDGE_OF = np.full((8, 8), -1, np.int64)
for _e, (_a, _b) in enumerate(_KUHN_EDGES):
    _EDGE_OF[_a, _b] = _EDGE_OF[_b, _a] = _e


def _cut_tables():
    """Per above-pattern of a cell's corners (bit c: corner c has f > T), the lookups of
    _lattice_volume's cut: the cut edges (n,) count, (256, 19) edge numbers and (256, 19, 2)
    corners (above, below); per tetrahedron, _tet_inside's case (256, 6) (0: none above, 1: all,
    2: one, 3: three, 4: two) and its edges (256, 6, 4) in _tet_inside's order (one: a0b0,
    a0b1, a0b2; three: a0b0, a1b0, a2b0; two: p1 = a0b0, p2 = a0b1, q1 = a1b0, q2 = a1b1)."""
    n_edges = len(_KUHN_EDGES)
    count = np.zeros(256, np.int64)
    edges = np.zeros((256, n_edges), np.int64)
    ends = np.zeros((256, n_edges, 2), np.int64)
    case = np.zeros((256, len(_KUHN_TETS)), np.int64)
    tet_edges = np.zeros((256, len(_KUHN_TETS), 4), np.int64)
    for mask in range(256):
        above = [(mask >> c) & 1 == 1 for c in range(8)]
        for e, (a, b) in enumerate(_KUHN_EDGES):
            if above[a] != above[b]:
                edges[mask, count[mask]] = e
                ends[mask, count[mask]] = (a, b) if above[a] else (b, a)
                count[mask] += 1
        for t, tet in enumerate(_KUHN_TETS):
            up = [c for c in tet if above[c]]
            down = [c for c in tet if not above[c]]
            if len(up) == 4:
                case[mask, t] = 1
            elif len(up) == 1:
                case[mask, t] = 2
                tet_edges[mask, t, :3] = [_EDGE_OF[up[0], b] for b in down]
            elif len(up) == 3:
                case[mask, t] = 3
                tet_edges[mask, t, :3] = [_EDGE_OF[a, down[0]] for a in up]
            elif len(up) == 2:
                case[mask, t] = 4
                tet_edges[mask, t] = [
                    _EDGE_OF[up[0], down[0]], _EDGE_OF[up[0], down[1]],
                    _EDGE_OF[up[1], down[0]], _EDGE_OF[up[1], down[1]],
                ]
    return count, edges, ends, case, tet_edges


_CUT_COUNT, _CUT_EDGES, _CUT_ENDS, _TET_CASE, _TET_EDGES = _cut_tables()
#: (d^2, x - nearest) of a lattice point to primitive j of each packed kind (the fill's ``nearest``)
_NEAREST = {
    PACKED_SEGMENTS: _packed_segment_to, PACKED_TRIANGLES: _packed_triangle, PACKED_SHELLS: _packed_shell,
}
#: Bracketed Newton steps of an edge crossing after the linear guess. Two measured best on the
#: sample's muscles at the lattice spacing (volume ratios within 0.3 % of a 10-cells-per-radius
#: reference where one step leaves 1.7 % on the deltoid; more steps change little).
_CROSSING_ITERATIONS = 2


@numba.njit(cache=True, nogil=True)
def _crossing(fa, da, fb, db, threshold, iterations):
    """Fraction t in [0, 1] along an edge from a (f > T) to b (f <= T) where the cubic Hermite
    interpolant of (f, df/dt) at both ends equals T: linear guess, then bracketed Newton."""
    t = (fa - threshold) / (fa - fb)
    lo, hi = 0.0, 1.0
    for _ in range(iterations):
        t2 = t * t
        t3 = t2 * t
        value = (
            (2.0 * t3 - 3.0 * t2 + 1.0) * fa + (t3 - 2.0 * t2 + t) * da
            + (3.0 * t2 - 2.0 * t3) * fb + (t3 - t2) * db - threshold
        )
        if value > 0.0:
            lo = t
        else:
            hi = t
        slope = (6.0 * t2 - 6.0 * t) * (fa - fb) + (3.0 * t2 - 4.0 * t + 1.0) * da + (3.0 * t2 - 2.0 * t) * db
        step = t - value / slope if slope < 0.0 else -1.0
        t = step if lo < step < hi else 0.5 * (lo + hi)
    return t


@numba.njit(cache=True, nogil=True)
def _tet_inside(above, te, tet, edge_of):
    """Fraction of a tetrahedron (corners tet (4,)) on the side f > T, from the corners' above
    flags (8,) and the crossing fraction te (19,) of each cut edge, measured from its corner
    above. _lattice_volume does this through _cut_tables' lookups (tested equal)."""
    # stable partition: corners above first
    a0 = a1 = a2 = b0 = b1 = b2 = 0
    n_up = 0
    n_down = 0
    for i in range(4):
        c = tet[i]
        if above[c]:
            if n_up == 0:
                a0 = c
            elif n_up == 1:
                a1 = c
            else:
                a2 = c
            n_up += 1
        else:
            if n_down == 0:
                b0 = c
            elif n_down == 1:
                b1 = c
            else:
                b2 = c
            n_down += 1
    if n_up == 0:
        return 0.0
    if n_up == 4:
        return 1.0
    if n_up == 1:  # a corner tetrahedron at a0
        return te[edge_of[a0, b0]] * te[edge_of[a0, b1]] * te[edge_of[a0, b2]]
    if n_up == 3:  # all but a corner tetrahedron at b0
        return 1.0 - (
            (1.0 - te[edge_of[a0, b0]]) * (1.0 - te[edge_of[a1, b0]]) * (1.0 - te[edge_of[a2, b0]])
        )
    # two above (a0, a1), two below (b0, b1): a prism, as three tetrahedra
    p1 = te[edge_of[a0, b0]]
    p2 = te[edge_of[a0, b1]]
    q1 = te[edge_of[a1, b0]]
    q2 = te[edge_of[a1, b1]]
    return p1 * p2 * (1.0 - q2) + p1 * q2 * (1.0 - q1) + q1 * q2


@numba.njit(cache=True, nogil=True)
def _slab(nx, ny, nz, c, r, lo, hi):
    """Index range [first, last] of k in [lo, hi] with |c + nz * k| < r, for a plane term
    c + nz * k (first > last: none)."""
    if nz > PLANE_SLOPE_EPS or nz < -PLANE_SLOPE_EPS:
        k0 = (-r - c) / nz
        k1 = (r - c) / nz
        if k0 > k1:
            k0, k1 = k1, k0
        return max(lo, int(np.floor(k0))), min(hi, int(np.ceil(k1)))
    if c < r and c > -r:
        return lo, hi
    return 1, 0


def _lattice_fill_impl(geometry, support, reach, lo, hi, first, counts, h, idx, u, w, planes, lift):
    """Pairs (lattice point, primitive) closer than reach * support: flat grid index, u = d^2 /
    R^2 and w = 2 h (x - nearest) / R^2, the gradient of u per cell. With ``planes``
    (triangles) only the lattice points of a box within reach of the primitive's plane are
    visited, each within its reach plus lift[j] (a smooth sheet's shell rises off its plane by
    its patch's height; 0 for flat triangles). Returns the number of pairs. Compiled per kind by primitives.specialized, where
    ``nearest`` is that kind's distance (d^2, x - nearest) = nearest(x, y, z, geometry, j, r2)."""
    n = 0
    ny, nz = counts[1], counts[2]
    for j in range(geometry.shape[0]):
        r = reach * support[j]
        r2 = r * r
        inv = 1.0 / (support[j] * support[j])
        c = 2.0 * inv * h
        plane = planes and geometry[j, 21] != 0.0
        for i0 in range(lo[j, 0], hi[j, 0] + 1):
            x = (first[0] + i0) * h
            for i1 in range(lo[j, 1], hi[j, 1] + 1):
                y = (first[1] + i1) * h
                k_lo, k_hi = lo[j, 2], hi[j, 2]
                if plane:
                    # n.(p - a) at p = (x, y, (first_z + k) h): c0 + n_z h k
                    c0 = (
                        (x - geometry[j, 0]) * geometry[j, 9] + (y - geometry[j, 1]) * geometry[j, 10]
                        + (first[2] * h - geometry[j, 2]) * geometry[j, 11]
                    )
                    k_lo, k_hi = _slab(0.0, 0.0, geometry[j, 11] * h, c0, r + lift[j], k_lo, k_hi)
                for i2 in range(k_lo, k_hi + 1):
                    z = (first[2] + i2) * h
                    d2, rx, ry, rz = nearest(x, y, z, geometry, j, r2)  # noqa: F821
                    if d2 < r2:
                        idx[n] = (i0 * ny + i1) * nz + i2
                        u[n] = d2 * inv
                        w[n, 0] = c * rx
                        w[n, 1] = c * ry
                        w[n, 2] = c * rz
                        n += 1
    return n


@numba.njit(cache=True, nogil=True)
def _lattice_compact(idx, u, w, n, counts, slot, mark):
    """Number the lattice points the pairs touch (in first-touch order), regroup the pairs by
    point (stable: each point keeps its primitives' order) and list the cells with any touched
    corner. Returns (start (count + 1,), u, w of the regrouped pairs, cells (c, 8) compact
    corner numbers with -1 for an untouched corner (f = 0 there)).

    slot (>= nx ny nz,) int32 all -1 and mark (>= nx ny nz,) uint8 all 0 are work arrays of
    the whole grid, handed back in that state (only the entries used are reset: no pass over
    the grid)."""
    nx, ny, nz = counts[0], counts[1], counts[2]
    points = np.empty(n, np.int64)
    per_point = np.zeros(n + 1, np.int64)
    count = 0
    for p in range(n):
        gi = idx[p]
        if slot[gi] < 0:
            slot[gi] = count
            points[count] = gi
            count += 1
        per_point[slot[gi] + 1] += 1
    start = np.cumsum(per_point[: count + 1])
    fill = start[:count].copy()
    u_out = np.empty(n)
    w_out = np.empty((n, 3))
    for p in range(n):
        q = slot[idx[p]]
        at = fill[q]
        fill[q] += 1
        u_out[at] = u[p]
        w_out[at, 0] = w[p, 0]
        w_out[at, 1] = w[p, 1]
        w_out[at, 2] = w[p, 2]
    # cells, numbered by their corner 0, found through the points they hold
    cells = np.empty(8 * count, np.int64)
    n_cells = 0
    syz = ny * nz
    for c in range(count):
        gi = points[c]
        i0 = gi // syz
        i1 = (gi // nz) % ny
        i2 = gi % nz
        for corner in range(8):
            j0 = i0 - (corner & 1)
            j1 = i1 - ((corner >> 1) & 1)
            j2 = i2 - ((corner >> 2) & 1)
            if j0 < 0 or j1 < 0 or j2 < 0 or j0 >= nx - 1 or j1 >= ny - 1 or j2 >= nz - 1:
                continue
            cell = (j0 * ny + j1) * nz + j2
            if mark[cell] == 0:
                mark[cell] = 1
                cells[n_cells] = cell
                n_cells += 1
    corners = np.empty((n_cells, 8), np.int32)
    for q in range(n_cells):
        cell = cells[q]
        for corner in range(8):
            gi = cell + (corner & 1) * syz + ((corner >> 1) & 1) * nz + ((corner >> 2) & 1)
            corners[q, corner] = slot[gi]
    for c in range(count):
        slot[points[c]] = -1
    for q in range(n_cells):
        mark[cells[q]] = 0
    return start, u_out, w_out, corners


@numba.njit(cache=True, nogil=True)
def _nearest_pairs(start, u, w):
    """Per lattice point (pairs start[q]:start[q + 1], regrouped) its pair of smallest u only:
    (start (count + 1,), u (count,), w (count, 3)), the field of a union (a smooth sheet)."""
    count = start.shape[0] - 1
    u_out = np.empty(count)
    w_out = np.empty((count, 3))
    for q in range(count):
        best = start[q]
        for p in range(start[q] + 1, start[q + 1]):
            if u[p] < u[best]:
                best = p
        u_out[q] = u[best]
        w_out[q, 0], w_out[q, 1], w_out[q, 2] = w[best, 0], w[best, 1], w[best, 2]
    return np.arange(count + 1), u_out, w_out


@numba.njit(cache=True, nogil=True)
def _lattice_volume(
    start, u, w, corners, inv_s2, code, threshold, iterations, f, g, need, cut, offsets,
    edges, crossings, cut_count, cut_edges, cut_ends, tet_case, tet_edges,
):
    """Volume in cells of the polyhedron {f > T} of the scaled shape (inv_s2 = 1 / s^2).

    A lattice edge is shared by up to four cut cells (a cube edge; a face diagonal by two): its
    crossing is computed once, in crossings (count, 8), indexed by the edge's lower
    end and its direction (the corner bits it adds: every Kuhn edge goes from a corner to a
    superset of its bits), and reused -- the same inputs, so the same numbers. An empty
    crossings (0, 8) computes every crossing where it is used (the reference). cut_count ...
    tet_edges: _cut_tables(), the cut edges and tetrahedron cases of each above-pattern."""
    count = start.shape[0] - 1
    cached = crossings.shape[0] > 0
    for q in range(count):  # the field at every touched point
        value = 0.0
        for p in range(start[q], start[q + 1]):
            value += field_of_squared(code, u[p] * inv_s2)[0]
        f[q] = value
    total = 0.0
    n_cut = 0
    need[:count] = 0
    for c in range(corners.shape[0]):  # full and empty cells; the cut ones, listed
        n_above = 0
        for corner in range(8):
            q = corners[c, corner]
            if q >= 0 and f[q] > threshold:
                n_above += 1
        if n_above == 0:
            continue
        if n_above == 8:
            total += 1.0
            continue
        cut[n_cut] = c
        n_cut += 1
        for corner in range(8):
            q = corners[c, corner]
            if q >= 0:
                need[q] = 1
    for q in range(count):  # gradients where a crossing is interpolated
        if need[q]:
            if cached:
                for d in range(8):
                    crossings[q, d] = -1.0  # not computed in this evaluation
            gx = gy = gz = 0.0
            for p in range(start[q], start[q + 1]):
                slope = field_of_squared(code, u[p] * inv_s2)[1] * inv_s2
                gx += slope * w[p, 0]
                gy += slope * w[p, 1]
                gz += slope * w[p, 2]
            g[q, 0], g[q, 1], g[q, 2] = gx, gy, gz
    # each cut cell through the tables of its above-pattern (_cut_tables): _tet_inside's and
    # the edge loop's arithmetic, in their order, without their per-cell case analysis
    cf = np.empty(8)
    te = np.empty(edges.shape[0])
    for i in range(n_cut):
        c = cut[i]
        mask = 0
        for corner in range(8):
            q = corners[c, corner]
            cf[corner] = f[q] if q >= 0 else 0.0
            if cf[corner] > threshold:
                mask |= 1 << corner
        for slot in range(cut_count[mask]):
            e = cut_edges[mask, slot]
            low = corners[c, edges[e, 0]] if cached else -1
            direction = edges[e, 0] ^ edges[e, 1]
            if low >= 0:
                known = crossings[low, direction]
                if known >= 0.0:
                    te[e] = known
                    continue
            a, b = cut_ends[mask, slot, 0], cut_ends[mask, slot, 1]
            ex = offsets[b, 0] - offsets[a, 0]
            ey = offsets[b, 1] - offsets[a, 1]
            ez = offsets[b, 2] - offsets[a, 2]
            qa, qb = corners[c, a], corners[c, b]
            da = db = 0.0
            if qa >= 0:
                da = g[qa, 0] * ex + g[qa, 1] * ey + g[qa, 2] * ez
            if qb >= 0:
                db = g[qb, 0] * ex + g[qb, 1] * ey + g[qb, 2] * ez
            te[e] = _crossing(cf[a], da, cf[b], db, threshold, iterations)
            if low >= 0:
                crossings[low, direction] = te[e]
        part = 0.0
        for t in range(tet_case.shape[1]):
            kind = tet_case[mask, t]
            if kind == 0:
                continue
            if kind == 1:
                part += 1.0
            elif kind == 2:  # a corner tetrahedron at the one corner above
                part += te[tet_edges[mask, t, 0]] * te[tet_edges[mask, t, 1]] * te[tet_edges[mask, t, 2]]
            elif kind == 3:  # all but a corner tetrahedron at the one corner below
                part += 1.0 - (
                    (1.0 - te[tet_edges[mask, t, 0]]) * (1.0 - te[tet_edges[mask, t, 1]])
                    * (1.0 - te[tet_edges[mask, t, 2]])
                )
            else:  # a prism, as three tetrahedra
                p1 = te[tet_edges[mask, t, 0]]
                p2 = te[tet_edges[mask, t, 1]]
                q1 = te[tet_edges[mask, t, 2]]
                q2 = te[tet_edges[mask, t, 3]]
                part += p1 * p2 * (1.0 - q2) + p1 * q2 * (1.0 - q1) + q1 * q2
        total += part / 6.0
    return total


_WORK = threading.local()


def _work(name: str, shape: tuple, dtype, fill=None) -> np.ndarray:
    """A C-contiguous view of shape ``shape`` into this thread's work array ``name``, grown
    (by a quarter more than asked) when too small and otherwise reused: a lattice's pairs and
    grid take megabytes, which fresh each time cost more in page faults than the kernels'
    work on them. ``fill``: the array's value when (re)allocated, which its users restore."""
    arrays = _WORK.__dict__.setdefault("arrays", {})
    array = arrays.get(name)
    if array is None or array.shape[0] < shape[0]:
        rows = max(shape[0], int(1.25 * shape[0]), 1)
        array = np.empty((rows,) + tuple(shape[1:]), dtype)
        if fill is not None:
            array[...] = fill
        arrays[name] = array
    return array[: shape[0]]


class LatticeVolume:
    """V(s), the volume inside f = T of ``shape.scaled(s)`` for any s <= ``reach``, measured on
    the world lattice of ``spacing`` (marching tetrahedra with the vertices on the surface; see
    the section's comment).

    Built once per shape: the lattice points within reach * support of each primitive, with
    the squared normalized distance and its gradient per (point, primitive) pair. V(s) then
    only re-sums the field function and cuts the cells that straddle the surface.

    shape : ChainShape or TriangleMeshShape.   spacing : cell size, stage units.
    reach : the largest scale s that ``volume`` accepts (the grid covers shape.scaled(reach)).
    share_crossings : compute each lattice edge's crossing once per volume for the cut cells
        sharing it (False: in each of them; the same numbers, about 8 % slower on the sample).
    """

    def __init__(self, shape: MuscleShape, spacing: float, reach: float = 1.0, *,
                 iterations: int = _CROSSING_ITERATIONS, share_crossings: bool = True):
        if isinstance(shape, EllipsoidShape):
            raise TypeError("LatticeVolume measures chains and meshes; an ellipsoid is analytic")
        self.shape = shape
        self.spacing = h = float(spacing)
        self.reach = float(reach)
        self.iterations = int(iterations)
        self.threshold = float(shape.threshold)
        self.code = field_function(shape.field_function).code
        box = shape.scaled(self.reach).bounds(self.threshold)
        first = (np.floor(box[0] / h) - PAD_CELLS).astype(np.int64)
        counts = (np.ceil(box[1] / h) + PAD_CELLS - first).astype(np.int64) + 1
        if isinstance(shape, ChainShape):
            kind, geometry, support, _, _ = pack_segments(shape.points[:-1], shape.points[1:], shape.support)
            ends = [geometry[:, 0:3], geometry[:, 0:3] + geometry[:, 3:6]]
        elif shape.smooth:
            kind, geometry, support, _, _ = shape.shells()
            ends = list(shape.corners)
        else:
            a, b, c = shape.corners
            kind, geometry, support, _, _ = pack_triangles(a, b, c, shape.support)
            ends = [a, b, c]
        radius = (self.reach * support)[:, None]
        if kind == PACKED_SHELLS:
            radius = radius + geometry[:, 28:29]  # each shell rises off its plane by its height
        low = np.minimum.reduce(ends) - radius
        high = np.maximum.reduce(ends) + radius
        lo = np.maximum(np.ceil(low / h).astype(np.int64) - first, 0)
        hi = np.minimum(np.floor(high / h).astype(np.int64) - first, counts - 1)
        capacity = int(np.prod(np.maximum(hi - lo + 1, 0), axis=1).sum())
        # the pairs' and the grid's work arrays are the thread's, reused by every lattice
        idx = _work("idx", (capacity,), np.int64)
        u = _work("u", (capacity,), np.float64)
        w = _work("w", (capacity, 3), np.float64)
        grid = int(np.prod(counts))
        fill = specialized(_lattice_fill_impl, kind, nearest=_NEAREST[kind])
        lift = geometry[:, 28].copy() if kind == PACKED_SHELLS else np.zeros(len(geometry))
        n = fill(geometry, support, self.reach, lo, hi, first, counts, h, idx, u, w, kind != PACKED_SEGMENTS, lift)
        self._start, self._u, self._w, self._corners = _lattice_compact(
            idx, u, w, n, counts, _work("slot", (grid,), np.int32, -1), _work("mark", (grid,), np.uint8, 0)
        )
        if kind == PACKED_SHELLS:
            # the union of shells: a point's field is its nearest shell's (C decreases in u)
            self._start, self._u, self._w = _nearest_pairs(self._start, self._u, self._w)
        count = len(self._start) - 1
        self.points = count
        self.cells = len(self._corners)
        # each lattice edge's crossing, computed once per volume for the cells sharing it
        # (share_crossings=False: in every cell, the reference; the same numbers)
        self._share_crossings = bool(share_crossings)

    def volume(self, s: float = 1.0) -> float:
        """Volume (stage units cubed) inside f = T of shape.scaled(s), 0 < s <= reach."""
        s = float(s)
        if not 0.0 < s <= self.reach * (1.0 + SCALE_SLACK_REL):
            raise ValueError(f"scale {s} outside (0, {self.reach}] of this lattice")
        # per-evaluation work arrays, the thread's (each evaluation sets what it reads)
        count = self.points
        cells = _lattice_volume(
            self._start, self._u, self._w, self._corners, 1.0 / (s * s), self.code,
            self.threshold, self.iterations, _work("f", (count,), np.float64),
            _work("g", (count, 3), np.float64), _work("need", (count,), np.uint8),
            _work("cut", (self.cells,), np.int64), _CUBE_OFFSETS, _KUHN_EDGES,
            _work("crossings", (count if self._share_crossings else 0, 8), np.float64),
            _CUT_COUNT, _CUT_EDGES, _CUT_ENDS, _TET_CASE, _TET_EDGES,
        )
        return cells * self.spacing**3
