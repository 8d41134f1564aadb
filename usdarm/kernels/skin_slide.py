"""Skin sliding: spreading the stretch and squash of a deformed skin over its surface.

Skinning and muscles decide WHERE the skin surface is at a frame; they also drag
each vertex along with its joints, so where the weights change fast (a flexed
elbow's crease, the top of an abducted shoulder) a few edges take all the
compression -- squashed 5 to 40 times -- while their neighbours keep their
length. Real skin slides over what lies under it. ``SkinSlide`` moves each
vertex over the deformed surface (onto the tangent plane at the deformed vertex
nearest to it, which it walks to as it slides), so the surface keeps its
shape, while every edge whose length left
[rest / BAND, rest * BAND] pulls (stretched) or pushes (squashed) its two ends
back toward that band: Jacobi iterations of those edge forces, averaged over
each vertex's edges, with heavy-ball momentum (damped over the last few iterations).

Exactness: at rest and under rigid motion every edge is in the band, every
force is exactly 0 and the skin is returned unchanged, bit for bit. The forces
are continuous in the deformed points, so the result moves continuously with
the pose; there is no state carried between frames (a frame's result does not
depend on which frames came before), and each iteration updates all vertices
from the previous iterate, so the result does not depend on thread count.

On the sample bound with the arm hanging (python tools/skin_report.py, 80 iterations, every
frame, with the upper arm's hold): worst squash over the animation 38x under LBS, 1.7x slid;
worst stretch 7.9x, 2.4x slid (the armpit with the arm raised, which needs the stretch spread
over tens of centimetres). The A-pose sample: 28x -> 1.7x and 6.3x -> 2.1x. The price: faces
that fold over (face normal against its corners' mean normal), about 110 of 59k at full
flexion or abduction, inside the elbow's crease (5 without sliding): the crease has too little
area for its edges, and they are either squashed or folded.

A fold limit (SkinSlide(fold_limit=degrees), arm:slideFoldLimit; one angle for every vertex or
one per vertex, 180 where a vertex has none) halves a step that would turn a face around the
moving vertex past that vertex's angle from the face's orientation on the deformed skin, up to
FOLD_HALVINGS times, then refuses it: the crease keeps more of its squash and its
faces stop folding through one another (the sample at full flexion, 45 degrees: skin faces
crossing another 492 -> 297, LBS 238; worst arm stretch 1.42x -> 1.66x, LBS 3.48x). The test
reads the neighbours' current positions, which are the previous iterate's (Jacobi), so it
holds for each step against its neighbours' last positions, not for their simultaneous
steps: it keeps faces from folding, not every face to the limit.

A limit keeps the crease's squash where sliding would have spread it by folding, and around
the elbow's contact, whose compressed layer only sliding spreads, a few edges keep 4-42x
squash and 3x stretch. SkinSlide(fold_release=ratio), arm:slideFoldRelease, releases the
limit at a vertex while one of its edges is more than that ratio off its rest length
(stretched or squashed), so no edge stays further off than about the ratio where sliding can
spread it, and the limit holds everywhere else (the sample with the contact, limits 60 / 90 and
a release at 2: worst edge 2.07x stretched, 2.00x squashed; crossing faces at full flexion 278,
LBS 238, free sliding 492).

Plain numpy + numba; no USD.
"""

from __future__ import annotations

import numba
import numpy as np

from .meshes import checked_indices, narrow_offsets, sort_csr_rows, vertex_normal_at, vertex_triangles
from .tolerances import SLIDE_BAND, SLIDE_SQUARED_MARGIN, SLIDE_TINY_SQUARE

#: Edges within [rest / BAND, rest * BAND] exert no force.
BAND = SLIDE_BAND
#: Fraction of the mean edge force applied per iteration. The mean over a vertex's edges is a
#: normalized graph Laplacian (eigenvalues below 2, about 1.5 on a triangle mesh) and heavy-ball
#: iterations with momentum b are stable for STEP * eigenvalue < 2 (1 + b), so with 0.9 up to
#: about 1.9 even on a bipartite graph. The sample at 90 degrees' abduction, 80 iterations: worst
#: stretch 2.39x (3.42x with 0.4), for about 1.3 times the cost of 0.4.
STEP = 1.6
#: Heavy-ball momentum: each iteration also repeats MOMENTUM times the previous one's move, so
#: the stretch spreads over many rings in few iterations (the sample's armpit at 60 iterations:
#: worst stretch 5.9x without, 3.7x with 0.9).
MOMENTUM = 0.9
#: The last TAIL iterations use TAIL_MOMENTUM instead: heavy-ball iterations oscillate about the
#: solution, and stopping mid-swing leaves a crease over- or under-spread (elbow squash at frame
#: 18: 1.74x with full momentum to the end, 1.54x with this tail).
TAIL = 10
TAIL_MOMENTUM = 0.5


