"""The sample's skin: an implicit surface of tapered capsules, ellipsoids and two lofts, polygonized.

The implicit surface (approximate signed distances, negative inside, cm; smooth-min blended) is
polygonized by marching cubes and Taubin-smoothed: ~30k vertices. The torso runs from the waist
(flat, rounded cut at y = 103) to a neck stub (y = 152.5); the right shoulder is rounded off like a
mannequin's; the left arm (in an A-pose) stands clear of the chest below the armpit (the arm and
the torso blend only above y = 125-133), the hand is a mitten with a thumb. The skin over the biceps,
triceps, brachialis and brachioradialis is their own iso-surface grown by a thin fat layer, so
it bulges where they are; the sheets are laid a few mm under the skin.
"""

from __future__ import annotations

import numpy as np

from .muscles import _BICEPS, _BRACHIALIS, _BRACHIORADIALIS, _TRICEPS, THRESHOLD, WYVILL, _frame_from
from .skeleton import _GH, ANTERIOR, ARM_DISTAL, ARM_LATERAL, _arm

_BIG = 1.0e3


def _smin(a, b, k):
    """Polynomial smooth minimum with blend width k (k may be an array; k -> 0 is min)."""
    k = np.maximum(k, 1e-9)
    h = np.clip(0.5 + 0.5 * (b - a) / k, 0.0, 1.0)
    return b + (a - b) * h - k * h * (1.0 - h)


def _smax(a, b, k):
    return -_smin(-a, -b, k)


def _ellipse2(u, v, ru, rv):
    """Approximate distance to the ellipse (u/ru)^2 + (v/rv)^2 = 1 (a lower bound, exact on it)."""
    ru = np.maximum(ru, 0.02)
    rv = np.maximum(rv, 0.02)
    k0 = np.sqrt((u / ru) ** 2 + (v / rv) ** 2)
    k1 = np.sqrt((u / ru**2) ** 2 + (v / rv**2) ** 2)
    return np.where(k1 > 1e-12, k0 * (k0 - 1.0) / np.maximum(k1, 1e-12), -np.minimum(ru, rv))


def _hermite(x, knots, values):
    """C1 cubic interpolation through (knots, values) with finite-difference tangents, clamped."""
    knots = np.asarray(knots, dtype=np.float64)
    values = np.asarray(values, dtype=np.float64)
    n = len(knots)
    tang = np.empty(n)
    tang[1:-1] = (values[2:] - values[:-2]) / (knots[2:] - knots[:-2])
    tang[0] = tang[-1] = 0.0
    x = np.clip(x, knots[0], knots[-1])
    i = np.clip(np.searchsorted(knots, x, side="right") - 1, 0, n - 2)
    h = knots[i + 1] - knots[i]
    t = (x - knots[i]) / h
    t2, t3 = t * t, t * t * t
    return (
        (2 * t3 - 3 * t2 + 1) * values[i]
        + (t3 - 2 * t2 + t) * h * tang[i]
        + (-2 * t3 + 3 * t2) * values[i + 1]
        + (t3 - t2) * h * tang[i + 1]
    )


class _Prim:
    """One skin primitive: sdf(p (n, 3)) -> (n,), blend width (its smooth-min k with what came
    before it) and bbox (2, 3), outside which the primitive is farther than blend + 1 cm from its
    surface and is not evaluated."""

    def __init__(self, bbox, sdf, blend):
        self.bbox = np.asarray(bbox, dtype=np.float64)
        self.sdf = sdf
        self.blend = float(blend)


def _ellipsoid_prim(center, frame, semi, blend, grow=0.0):
    """Ellipsoid with rows of ``frame`` as its axes and semi-axes ``semi`` (+ grow)."""
    center = np.asarray(center, dtype=np.float64)
    frame = np.asarray(frame, dtype=np.float64)
    semi = np.asarray(semi, dtype=np.float64) + grow

    def sdf(p):
        q = (p - center) @ frame.T
        k0 = np.sqrt(((q / semi) ** 2).sum(-1))
        k1 = np.sqrt(((q / semi**2) ** 2).sum(-1))
        return k0 * (k0 - 1.0) / np.maximum(k1, 1e-12)

    half = np.sqrt(((frame * semi[:, None]) ** 2).sum(0)) + blend + 1.0
    return _Prim([center - half, center + half], sdf, blend)


