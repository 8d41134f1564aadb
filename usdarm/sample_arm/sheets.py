"""The sample's sheet muscles (S^T): small triangle meshes laid under the skin, following its curvature."""

from __future__ import annotations

import numpy as np

from ..kernels.muscles import TriangleMeshShape
from ..muscle_spec import KIND_TRIANGLE
from .muscles import FIELD_FUNCTION, THRESHOLD, sample_muscle
from .skeleton import ANTERIOR, ARM_DISTAL, ARM_LATERAL, _arm
from .skin import skin_signed_distance

#: Clearance (cm) kept between a sheet muscle's iso-surface and the skin at rest: small, so that
#: the skin over the sheet still lies inside the sheet's field (f > ALPHA) and binds to it.
_SHEET_CLEARANCE = 0.25


def _sheet_field(points, tris, vertex_radii, x):
    """(n,) field of a smooth sheet (iso radii ``vertex_radii`` per vertex, Wyvill, T = 0.5) at
    points x (n, 3): the union of its triangles' curved shells (kernels.muscles.TriangleMeshShape)."""
    shape = TriangleMeshShape(points, tris, vertex_radii=vertex_radii, field_function=FIELD_FUNCTION,
                              threshold=THRESHOLD)
    return shape.field(np.asarray(x, dtype=np.float64))


def _skin_value_and_gradient(p):
    """((n,), (n, 3)) skin signed distance and its central-difference gradient at points p."""
    e = 1e-3 * np.eye(3)
    v = skin_signed_distance(np.concatenate([p] + [p + e[k] for k in range(3)] + [p - e[k] for k in range(3)]))
    v = v.reshape(7, len(p))
    return v[0], (v[1:4] - v[4:7]).T / 2e-3


def _skin_normals(p):
    """(n, 3) unit outward normals of the skin's implicit surface near points p (n, 3)."""
    g = _skin_value_and_gradient(p)[1]
    return g / np.linalg.norm(g, axis=1, keepdims=True)


def _lay_sheet(place, tris, n_points, vertex_radii, free):
    """Points (n, 3) of a sheet laid under the skin so that its TRUE iso-surface clears the skin.

    place(depth (n,)) -> (n, 3) puts each vertex ``depth`` under the skin (vertices not in
    ``free``, e.g. insertions deep inside the arm, stay where ``place`` puts them). Start: the
    iso height of a smooth sheet over a vertex, its radius, plus the clearance. Then, a few times
    over: at every vertex, edge midpoint and face centroid, find the sheet's iso-surface along
    the skin normal, read the skin's signed distance there, and push the vertices of any sample
    that is short of the clearance deeper by the shortfall.
    """
    tris = np.asarray(tris)
    depth = np.asarray(vertex_radii, dtype=np.float64) + _SHEET_CLEARANCE
    edges = np.unique(np.sort(np.vstack([tris[:, [0, 1]], tris[:, [1, 2]], tris[:, [2, 0]]]), axis=1), axis=0)
    # samples as (m, 3) vertex-weight rows over up to three vertices
    idx = np.vstack([np.stack([np.arange(n_points)] * 3, 1), np.c_[edges, edges[:, :1]], tris])
    wts = np.vstack([np.tile([1.0, 0.0, 0.0], (n_points, 1)), np.tile([0.5, 0.5, 0.0], (len(edges), 1)),
                     np.full((len(tris), 3), 1.0 / 3.0)])
    is_free = np.zeros(n_points, dtype=bool)
    is_free[free] = True
    use = is_free[idx].any(axis=1)
    idx, wts = idx[use], wts[use]
    radius = float(np.max(vertex_radii))
    for _ in range(4):
        points = place(depth)
        q = (points[idx] * wts[:, :, None]).sum(axis=1)
        n = _skin_normals(q)
        lo = np.zeros(len(q))
        hi = np.full(len(q), 4.0 * radius)
        for _ in range(16):  # the field decreases along the normal beyond the sheet
            mid = 0.5 * (lo + hi)
            inside = _sheet_field(points, tris, vertex_radii, q + mid[:, None] * n) > THRESHOLD
            lo, hi = np.where(inside, mid, lo), np.where(inside, hi, mid)
        short = skin_signed_distance(q + hi[:, None] * n) + _SHEET_CLEARANCE
        push = np.zeros(n_points)
        for c in range(3):
            np.maximum.at(push, idx[:, c], np.where(wts[:, c] > 0, short, 0.0))
        if push[is_free].max() <= 0.01:
            break
        depth = depth + np.where(is_free, np.maximum(push, 0.0), 0.0)
    return place(depth)


#: A sheet's iso radius at its origin and insertion rows, as a fraction of its belly's: the
#: muscle thins into its aponeurosis and tendon there.
SHEET_END_TAPER = 0.5


def _tapered_radii(t, radius):
    """(n,) vertex iso radii of a sheet whose vertices have row fractions t (n,): ``radius`` on
    the belly, SHEET_END_TAPER of it on the origin (t = 0) and insertion (t = 1) rows."""
    t = np.asarray(t, dtype=np.float64)
    return np.where((t > 0.0) & (t < 1.0), radius, SHEET_END_TAPER * radius)