#: Most steps of the walk that keeps each sliding vertex's anchor (its nearest deformed vertex).
ANCHOR_WALK = 64
#: An anchor's normal must agree with the vertex's own (cosine at least this).
ANCHOR_FACING = 0.7


@numba.njit(cache=True, nogil=True, inline="always")
def _surely_in_band(squared, rest, band_lo_sq, band_hi_sq):
    """True when an edge of squared length ``squared`` is certainly within [rest / BAND,
    rest * BAND] as the exact test (sqrt, then compare) decides it: most edges are, and this
    skips their square root and division. band_lo_sq = BAND^-2 (1 + margin), band_hi_sq =
    BAND^2 (1 - margin); the margins exceed the roundings of both tests, so an edge it
    accepts the exact test accepts too (undecided ones, near a bound, go to the exact test:
    the result is bit for bit the same). Tiny or huge rest lengths (r^2 not a normal
    float) are left to the exact test."""
    r2 = rest * rest
    return SLIDE_TINY_SQUARE < r2 < 1.0 / SLIDE_TINY_SQUARE and squared <= r2 * band_hi_sq and squared >= r2 * band_lo_sq


# not inlined: numba keeps (atomic) reference counts of an inlined call's array arguments at
# each call, and this is needed once per vertex per frame (callers test slot_of[v] >= 0 first)
@numba.njit(cache=True, nogil=True)
def _new_slot(v, points, x, previous, has_normal, anchor, mark, slot_of, vertex_of, used):
    """Gives vertex v (which has none) a slot in the compact per-vertex arrays and returns it:
    at its deformed position with no velocity, its own anchor, no normal yet, unmarked. The
    caller keeps room (used[0] below the arrays' length)."""
    s = slot_of[v]
    if s < 0:
        s = used[0]
        used[0] = s + 1
        slot_of[v] = s
        vertex_of[s] = v
        for c in range(3):
            x[s, c] = points[v, c]
            previous[s, c] = points[v, c]
        anchor[s] = v
        has_normal[s] = False
        mark[s] = -1
    return s


@numba.njit(cache=True, nogil=True)
def _grown_rows(a, capacity, used):
    """a's first used rows in a new (capacity, columns) array (the rest unset)."""
    grown = np.empty((capacity, a.shape[1]), dtype=a.dtype)
    grown[:used] = a[:used]
    return grown


@numba.njit(cache=True, nogil=True)
def _grown(a, capacity, used):
    """a's first used entries in a new (capacity,) array (the rest unset)."""
    grown = np.empty(capacity, dtype=a.dtype)
    grown[:used] = a[:used]
    return grown


#: Slots the compact per-vertex arrays of _slide_iterations start with (they double as needed).
_FIRST_SLOTS = 4096


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _off_band_vertices(points, indptr, neighbours, rest_length, band_lo_sq, band_hi_sq, band):
    """The vertices on an off-band edge: (slot_of, count, lo, hi, most_edges) with slot_of[v]
    -2 for those (count of them, all in [lo, hi]) and -1 elsewhere, or empty when there are
    none (most frames have some; at rest and under rigid motion none); most_edges: the most
    edges at a vertex."""
    n = points.shape[0]
    slot_of = np.empty(0, dtype=np.int32)
    count = 0
    most_edges = 0
    lo = n
    hi = -1
    # each undirected edge once (from its lower end): its length is the same from both ends
    for i in range(n):
        most_edges = max(most_edges, indptr[i + 1] - indptr[i])
        for k in range(indptr[i], indptr[i + 1]):
            j = neighbours[k]
            if j < i:
                continue
            dx = points[j, 0] - points[i, 0]
            dy = points[j, 1] - points[i, 1]
            dz = points[j, 2] - points[i, 2]
            squared = dx * dx + dy * dy + dz * dz
            rest = rest_length[k]
            if _surely_in_band(squared, rest, band_lo_sq, band_hi_sq):
                continue
            length = np.sqrt(squared)
            if length > rest * band or length < rest / band:
                if slot_of.shape[0] == 0:
                    slot_of = np.full(n, -1, dtype=np.int32)
                if slot_of[i] == -1:
                    slot_of[i] = -2
                    count += 1
                if slot_of[j] == -1:
                    slot_of[j] = -2
                    count += 1
                lo = min(lo, i)
                hi = max(hi, j)
    return slot_of, count, lo, hi, most_edges