def _round_cone_prim(a, b, ra, rb, blend, scale=None):
    """Tapered capsule from a (radius ra) to b (radius rb), exact distance (Quilez's sdRoundCone).

    scale: optional (frame (3,3), factors (3,)) anisotropic squash about a (distance bound kept by
    multiplying by the smallest factor).
    """
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)

    def cone(p, a, b):
        ba = b - a
        l2 = ba @ ba
        rr = ra - rb
        a2 = l2 - rr * rr
        il2 = 1.0 / l2
        pa = p - a
        y = pa @ ba
        z = y - l2
        x2 = ((pa * l2 - y[:, None] * ba) ** 2).sum(-1)
        y2 = y * y * l2
        z2 = z * z * l2
        k = np.sign(rr) * rr * rr * x2
        d_end = np.sqrt(x2 + z2) * il2 - rb
        d_start = np.sqrt(x2 + y2) * il2 - ra
        d_mid = (np.sqrt(np.maximum(x2 * a2 * il2, 0.0)) + y * rr) * il2 - ra
        return np.where(np.sign(z) * a2 * z2 > k, d_end, np.where(np.sign(y) * a2 * y2 < k, d_start, d_mid))

    if scale is None:
        sdf = lambda p: cone(p, a, b)  # noqa: E731
        grow = max(ra, rb)
    else:
        frame, fac = (np.asarray(x, dtype=np.float64) for x in scale)
        m = frame.T @ np.diag(1.0 / fac) @ frame  # squash in that frame about a

        def sdf(p):
            return cone((p - a) @ m + a, a, a + (b - a) @ m) * fac.min()

        grow = max(ra, rb) * fac.max()
    lo = np.minimum(a, b) - grow - blend - 1.0
    hi = np.maximum(a, b) + grow + blend + 1.0
    return _Prim([lo, hi], sdf, blend)


# --- the arm: one loft along the bind arm from above GH to the fingertips -------------------
# Cross-section ellipses (semi-axes along ARM_LATERAL "ML" and ANTERIOR "AP", cm) at distances
# s down the arm from GH. Upper arm slightly wider front-to-back, narrower at the elbow except
# for the epicondyles, forearm tapering to a wrist flattened palm-to-back (thin along ML in this
# neutral forearm), then a mitten hand (a broad thin paddle).
_ARM_S = [-3.0, 0.0, 6.0, 14.0, 22.0, 27.5, 30.0, 33.5, 38.0, 45.0, 51.0, 55.0, 57.5, 62.0, 67.0, 71.5, 74.0]
_ARM_ML = [3.0, 4.4, 4.45, 4.35, 4.05, 3.85, 3.9, 4.1, 3.9, 3.3, 2.5, 2.15, 1.65, 1.5, 1.35, 1.15, 0.9]
_ARM_AP = [3.3, 4.6, 4.7, 4.5, 4.1, 3.75, 3.6, 3.8, 3.6, 3.2, 2.95, 2.9, 3.7, 4.3, 4.25, 3.7, 2.8]
_ARM_CA = [0.0, 0.0, 0.0, 0.0, 0.0, -0.2, -0.4, -0.1, 0.0, 0.0, 0.0, 0.0, -0.1, -0.1, -0.1, -0.1, -0.1]
_ARM_CAP = (2.2, 2.6)  # rounding length at the top and at the fingertips


def _arm_loft_sdf(p):
    q = p - _GH
    s = q @ ARM_DISTAL
    u = q @ ARM_LATERAL
    v = q @ ANTERIOR
    ml = _hermite(s, _ARM_S, _ARM_ML)
    ap = _hermite(s, _ARM_S, _ARM_AP)
    ca = _hermite(s, _ARM_S, _ARM_CA)
    s0, s1 = _ARM_S[0], _ARM_S[-1]
    # round both ends: shrink the section like a quarter ellipse over the cap length
    top = np.clip((s0 + _ARM_CAP[0] - s) / _ARM_CAP[0], 0.0, 1.0)
    tip = np.clip((s - (s1 - _ARM_CAP[1])) / _ARM_CAP[1], 0.0, 1.0)
    shrink = np.sqrt(np.maximum(1.0 - np.maximum(top, tip) ** 2, 0.0))
    d = _ellipse2(u, v - ca, ml * shrink, ap * shrink)
    return np.maximum(d, np.maximum(s0 - s, s - s1))