def _under_skin(start, direction, depth):
    """(n, 3) points ``depth`` (n,) cm under the skin, found along rays from ``start`` (inside).

    The ray's exit through the skin is found by sampling; the point is then moved along the
    skin's distance gradient (Newton steps) until its signed distance is -depth, so the depth is
    measured along the surface normal, not along the (possibly oblique) ray.
    """
    start = np.asarray(start, dtype=np.float64).reshape(-1, 3)
    direction = np.asarray(direction, dtype=np.float64).reshape(-1, 3)
    direction = direction / np.linalg.norm(direction, axis=1, keepdims=True)
    depth = np.broadcast_to(np.asarray(depth, dtype=np.float64), (len(start),))
    step = 0.1
    t = np.arange(0.0, 25.0, step)
    pts = start[:, None, :] + t[None, :, None] * direction[:, None, :]
    d = skin_signed_distance(pts.reshape(-1, 3)).reshape(len(start), len(t))
    out = d > 0.0
    if not np.all(out.any(axis=1)) or np.any(out[:, 0]):
        raise ValueError("a sheet ray does not start inside the skin or never leaves it")
    i = np.argmax(out, axis=1)
    rows = np.arange(len(start))
    d0, d1 = d[rows, i - 1], d[rows, i]
    hit = t[i - 1] + step * d0 / (d0 - d1)
    p = start + (hit - depth)[:, None] * direction
    for _ in range(4):
        f, g = _skin_value_and_gradient(p)
        p = p - ((f + depth) / np.maximum((g * g).sum(1), 1e-6))[:, None] * g
    return p


def _grid_triangles(rows, cols, apex=False):
    """Triangles of a rows x cols vertex grid (row-major), optionally closed by one apex vertex
    after the grid. Wound counter-clockwise seen from outside for the sheets below."""
    tris = []
    for i in range(rows - 1):
        for j in range(cols - 1):
            a, b, c, d = i * cols + j, i * cols + j + 1, (i + 1) * cols + j, (i + 1) * cols + j + 1
            tris += [(a, c, d), (a, d, b)]
    if apex:
        k = rows * cols
        base = (rows - 1) * cols
        tris += [(base + j, k, base + j + 1) for j in range(cols - 1)]
    return np.array(tris, dtype=np.int64)


#: Rays start this far (cm) back from their guess, inside the body, for the rows between a fan's ends.
_MIDDLE_RAY_BACK = 6.0


def _four_rows(origin_row, origin_dirs, insertion_row, insertion_dirs, depth):
    """(24, 3) points of a 4 x 6 sheet: the origin row, two rows laid under the skin a third and two
    thirds of the way to the insertion row (along blended ray directions), and the insertion row.
    depth: (4, 6) cm under the skin per vertex (the origin and insertion rows are already placed)."""
    rows = [origin_row]
    for i, t in ((1, 1.0 / 3.0), (2, 2.0 / 3.0)):
        guess = (1 - t) * origin_row + t * insertion_row
        d = (1 - t) * origin_dirs + t * insertion_dirs
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        rows.append(_under_skin(guess - _MIDDLE_RAY_BACK * d, d, depth[i]))
    return np.vstack(rows + [insertion_row])


def _sheet_muscle(name, origin_role, origin_point, insertion_role, insertion_point, points, tris, vertex_radii, t,
                  note):
    points = np.asarray(points, dtype=np.float64)
    corners = points[tris]
    areas = 0.5 * np.linalg.norm(np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]), axis=1)
    vertex_radii = np.asarray(vertex_radii, dtype=np.float64)
    return sample_muscle(name, KIND_TRIANGLE, origin_role, origin_point, insertion_role, insertion_point,
                         points=points, triangles=tris, vertex_radii=vertex_radii, t=t,
                         approx_volume=(2.0 * areas * vertex_radii[tris].mean(axis=1)).sum(), note=note)


_DELTOID_RADIUS = 0.7
_PECTORALIS_RADIUS = 0.75
_TRAPEZIUS_RADIUS = 0.6


def _deltoid():
    """Deltoid: a fan over the shoulder from the clavicle / acromion / scapular spine (origin row,
    attached to AC) converging on the deltoid tuberosity (apex, attached to GH)."""
    r = _DELTOID_RADIUS
    tris = _grid_triangles(3, 7, apex=True)[:, ::-1].copy()  # normals out, toward the skin
    # origin row: rays from the humeral head, 35 deg above horizontal, around the shoulder from
    # the scapular spine (back, phi < 0) over the acromion to the lateral clavicle (front); then
    # two rows around the upper humerus (horizontal rays from its axis) narrowing to the apex
    starts, dirs = [], []
    for s, span, el in ((0.5, 95.0, 35.0), (3.5, 80.0, 0.0), (8.0, 50.0, 0.0)):
        phi = np.radians(np.linspace(-span, span, 7))
        e = np.radians(el)
        dirs.append(np.cos(e) * (np.cos(phi)[:, None] * ARM_LATERAL + np.sin(phi)[:, None] * ANTERIOR)
                    - np.sin(e) * ARM_DISTAL)
        starts.append(np.repeat(_arm(s)[None], 7, axis=0))
    starts, dirs = np.vstack(starts), np.vstack(dirs)
    apex = _arm(13.0, 1.1 + r + 0.15, 0.0)  # on the deltoid tuberosity (lateral humerus)

    def place(depth):
        return np.vstack([_under_skin(starts, dirs, depth[:21]), apex[None]])

    t = np.r_[np.zeros(7), np.full(7, 0.4), np.full(7, 0.7), 1.0]
    radii = _tapered_radii(t, r)
    points = _lay_sheet(place, tris, 22, radii, np.arange(21))
    origin = _arm(-3.2, 1.2, -0.6)  # acromion (lateral border), the middle of the origin line
    return _sheet_muscle("deltoid", "AC", origin, "GH", apex, points, tris, radii, t,
                         "Holzbaur et al. 2007: ~15% of the limb's muscle volume, 200-250 cm^3; paper volume sum 2 A r")