#: A step that would turn a face around the vertex by more than arm:slideFoldLimit from its
#: deformed orientation is halved up to this many times, then refused.
FOLD_HALVINGS = 3


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _keeps_faces(i, px, py, pz, ix, iy, iz, x, slot_of, points, triangles, corner_indptr, corner_triangles, fold_cos):
    """True when every face around vertex i, with i moved from (ix, iy, iz) to (px, py, pz) and
    its other corners at their current positions (x where they have a slot, else points),
    keeps its normal within the angle whose cosine is fold_cos of the same face's normal on
    the deformed points, or turns back toward it (a face already past the limit may unfold)."""
    for s in range(corner_indptr[i], corner_indptr[i + 1]):
        t = corner_triangles[s]
        # the corners in turn from i: (i, b, c) keeps the face's orientation
        k = 0
        while triangles[t, k] != i:
            k += 1
        b = triangles[t, (k + 1) % 3]
        c = triangles[t, (k + 2) % 3]
        sb = slot_of[b]
        if sb >= 0:
            bx, by, bz = x[sb, 0], x[sb, 1], x[sb, 2]
        else:
            bx, by, bz = points[b, 0], points[b, 1], points[b, 2]
        sc = slot_of[c]
        if sc >= 0:
            cx, cy, cz = x[sc, 0], x[sc, 1], x[sc, 2]
        else:
            cx, cy, cz = points[c, 0], points[c, 1], points[c, 2]
        ux, uy, uz = bx - px, by - py, bz - pz
        vx, vy, vz = cx - px, cy - py, cz - pz
        nx, ny, nz = uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx
        ux, uy, uz = points[b, 0] - points[i, 0], points[b, 1] - points[i, 1], points[b, 2] - points[i, 2]
        vx, vy, vz = points[c, 0] - points[i, 0], points[c, 1] - points[i, 1], points[c, 2] - points[i, 2]
        n0x, n0y, n0z = uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx
        dot = nx * n0x + ny * n0y + nz * n0z
        size = np.sqrt((nx * nx + ny * ny + nz * nz) * (n0x * n0x + n0y * n0y + n0z * n0z))
        if dot <= fold_cos * size:
            # past the limit: refused unless the face turns back toward its deformed
            # orientation (the same face with i where it is now turned further)
            ux, uy, uz = bx - ix, by - iy, bz - iz
            vx, vy, vz = cx - ix, cy - iy, cz - iz
            mx, my, mz = uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx
            now_dot = mx * n0x + my * n0y + mz * n0z
            now_size = np.sqrt((mx * mx + my * my + mz * mz) * (n0x * n0x + n0y * n0y + n0z * n0z))
            if dot * now_size <= now_dot * size:
                return False
    return True