def _arm_loft_prim(blend):
    pts = np.array([_arm(s) for s in (_ARM_S[0], _ARM_S[-1])])
    r = max(max(_ARM_ML), max(_ARM_AP)) + blend + 1.0
    return _Prim([pts.min(0) - r, pts.max(0) + r], _arm_loft_sdf, blend)


# --- the torso: a loft of horizontal super-ellipses from the waist to the neck base ---------
# Per height y: half-width W (x), front depth DF and back depth DB from the centre line z = ZC,
# and the super-ellipse exponent N (2 = ellipse; larger = boxier, as the chest and back are).
_TORSO_Y = [102.0, 108.0, 116.0, 123.0, 129.0, 134.0, 138.5, 142.0, 145.5, 149.0]
_TORSO_W = [13.6, 13.5, 14.2, 15.2, 15.9, 16.0, 15.4, 14.0, 10.5, 6.3]
_TORSO_DF = [10.0, 10.2, 11.0, 11.8, 12.0, 11.2, 9.2, 6.9, 5.6, 5.3]
_TORSO_DB = [9.4, 9.6, 10.0, 10.4, 10.6, 10.5, 10.2, 9.6, 8.0, 6.3]
_TORSO_ZC = [0.6, 0.5, 0.6, 0.8, 0.8, 0.6, 0.1, -0.5, -1.1, -1.5]
_TORSO_N = [2.2, 2.2, 2.3, 2.45, 2.6, 2.75, 2.85, 2.8, 2.4, 2.0]
_TORSO_BOTTOM = 103.0  # the bust is cut flat here (rounded edge), like a mannequin


def _superellipse2(u, v, ru, rv, n):
    """First-order distance (rho - 1) / |grad rho| to |u/ru|^n + |v/rv|^n = 1."""
    au = np.abs(u) / ru
    av = np.abs(v) / rv
    rho = (au**n + av**n) ** (1.0 / n)
    rho_safe = np.maximum(rho, 1e-9)
    g = rho_safe ** (1.0 - n) * np.sqrt((au ** (n - 1.0) / ru) ** 2 + (av ** (n - 1.0) / rv) ** 2)
    return np.maximum((rho - 1.0) / np.maximum(g, 1e-9), -np.minimum(ru, rv))


def _torso_sdf(p):
    x, y, z = p[:, 0], p[:, 1], p[:, 2]
    w = _hermite(y, _TORSO_Y, _TORSO_W)
    df = _hermite(y, _TORSO_Y, _TORSO_DF)
    db = _hermite(y, _TORSO_Y, _TORSO_DB)
    zc = _hermite(y, _TORSO_Y, _TORSO_ZC)
    n = _hermite(y, _TORSO_Y, _TORSO_N)
    dz = z - zc
    d = _superellipse2(x, dz, w, np.where(dz > 0.0, df, db), n)
    d = _smax(d, _TORSO_BOTTOM - y, 2.0)
    return np.maximum(d, y - _TORSO_Y[-1])


def _torso_prim(blend):
    return _Prim([[-18.0, _TORSO_BOTTOM - 3.0, -14.0], [18.0, _TORSO_Y[-1] + 3.0, 16.0]], _torso_sdf, blend)


def _neck_prim(blend):
    cone = _round_cone_prim([0.0, 144.0, -1.2], [0.0, 152.0, -1.8], 6.0, 5.5, blend).sdf

    def sdf(p):  # cut flat at the top with a rounded rim
        return _smax(cone(p), p[:, 1] - 152.5, 1.2)

    return _Prim([[-8.5, 139.0, -9.5], [8.5, 156.0, 7.0]], sdf, blend)


# Fat / skin thickness (cm) over the point and chain muscles of the arm, and the blend width of
# their skin bulges with the arm. Kept small: the skin must stay inside each muscle's field
# (f > ALPHA) to bind to it, and the field ends at twice the iso size.
_FAT = 0.3
_BULGE_BLEND = 2.0