def _pectoralis():
    """Pectoralis major: a fan on the front of the chest from the medial clavicle and sternum
    (origin column, attached to the thorax) to the humerus' intertubercular groove (GH)."""
    r = _PECTORALIS_RADIUS
    tris = _grid_triangles(4, 6)[:, ::-1].copy()  # normals out, toward the skin
    # origin: medial half of the clavicle, the sternum, the 5th costal cartilage (top to bottom)
    ox = np.array([6.5, 3.8, 1.6, 1.4, 1.6, 3.2])
    oy = np.array([143.3, 143.0, 140.5, 137.5, 134.0, 130.5])
    odir = np.stack([np.sin(np.radians(ox * 1.5)), np.zeros(6), np.cos(np.radians(ox * 1.5))], 1)
    ostart = np.stack([ox, oy, np.zeros(6)], 1)
    # insertion: lateral lip of the intertubercular groove, a 5 cm line on the front of the humerus
    # (under the anterior deltoid; the fibres do not twist here)
    ins = np.array([_arm(s, -0.3, 1.6 + r + 0.1) for s in np.linspace(5.0, 9.5, 6)])
    idir = np.tile(np.array([0.3, 0.0, 1.0]) / np.hypot(0.3, 1.0), (6, 1))

    def place(depth):
        depth = depth.reshape(4, 6)
        origin_row = _under_skin(ostart, odir, depth[0])
        return _four_rows(origin_row, odir, ins, idir, depth)

    t = np.repeat([0.0, 1.0 / 3.0, 2.0 / 3.0, 1.0], 6)
    radii = _tapered_radii(t, r)
    points = _lay_sheet(place, tris, 24, radii, np.arange(18))
    origin = points[2:4].mean(axis=0)  # manubrium / body of the sternum
    return _sheet_muscle("pectoralisMajor", "thorax", origin, "GH", ins.mean(axis=0), points, tris, radii, t,
                         "chosen ~300 cm^3 (clavicular + sternocostal heads); paper volume sum 2 A r")


def _trapezius():
    """Trapezius (upper and middle fibres): from the spine (origin column, thorax) to the lateral
    clavicle, acromion and scapular spine (insertion row, attached to AC)."""
    r = _TRAPEZIUS_RADIUS
    tris = _grid_triangles(4, 6)  # normals out, toward the skin
    oy = np.array([150.0, 148.0, 146.0, 144.0, 141.5, 139.0])  # nuchal ligament, C7 .. T3
    odir = np.tile([0.0, 0.0, -1.0], (6, 1))
    ostart = np.stack([np.zeros(6), oy, np.zeros(6)], 1)
    ins_guess = np.array([
        [13.0, 145.0, -0.8],  # lateral third of the clavicle
        [16.0, 145.0, -2.2],  # acromion
        [14.6, 143.8, -4.0],  # spine of the scapula ...
        [12.0, 142.4, -5.6],
        [10.0, 141.3, -6.6],
        [8.3, 140.3, -7.2],  # ... to its root
    ])
    idir = np.array([[0.15, 1.0, 0.25], [0.3, 1.0, -0.2], [0.2, 0.9, -0.6], [0.1, 0.6, -0.9],
                     [0.05, 0.35, -1.0], [0.0, 0.2, -1.0]])
    idir /= np.linalg.norm(idir, axis=1, keepdims=True)

    def place(depth):
        depth = depth.reshape(4, 6)
        origin_row = _under_skin(ostart, odir, depth[0])
        ins_row = _under_skin(ins_guess - 3.0 * idir, idir, depth[3])
        return _four_rows(origin_row, odir, ins_row, idir, depth)

    t = np.repeat([0.0, 1.0 / 3.0, 2.0 / 3.0, 1.0], 6)
    radii = _tapered_radii(t, r)
    points = _lay_sheet(place, tris, 24, radii, np.arange(24))
    origin = points[1:3].mean(axis=0)  # spinous processes C7 - T1
    insertion = points[19].copy()  # acromion
    return _sheet_muscle("trapezius", "thorax", origin, "AC", insertion, points, tris, radii, t,
                         "chosen ~190 cm^3 (upper + middle fibres, one side); paper volume sum 2 A r")