# error_model "numpy": its divisions are guarded (no ZeroDivisionError to raise), so the
# check numba adds is dropped
@numba.njit(cache=True, nogil=True, error_model="numpy")
def _step_active(first, size, room, stamp, lo, hi, active, x, y, previous, normals, has_normal, anchor, mark, slot_of,
                 vertex_of, used, points, triangles, corner_indptr, corner_triangles, indptr, neighbours, rest_length,
                 step, band, band_lo_sq, band_hi_sq, momentum, fold_cos, fold_release):
    """One iteration's steps of active[first:size] into y, marking (mark == stamp) the next
    iteration's active vertices within [lo, hi]: returns (where it stopped, lo, hi), stopping
    early when fewer than room slots are left (the caller grows the arrays and goes on).

    The step is written out here rather than called inline: numba keeps (atomic) reference
    counts of an inlined call's array arguments, once per call (a fifth of the time on the
    sample; over half where the arrays are reassigned, as they are where they grow).

    Vertex i's step (edge forces + momentum) is put back onto the deformed surface: onto the
    tangent plane at the deformed vertex nearest to it (its anchor, found by walking the mesh
    from the previous anchor), so a vertex that slides far over a curved surface (an arm) stays
    on it to within about edge^2 / radius instead of leaving along its first tangent plane. A
    neighbour j's current position is x[slot_of[j]] where it has a slot, else its deformed one
    (points[j]: a vertex without a slot has never moved). Each walked vertex whose normal is
    needed gets a slot: at most ANCHOR_WALK * (most edges at a vertex), within room."""
    n = points.shape[0]
    capacity = x.shape[0]
    for p in range(first, size):
        if capacity < n and used[0] + room > capacity:
            return p, lo, hi
        i = active[p]
        si = slot_of[i]
        start, stop = indptr[i], indptr[i + 1]
        xi0, xi1, xi2 = x[si, 0], x[si, 1], x[si, 2]
        if stop == start:
            y[si, 0], y[si, 1], y[si, 2] = xi0, xi1, xi2
            continue
        fx = 0.0
        fy = 0.0
        fz = 0.0
        most_off = 1.0  # the largest of length / rest and rest / length over i's off-band edges
        for k in range(start, stop):
            j = neighbours[k]
            sj = slot_of[j]
            if sj >= 0:
                dx = x[sj, 0] - xi0
                dy = x[sj, 1] - xi1
                dz = x[sj, 2] - xi2
            else:
                dx = points[j, 0] - xi0
                dy = points[j, 1] - xi1
                dz = points[j, 2] - xi2
            squared = dx * dx + dy * dy + dz * dz
            rest = rest_length[k]
            if _surely_in_band(squared, rest, band_lo_sq, band_hi_sq):
                continue
            length = np.sqrt(squared)
            if length > rest * band:
                excess = length - rest * band
                if length > most_off * rest:
                    most_off = length / rest
            elif length < rest / band:
                excess = length - rest / band
                if length * most_off < rest:
                    most_off = rest / length if length > 0.0 else np.inf
            else:
                continue
            if length > 0.0:
                scale = excess / length
                fx += scale * dx
                fy += scale * dy
                fz += scale * dz
        scale = step / (stop - start)
        qx = xi0 + scale * fx + momentum * (xi0 - previous[si, 0])
        qy = xi1 + scale * fy + momentum * (xi1 - previous[si, 1])
        qz = xi2 + scale * fz + momentum * (xi2 - previous[si, 2])
        if anchor[si] == i and qx == points[i, 0] and qy == points[i, 1] and qz == points[i, 2]:
            # still at its deformed position (the edge of the moving region: no force, no
            # velocity): the walk would stay at i (distance 0) and the projection move it by
            # 0 * normal, so out is q, without the walk or i's normal
            y[si, 0] = qx
            y[si, 1] = qy
            y[si, 2] = qz
            moved = qx != xi0 or qy != xi1 or qz != xi2
        else:
            if not has_normal[si]:
                normals[si, 0], normals[si, 1], normals[si, 2] = vertex_normal_at(i, points, corner_indptr,
                                                                                  corner_triangles, triangles)
                has_normal[si] = True
            a = anchor[si]
            sa = slot_of[a]  # the anchor always has a slot: its normal was needed to choose it
            dx = points[a, 0] - qx
            dy = points[a, 1] - qy
            dz = points[a, 2] - qz
            best_d = dx * dx + dy * dy + dz * dz
            for _ in range(ANCHOR_WALK):
                best = a  # best_d is a's: computed above, or as a neighbour in the previous step
                best_slot = sa
                for k in range(indptr[a], indptr[a + 1]):
                    j = neighbours[k]
                    dx = points[j, 0] - qx
                    dy = points[j, 1] - qy
                    dz = points[j, 2] - qz
                    d = dx * dx + dy * dy + dz * dz
                    if d < best_d:
                        sj = slot_of[j]
                        if sj < 0:
                            sj = _new_slot(j, points, x, previous, has_normal, anchor, mark, slot_of, vertex_of, used)
                        if not has_normal[sj]:
                            normals[sj, 0], normals[sj, 1], normals[sj, 2] = vertex_normal_at(
                                j, points, corner_indptr, corner_triangles, triangles)
                            has_normal[sj] = True
                        # never onto a part of the surface that faces away (the far side of a crease)
                        facing = (normals[sj, 0] * normals[si, 0] + normals[sj, 1] * normals[si, 1]
                                  + normals[sj, 2] * normals[si, 2])
                        if facing >= ANCHOR_FACING:
                            best = j
                            best_slot = sj
                            best_d = d
                if best == a:
                    break
                a = best
                sa = best_slot
            anchor[si] = a
            nx, ny, nz = normals[sa, 0], normals[sa, 1], normals[sa, 2]
            along = (qx - points[a, 0]) * nx + (qy - points[a, 1]) * ny + (qz - points[a, 2]) * nz
            ox = qx - along * nx
            oy = qy - along * ny
            oz = qz - along * nz
            if fold_cos.shape[0] > 0 and fold_cos[i] >= -1.0 and not (fold_release > 0.0 and most_off > fold_release):
                # a step that folds a face over is halved, then refused (unless the limit is
                # released at i: an edge of i's is further off its rest length than fold_release)
                keeps = False
                for _ in range(FOLD_HALVINGS + 1):
                    if _keeps_faces(i, ox, oy, oz, xi0, xi1, xi2, x, slot_of, points, triangles, corner_indptr, corner_triangles,
                                    fold_cos[i]):
                        keeps = True
                        break
                    ox = xi0 + 0.5 * (ox - xi0)
                    oy = xi1 + 0.5 * (oy - xi1)
                    oz = xi2 + 0.5 * (oz - xi2)
                if not keeps:
                    ox, oy, oz = xi0, xi1, xi2
            y[si, 0] = ox
            y[si, 1] = oy
            y[si, 2] = oz
            moved = ox != xi0 or oy != xi1 or oz != xi2
        if moved:
            # marked here, while its row is in cache, rather than in a second pass
            if mark[si] != stamp:
                mark[si] = stamp
                lo = min(lo, i)
                hi = max(hi, i)
            for k in range(indptr[i], indptr[i + 1]):
                j = neighbours[k]
                sj = slot_of[j]
                if sj < 0:
                    sj = _new_slot(j, points, x, previous, has_normal, anchor, mark, slot_of, vertex_of, used)
                if mark[sj] != stamp:
                    mark[sj] = stamp
                    lo = min(lo, j)
                    hi = max(hi, j)
    return size, lo, hi