def _knot_radius(r1, r2):
    """Iso radius at the knot of two linked segments of iso radii r1, r2 (summed Wyvill, T = 0.5):
    h with C(h / 2 r1) + C(h / 2 r2) = T (1.33 r for equal radii, ~max(r1, r2) for unequal)."""
    lo, hi = 0.0, 2.0 * max(r1, r2)
    for _ in range(50):
        mid = 0.5 * (lo + hi)
        if WYVILL.value(0.5 * mid / r1) + WYVILL.value(0.5 * mid / r2) > THRESHOLD:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def _muscle_bulges():
    """Skin primitives that wrap the point and chain muscles of the arm with a thin fat layer."""
    prims = []
    for m in (_BICEPS, _TRICEPS):
        o, i = m.spec.origin_point, m.spec.insertion_point
        frame = _frame_from(i - o, m.spec.b_direction)
        center = o + m.spec.center_fraction * (i - o)
        prims.append(_ellipsoid_prim(center, frame, m.spec.axes, blend=_BULGE_BLEND, grow=_FAT))
    for m in (_BRACHIALIS, _BRACHIORADIALIS):  # thinner fat over these, a narrower blend
        pts, radii = m.spec.points, m.spec.radii
        n = len(radii)
        knots = [radii[0]] + [_knot_radius(radii[j - 1], radii[j]) for j in range(1, n)] + [radii[-1]]
        for j in range(n):
            r0 = max(radii[j], knots[j]) + 0.35 * _FAT
            r1 = max(radii[j], knots[j + 1]) + 0.35 * _FAT
            prims.append(_round_cone_prim(pts[j], pts[j + 1], r0, r1, 0.75 * _BULGE_BLEND))
    return prims


# --------------------------------------------------------------------------------------------
# the skin's implicit surface
# --------------------------------------------------------------------------------------------


def _mirror(prim):
    flip = np.array([-1.0, 1.0, 1.0])

    def sdf(p):
        return prim.sdf(p * flip)

    lo, hi = prim.bbox * flip
    return _Prim([np.minimum(lo, hi), np.maximum(lo, hi)], sdf, prim.blend)


def _shoulder_prims():
    """Shoulder tops (trapezius ridge from the neck to the acromion) and the deltoid caps."""
    ridge = _round_cone_prim([5.0, 148.2, -2.6], [16.8, 144.4, -1.8], 4.1, 3.0, blend=3.0)
    # deltoid: an ellipsoid over the humeral head, long axis down the arm
    frame = np.stack([ARM_DISTAL, ARM_LATERAL, ANTERIOR])
    deltoid = _ellipsoid_prim(_arm(3.2, 1.4, -0.2), frame, (8.2, 4.7, 5.5), blend=2.5)
    # the right side ends in a rounded mannequin shoulder sloping into the side of the chest
    right_cap = _mirror(_round_cone_prim(_arm(-0.5, 0.6, -0.6), [15.0, 128.5, -0.6], 4.7, 3.0, blend=3.0,
                                         scale=(np.stack([ANTERIOR, ARM_LATERAL, ARM_DISTAL]), (1.12, 1.0, 1.0))))
    return ridge, _mirror(ridge), deltoid, right_cap


def _skin_groups():
    """(torso primitives, arm primitives); built once."""
    global _GROUPS
    if _GROUPS is None:
        ridge_l, ridge_r, deltoid, right_cap = _shoulder_prims()
        torso = [_torso_prim(0.0), _neck_prim(2.5), ridge_l, ridge_r, right_cap]
        arm = [_arm_loft_prim(0.0), deltoid] + _muscle_bulges()
        # the axillary folds: pectoralis major in front, latissimus dorsi / teres major behind
        arm.append(_round_cone_prim([12.5, 131.0, 6.2], _arm(6.5, -1.0, 2.2), 2.6, 2.2, 2.5))
        arm.append(_round_cone_prim([12.0, 130.0, -4.3], _arm(7.0, -1.0, -2.4), 2.4, 2.2, 2.5))
        # thumb: a short tapered capsule along the front (radial) edge of the palm
        arm.append(_round_cone_prim(_arm(56.5, -0.4, 2.6), _arm(63.5, -1.1, 4.6), 1.15, 0.95, 1.2))
        _GROUPS = (torso, arm)
    return _GROUPS


_GROUPS = None

# The arm joins the torso only at the shoulder / armpit: the blend width between the two
# groups fades from _AXILLA_BLEND above y = _AXILLA_TOP to 0 (a plain union) below _AXILLA_LOW, so
# the arm never fuses with the side of the chest.
_AXILLA_BLEND = 3.5
_AXILLA_TOP = 133.0
_AXILLA_LOW = 125.0


def _axilla_blend(y):
    u = np.clip((y - _AXILLA_LOW) / (_AXILLA_TOP - _AXILLA_LOW), 0.0, 1.0)
    return _AXILLA_BLEND * u * u * (3.0 - 2.0 * u)