@numba.njit(cache=True, nogil=True)
def _next_active(size, stamp, lo, hi, active, x, y, previous, mark, slot_of):
    """Ends an iteration: its steps (y) become the current iterate; returns the next active set's
    size, written to active in increasing vertex order (a scan of the marked span, cheaper than
    sorting)."""
    for a in range(size):
        s = slot_of[active[a]]
        previous[s, 0] = x[s, 0]
        previous[s, 1] = x[s, 1]
        previous[s, 2] = x[s, 2]
        x[s, 0] = y[s, 0]
        x[s, 1] = y[s, 1]
        x[s, 2] = y[s, 2]
    size = 0
    for v in range(lo, hi + 1):
        s = slot_of[v]
        if s >= 0 and mark[s] == stamp:
            active[size] = v
            size += 1
    return size


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _slide_iterations(points, triangles, corner_indptr, corner_triangles, indptr, neighbours, rest_length,
                      iterations, step, band, momentum, tail, tail_momentum, fold_cos, fold_release,
                      first_slots=_FIRST_SLOTS, overwrite=False):
    """Jacobi iterations with momentum, each over the vertices whose step can be non-zero: those
    that moved in the previous iteration and their neighbours (a vertex whose whole one-ring
    stood still keeps its force, which is 0 if it stood still itself, and has no velocity), starting from the vertices on an
    off-band edge; normals only where an anchor needs one. The same result as iterating every
    vertex (to rounding), at the cost of the moving region only (1,000 to 4,000 of the sample's
    29,670 vertices). Serial: over so few vertices threads cost more than they save (3 to 10x
    slower with 2 threads).

    Memory: only the vertices that are ever active or walked over (1 to 15 % of a skin) have
    state, in compact arrays (slot_of[v]: v's slot, -1 for none; given in the order first
    needed, grown by doubling), so a frame costs its (n,) int32 slot map and the returned copy
    rather than eight (n,)-long arrays (57 MB at 490k vertices).

    A vertex's step reads only the previous iterate and its own anchor (normals are a cache of
    values fixed for the frame), so the order the active vertices are visited in does not
    change the result; they are visited in increasing order for memory locality. first_slots:
    the compact arrays' least first length (tests: a small one makes them grow); overwrite:
    the result is written into ``points`` once the iterations are done (which read it to the
    end) rather than into a copy."""
    n = points.shape[0]
    if iterations <= 0:
        return points
    band_lo_sq = (1.0 / band) ** 2 * (1.0 + SLIDE_SQUARED_MARGIN)
    band_hi_sq = band * band * (1.0 - SLIDE_SQUARED_MARGIN)
    slot_of, count, lo, hi, most_edges = _off_band_vertices(points, indptr, neighbours, rest_length, band_lo_sq,
                                                            band_hi_sq, band)
    if count == 0:
        return points
    # the most slots one vertex's step can add: its neighbours' (marked) and the anchor walk's
    room = (ANCHOR_WALK + 1) * most_edges + 1
    capacity = min(n, max(first_slots, 2 * count + room))
    x = np.empty((capacity, 3))
    y = np.empty((capacity, 3))  # read only where this iteration wrote it
    previous = np.empty((capacity, 3))
    normals = np.empty((capacity, 3))  # read only where has_normal
    has_normal = np.empty(capacity, dtype=np.bool_)
    anchor = np.empty(capacity, dtype=np.int32)
    # mark[s] == iteration + 1: the slot's vertex is active in the next iteration (moved, or
    # next to one that did); -1 (given with the slot): not yet
    mark = np.empty(capacity, dtype=np.int32)
    vertex_of = np.empty(capacity, dtype=np.int32)
    active = np.empty(capacity, dtype=np.int32)
    used = np.zeros(1, dtype=np.int64)
    size = 0
    for v in range(lo, hi + 1):
        if slot_of[v] == -2:
            slot_of[v] = -1
            _new_slot(v, points, x, previous, has_normal, anchor, mark, slot_of, vertex_of, used)
            active[size] = v
            size += 1
    for iteration in range(iterations):
        if size == 0:
            break
        m = momentum if iteration < iterations - tail else tail_momentum
        stamp = iteration + 1
        lo = n
        hi = -1
        done = 0
        while True:
            done, lo, hi = _step_active(done, size, room, stamp, lo, hi, active, x, y, previous, normals, has_normal,
                                        anchor, mark, slot_of, vertex_of, used, points, triangles, corner_indptr,
                                        corner_triangles, indptr, neighbours, rest_length, step, band, band_lo_sq,
                                        band_hi_sq, m, fold_cos, fold_release)
            if done == size:
                break
            capacity = min(n, max(2 * capacity, used[0] + room))
            x, y, previous, normals = (_grown_rows(x, capacity, used[0]), _grown_rows(y, capacity, used[0]),
                                       _grown_rows(previous, capacity, used[0]),
                                       _grown_rows(normals, capacity, used[0]))
            has_normal, anchor, mark, vertex_of, active = (
                _grown(has_normal, capacity, used[0]), _grown(anchor, capacity, used[0]),
                _grown(mark, capacity, used[0]), _grown(vertex_of, capacity, used[0]), _grown(active, capacity, size))
        size = _next_active(size, stamp, lo, hi, active, x, y, previous, mark, slot_of)
    result = points if overwrite else points.copy()
    for s in range(used[0]):
        v = vertex_of[s]
        result[v, 0] = x[s, 0]
        result[v, 1] = x[s, 1]
        result[v, 2] = x[s, 2]
    return result