def _eval_group(prims, p):
    """Smooth union of primitives at points p (n, 3); each evaluated inside its bbox only."""
    out = np.full(len(p), _BIG)
    for prim in prims:
        inside = np.all((p >= prim.bbox[0]) & (p <= prim.bbox[1]), axis=1)
        idx = np.flatnonzero(inside)
        if idx.size:
            out[idx] = _smin(out[idx], prim.sdf(p[idx]), prim.blend)
    return out


def skin_signed_distance(points) -> np.ndarray:
    """(n,) approximate signed distance (cm, negative inside) of the skin's implicit surface.

    The zero set is the surface ``skin_mesh`` polygonizes (before its light smoothing). Values are
    a distance bound near the surface and are clamped far from it.
    """
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    torso, arm = _skin_groups()
    return _smin(_eval_group(torso, p), _eval_group(arm, p), _axilla_blend(p[:, 1]))


def _grid_signed_distance(h):
    """(values (nx, ny, nz), origin (3,)) of the skin's signed distance on a grid of spacing h."""
    torso, arm = _skin_groups()
    lo = np.min([pr.bbox[0] for pr in torso + arm], axis=0)
    hi = np.max([pr.bbox[1] for pr in torso + arm], axis=0)
    lo = np.floor(lo / h) * h
    n = np.ceil((hi - lo) / h).astype(int) + 1
    axes = [lo[i] + h * np.arange(n[i]) for i in range(3)]
    groups = []
    for prims in (torso, arm):
        vol = np.full(n, _BIG)
        for prim in prims:
            i0 = np.clip(np.floor((prim.bbox[0] - lo) / h).astype(int), 0, n - 1)
            i1 = np.clip(np.ceil((prim.bbox[1] - lo) / h).astype(int) + 1, 0, n)
            sub = np.stack(
                np.meshgrid(*[axes[k][i0[k] : i1[k]] for k in range(3)], indexing="ij"), axis=-1
            )
            shape = sub.shape[:3]
            block = (slice(i0[0], i1[0]), slice(i0[1], i1[1]), slice(i0[2], i1[2]))
            vol[block] = _smin(vol[block], prim.sdf(sub.reshape(-1, 3)).reshape(shape), prim.blend)
        groups.append(vol)
    y = axes[1][None, :, None]
    return _smin(groups[0], groups[1], _axilla_blend(y)), lo


#: Default marching-cubes grid spacing (cm) of ``skin_mesh``: ~30k vertices.
SKIN_RESOLUTION = 0.55


def skin_mesh(resolution: float = SKIN_RESOLUTION, smoothing_iterations: int = 10):
    """The sample skin: torso (waist to a neck stub), both shoulders, the LEFT arm and a mitten hand.

    resolution : marching-cubes grid spacing in cm (0.55 gives ~30k vertices; smaller is finer).
    smoothing_iterations : Taubin smoothing passes (lambda 0.5, mu -0.53) after marching cubes.

    Returns
    -------
    points              : (n, 3) float64, cm, bind space.
    face_vertex_counts  : (F,) int32, all 3.
    face_vertex_indices : (3F,) int32, counter-clockwise seen from outside.

    A closed, consistently outward-oriented 2-manifold of genus 0, deterministic for a given
    resolution (same bytes every run).
    """
    import trimesh
    from skimage.measure import marching_cubes

    h = float(resolution)
    values, lo = _grid_signed_distance(h)
    # values are negative inside: "ascent" winds the triangles counter-clockwise seen from outside
    verts, faces, _, _ = marching_cubes(
        values.astype(np.float32), level=0.0, spacing=(h, h, h), gradient_direction="ascent",
        allow_degenerate=False,
    )
    verts = verts.astype(np.float64) + lo
    mesh = trimesh.Trimesh(verts, faces, process=False)
    mesh.merge_vertices()
    mesh.update_faces(mesh.nondegenerate_faces())
    mesh.remove_unreferenced_vertices()
    if len(mesh.faces) and mesh.volume < 0:
        mesh.invert()
    if smoothing_iterations:
        trimesh.smoothing.filter_taubin(mesh, lamb=0.5, nu=0.53, iterations=int(smoothing_iterations))
    points = np.ascontiguousarray(mesh.vertices, dtype=np.float64)
    tris = np.ascontiguousarray(mesh.faces, dtype=np.int32)
    return points, np.full(len(tris), 3, dtype=np.int32), tris.reshape(-1)