@numba.njit(cache=True, nogil=True)
def _edge_csr(edges, rest, n):
    """Each vertex's edge neighbours as CSR, (indptr (n + 1,) int64, neighbours (2e,) int32,
    rest_length (2e,) float64): a counting sort of the (e, 2) undirected edges, each row in
    increasing neighbour order (as a lexsort of the directed pairs gives; unique_edges' sorted
    rows come out sorted already), and each entry's rest length as np.linalg.norm sums it. Two
    passes over the edges and no (2e, 2) int64 pair arrays to sort: a fraction of the memory."""
    e = edges.shape[0]
    indptr = np.zeros(n + 1, dtype=np.int64)
    for q in range(e):
        indptr[edges[q, 0] + 1] += 1
        indptr[edges[q, 1] + 1] += 1
    for v in range(n):
        indptr[v + 1] += indptr[v]
    fill = indptr[:n].copy()
    neighbours = np.empty(2 * e, dtype=np.int32)
    for q in range(e):
        a, b = edges[q, 0], edges[q, 1]
        neighbours[fill[a]] = b
        fill[a] += 1
        neighbours[fill[b]] = a
        fill[b] += 1
    sort_csr_rows(indptr, neighbours)
    rest_length = np.empty(2 * e)
    for v in range(n):
        for k in range(indptr[v], indptr[v + 1]):
            j = neighbours[k]
            dx = rest[j, 0] - rest[v, 0]
            dy = rest[j, 1] - rest[v, 1]
            dz = rest[j, 2] - rest[v, 2]
            rest_length[k] = np.sqrt(dx * dx + dy * dy + dz * dz)
    return indptr, neighbours, rest_length


class SkinSlide:
    """Slides one skin mesh's vertices over its deformed surface (module doc).

    rest_points (n, 3), edges (e, 2) unique undirected, triangles (t, 3) for the normals;
    vertex_faces: meshes.vertex_triangles(triangles, n) when the caller has it.
    ``apply(points)`` returns (n, 3), a new array (``points`` itself when no edge is off band);
    ``apply(points, overwrite=True)`` writes the result into ``points`` where it is a float64
    C-contiguous array (a caller's own, which it gives up): the same values, one (n, 3) array
    less at once (11 MB at 490k vertices, per frame in flight).
    """

    def __init__(self, rest_points: np.ndarray, edges: np.ndarray, triangles: np.ndarray, iterations: int, *,
                 vertex_faces: tuple | None = None, fold_limit: float | np.ndarray | None = None,
                 fold_release: float | None = None):
        rest = np.ascontiguousarray(rest_points, dtype=np.float64).reshape(-1, 3)
        n = len(rest)
        self.iterations = int(iterations)
        # the fold limit is released at a vertex one of whose edges is more than fold_release
        # times longer or shorter than at rest (None or 0: never); above BAND, or every edge
        # that exerts a force would release it
        if fold_release is not None and fold_release != 0.0 and not fold_release > BAND:
            raise ValueError(f"fold_release must exceed BAND = {BAND} (or be 0 / None: never), got {fold_release}")
        self.fold_release = float(fold_release or 0.0)
        # a step of vertex i may turn a face around it by at most fold_limit[i] degrees from its
        # deformed orientation (one number for every vertex, or (n,); None or 180 and more: no
        # limit there): fold_cos[i] its cosine, below -1 where there is no test, and empty
        # where no vertex has a limit
        self.fold_cos = np.zeros(0)
        if fold_limit is not None:
            limit = np.broadcast_to(np.asarray(fold_limit, dtype=np.float64), (n,))
            if (limit < 180.0).any():
                self.fold_cos = np.where(limit < 180.0, np.cos(np.radians(np.minimum(limit, 180.0))), -2.0)
        self.triangles = checked_indices(triangles, n, "triangles").reshape(-1, 3)
        edges = checked_indices(edges, n, "edges").reshape(-1, 2)
        self.indptr, self.neighbours, self.rest_length = _edge_csr(edges, rest, n)
        self.indptr = narrow_offsets(self.indptr)
        # the triangles around each vertex (CSR), for normals where a vertex slides
        # (vertex_faces: the caller's meshes.vertex_triangles of these triangles, shared)
        self.corner_indptr, self.corner_triangles = vertex_faces or vertex_triangles(self.triangles, n)

    def apply(self, points: np.ndarray, *, overwrite: bool = False) -> np.ndarray:
        points = np.ascontiguousarray(points, dtype=np.float64)
        if self.iterations <= 0:
            return points
        return _slide_iterations(points, self.triangles, self.corner_indptr, self.corner_triangles, self.indptr,
                                 self.neighbours, self.rest_length, self.iterations, STEP, BAND, MOMENTUM,
                                 min(TAIL, self.iterations), TAIL_MOMENTUM, self.fold_cos, self.fold_release,
                                 _FIRST_SLOTS, bool(overwrite))
