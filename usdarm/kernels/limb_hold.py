"""Holding a limb's skin outside the limb's rest volume, against the elbow crease's collapse.

Linear blend skinning collapses a flexed elbow's crease: the skin of the lower upper arm
is weighted half to the forearm by most rigs (MakeHuman, Mixamo), so at full flexion
skinning swings it with the forearm into the upper arm -- towards, and past, the humerus's
axis (plain LBS: the front of the lower upper arm 20-30 % closer to the axis). No muscle
reaches that skin on every body, and muscles only push out the skin inside their fields.

``LimbHold`` keeps the upper arm's own skin where the upper arm is. At bind time it
records the upper arm's rest surface as a height field around the bone's axis: for each
(s, theta) -- s the fraction along the bone, theta the angle about it -- the distance from
the axis to the first skin surface a ray from the axis meets. Each frame, the skin
points skinning produced are brought into the bone's rest frame (the inverse of its
skinning transform); a vertex of the upper arm's surface found closer to the bone's axis
than it was at rest is moved toward its rest position in that frame -- where it sat on the
upper arm -- by a weight that rises smoothly with how much closer, then out from the axis
to its rest distance. So the upper arm keeps its shape as if its tissue held the skin up, and the
muscles' bulge is added on top. (The height field chooses which vertices are the upper
arm's surface: the first surface met from the axis, not the chest wall beside it or the
inside of a fold.)

The weight is continuous in the pose, so the skin moves continuously. It also fades in
and out along the bone (FADE_IN, FADE_OUT: the shoulder and the forearm are left to the
joints) and with the vertex's skinning weight on the arm's own joints (skin weighted to
the thorax -- the armpit, the chest -- is not the upper arm's).

Exactness: at rest and under any rigid motion of the whole body no vertex is closer to the
axis than at rest (to round-off), every weight is exactly 0 and the input array is returned.

numpy only; no USD.
"""

from __future__ import annotations

import numpy as np

from .fields import smooth_step
from .rotations import any_perpendicular
from .tolerances import LIMB_BARYCENTRIC_SLACK, LIMB_PARALLEL_DET, LIMB_REST_SLACK, LIMB_SAMPLE_SLACK

#: The height field's samples along the bone (s in [0, S_MAX]) and around it.
S_SAMPLES = 61
THETA_SAMPLES = 48
S_MAX = 1.25
#: s where the hold fades in (0 below the first, 1 above the second) and out (1 below the
#: first, 0 above the second): from the upper arm's upper third to just past the elbow.
#: Fading out from 0.9 leaves the crease's last ring room to fold (the sample's worst squash
#: over its animation: 1.8x; 2.8x fading out from 0.95).
FADE_IN = (0.25, 0.4)
FADE_OUT = (0.9, 1.15)
#: Margin (fraction of the bone) over which a vertex's current s leaves the held span.
WINDOW_MARGIN = 0.1
#: A vertex belongs to the limb's surface when its rest distance from the axis lies within
#: this factor of the height field's there (the first surface met from the axis, not the
#: chest wall or a fold behind it).
SURFACE_TOLERANCE = 1.15
#: ... and at most this many times the limb's median radius from the axis.
MAX_RADIUS = 1.6
#: The move toward rest reaches its full weight this fraction of the rest distance closer to the
#: axis (see LimbHold.apply). On the test tube flexed in quarter degrees: 0.1 / 0.2 / 0.3 / 0.5
#: move the fastest held vertex 1.6 / 1.0 / 1.0 / 1.5 x as fast as skinning's fastest; the
#: MakeHuman front of the lower upper arm at full flexion is +3.0 % with each.
DEPTH_BAND = 0.3


def _first_hits(cylindrical, triangles, points, origins, directions, s_samples, theta_samples):
    """(S_SAMPLES * THETA_SAMPLES,) distance along each radial ray to the first triangle it meets (NaN: none).

    Every point of the ray at sample (i, j) has s = s_samples[i] and theta = theta_samples[j], so
    only the triangles whose (s, theta) range covers the sample are tested: s is linear over a
    triangle, and a triangle whose projection across the axis does not surround it has its
    extreme angles at its corners (one that does surrounds the axis: every theta). Pairs
    (triangle, sample) are then intersected in one vectorized Moller-Trumbore test.
    """
    s, theta, _ = cylindrical
    ts, tt = s[triangles], theta[triangles]
    # angles unwrapped around each triangle's first corner
    tt = tt[:, :1] + np.mod(tt - tt[:, :1] + np.pi, 2.0 * np.pi) - np.pi
    p0, p1, p2 = (points[triangles[:, k]] for k in range(3))
    ds = s_samples[1] - s_samples[0]
    dt = 2.0 * np.pi / theta_samples.size
    i0 = np.maximum(np.ceil(ts.min(axis=1) / ds - LIMB_SAMPLE_SLACK), 0).astype(np.int64)
    i1 = np.minimum(np.floor(ts.max(axis=1) / ds + LIMB_SAMPLE_SLACK), s_samples.size - 1).astype(np.int64)
    j0 = np.ceil((tt.min(axis=1) + np.pi) / dt - LIMB_SAMPLE_SLACK).astype(np.int64)
    j1 = np.floor((tt.max(axis=1) + np.pi) / dt + LIMB_SAMPLE_SLACK).astype(np.int64)
    surrounds = (tt.max(axis=1) - tt.min(axis=1)) >= np.pi  # (conservatively) every angle
    j0 = np.where(surrounds, 0, j0)
    j1 = np.where(surrounds, theta_samples.size - 1, j1)
    ni = np.maximum(i1 - i0 + 1, 0)
    nj = np.maximum(j1 - j0 + 1, 0)
    count = ni * nj
    tri = np.repeat(np.arange(len(triangles)), count)
    k = np.arange(tri.size) - np.repeat(np.cumsum(count) - count, count)
    i = i0[tri] + k // nj[tri]
    j = np.mod(j0[tri] + k % nj[tri], theta_samples.size)
    ray = i * theta_samples.size + j
    o, d = origins[ray], directions[ray]
    e1, e2 = p1[tri] - p0[tri], p2[tri] - p0[tri]
    pv = np.cross(d, e2)
    det = np.einsum("ij,ij->i", e1, pv)
    ok = np.abs(det) > LIMB_PARALLEL_DET
    inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
    tv = o - p0[tri]
    bu = np.einsum("ij,ij->i", tv, pv) * inv
    qv = np.cross(tv, e1)
    bv = np.einsum("ij,ij->i", d, qv) * inv
    t = np.einsum("ij,ij->i", e2, qv) * inv
    eps = LIMB_BARYCENTRIC_SLACK
    hit = ok & (bu >= -eps) & (bv >= -eps) & (bu + bv <= 1.0 + eps) & (t > 0.0)
    radius = np.full(origins.shape[0], np.nan)
    np.fmin.at(radius, ray[hit], t[hit])
    return radius


def _fill_along_s(radius: np.ndarray) -> np.ndarray:
    """NaN samples (rays that met no skin: the bone's axis has left the body, e.g. past a bent
    elbow) take the nearest hit along s at the same angle, so that the skin there is still
    judged against a surface; columns with no hit stay NaN."""
    out = radius.copy()
    index = np.arange(radius.shape[0])
    for j in range(radius.shape[1]):
        known = np.flatnonzero(np.isfinite(radius[:, j]))
        if known.size and known.size < radius.shape[0]:
            nearest = known[np.abs(index[:, None] - known[None, :]).argmin(axis=1)]
            out[:, j] = radius[nearest, j]
    return out


class LimbHeightField:
    """The rest skin's distance from a bone's axis as a function of (s, theta).

    start, end: the bone's joint positions (the axis runs start -> end; s = 0 at start,
    1 at end); rest points (n, 3) and triangles (t, 3) of the skin in the same space.
    Samples where the ray meets no skin take the nearest hit along s (NaN in a column with none).
    """

    def __init__(self, rest_points: np.ndarray, triangles: np.ndarray, start: np.ndarray, end: np.ndarray):
        start = np.asarray(start, dtype=np.float64)
        axis = np.asarray(end, dtype=np.float64) - start
        self.length = float(np.linalg.norm(axis))
        self.start = start
        self.axis = axis / self.length
        self.u = any_perpendicular(self.axis)[0]
        self.v = np.cross(self.axis, self.u)
        self.s_samples = s = np.linspace(0.0, S_MAX, S_SAMPLES)
        theta = np.linspace(-np.pi, np.pi, THETA_SAMPLES, endpoint=False)
        S, TH = np.meshgrid(s, theta, indexing="ij")
        origins = start + np.outer(S.ravel() * self.length, self.axis)
        directions = np.outer(np.cos(TH.ravel()), self.u) + np.outer(np.sin(TH.ravel()), self.v)
        radius = _first_hits(self.cylindrical(np.asarray(rest_points, dtype=np.float64)),
                             np.asarray(triangles, dtype=np.int64), np.asarray(rest_points, dtype=np.float64),
                             origins, directions, s, theta)
        self.radius = _fill_along_s(radius.reshape(S_SAMPLES, THETA_SAMPLES))

    def cylindrical(self, points: np.ndarray):
        """(s, theta, r) of (n, 3) points: fraction along the bone, angle about it, distance from it."""
        rel = points - self.start
        along = rel @ self.axis
        radial = rel - np.outer(along, self.axis)
        return along / self.length, np.arctan2(radial @ self.v, radial @ self.u), np.linalg.norm(radial, axis=1)

    def height(self, s: np.ndarray, theta: np.ndarray) -> np.ndarray:
        """Bilinear height at (s, theta) (s clamped to [0, S_MAX], theta periodic)."""
        fs = np.clip(s, 0.0, S_MAX) / S_MAX * (S_SAMPLES - 1)
        i0 = np.clip(np.floor(fs).astype(np.int64), 0, S_SAMPLES - 2)
        ws = fs - i0
        ft = (theta + np.pi) / (2.0 * np.pi) * THETA_SAMPLES
        base = np.floor(ft)
        wt = ft - base
        j0 = base.astype(np.int64) % THETA_SAMPLES
        j1 = (j0 + 1) % THETA_SAMPLES
        h = self.radius
        return ((1.0 - ws) * ((1.0 - wt) * h[i0, j0] + wt * h[i0, j1])
                + ws * ((1.0 - wt) * h[i0 + 1, j0] + wt * h[i0 + 1, j1]))


class LimbHold:
    """Keeps the skin of one limb segment (the upper arm) outside its rest volume.

    rest_points (n, 3), triangles (t, 3): the skin at rest, in the skeleton's bind space;
    start, end: the bone's joints at bind (GH and UH); limb_weight (n,): each vertex's
    skinning weight on the limb's joints (GH and every joint below it), in [0, 1].
    apply(points, bone_transform) takes skinned points and the bone's 4x4 skinning
    transform (row-vector convention, bind space -> posed space).
    """

    def __init__(self, rest_points: np.ndarray, triangles: np.ndarray, start: np.ndarray, end: np.ndarray,
                 limb_weight: np.ndarray):
        rest_points = np.asarray(rest_points, dtype=np.float64)
        self.field = LimbHeightField(rest_points, triangles, start, end)
        s, theta, r = self.field.cylindrical(rest_points)
        height = self.field.height(s, theta)
        known = np.isfinite(height)
        s_samples = self.field.s_samples[:, None]
        middle = np.isfinite(self.field.radius) & (s_samples > 0.3) & (s_samples < 0.7)
        median = float(np.median(self.field.radius[middle])) if middle.any() else 0.0
        safe = np.where(known, height, 1.0)
        on_surface = known & (r <= SURFACE_TOLERANCE * safe) & (r >= safe / SURFACE_TOLERANCE)
        fade = (smooth_step((s - FADE_IN[0]) / (FADE_IN[1] - FADE_IN[0]))
                * (1.0 - smooth_step((s - FADE_OUT[0]) / (FADE_OUT[1] - FADE_OUT[0]))))
        fade = fade * np.clip(np.asarray(limb_weight, dtype=np.float64), 0.0, 1.0)
        self.rows = np.flatnonzero(on_surface & (r <= MAX_RADIUS * median) & (fade > 0.0))
        self.rest = rest_points[self.rows]
        #: each row's rest distance from the bone's axis
        self.rest_radius = r[self.rows]
        self.fade = fade[self.rows]

    def _window(self, s: np.ndarray) -> np.ndarray:
        """Where a vertex now is along the bone: 1 inside the faded span, going smoothly to 0
        within WINDOW_MARGIN past it (the upper arm's surface means nothing beyond)."""
        return (smooth_step((s - FADE_IN[0] + WINDOW_MARGIN) / WINDOW_MARGIN)
                * (1.0 - smooth_step((s - FADE_OUT[1]) / WINDOW_MARGIN)))

    def depth(self, local: np.ndarray) -> np.ndarray:
        """How much closer to the bone's axis than at rest (a fraction of the rest distance) the
        rows' points, in the bone's rest frame, are, times the window; <= 0 where they are not.

        Measured against each vertex's own rest distance, not the height field's at the angle
        where it now is: skin that twist joints turn about the axis of an oval arm is not
        sunk, it is the cross-section turned (judged by the height field, the front of
        MakeHuman's lower upper arm would sit 2 % low)."""
        s, _, r = self.field.cylindrical(local)
        depth = (self.rest_radius - r) / self.rest_radius * self._window(s)
        return np.where(np.isfinite(depth), depth, 0.0)

    def apply(self, points: np.ndarray, bone_transform: np.ndarray) -> np.ndarray:
        """Skinned points (n, 3) with the limb's sunken skin brought back; the input when none is.

        Two moves, both in the bone's rest frame and times the vertex's fade: toward its rest
        position by a weight rising smoothly with the depth (0 at its rest distance, 1 at
        DEPTH_BAND closer), which brings back skin swung deep into the arm without scrambling
        it across the surface; then straight out from the axis by whatever of its rest
        distance is still missing (times the window), which holds shallow skin exactly at its
        rest distance. Both are continuous in the points, so the skin moves continuously, and
        the second never moves a vertex faster than skinning moves it toward the axis (a single
        move toward rest over a narrow band moves one 3x faster than skinning's fastest).
        """
        if self.rows.size == 0:
            return points
        inverse = np.linalg.inv(bone_transform)
        local = points[self.rows] @ inverse[:3, :3] + inverse[3, :3]
        depth = self.depth(local)
        moving = np.flatnonzero(depth > LIMB_REST_SLACK)
        if moving.size == 0:
            return points
        fade = self.fade[moving]
        held = local[moving]
        held = held + (fade * smooth_step(depth[moving] / DEPTH_BAND))[:, None] * (self.rest[moving] - held)
        s, _, r = self.field.cylindrical(held)
        rest_radius = self.rest_radius[moving]
        missing = np.maximum(rest_radius - r, 0.0) * fade * self._window(s)
        # no direction to push along on the axis itself: fade the push out within a tenth of
        # the rest distance of it (skin that deep has been brought most of the way by the first move)
        missing *= smooth_step(r / (0.1 * rest_radius))
        rel = held - self.field.start
        radial = rel - np.outer(rel @ self.field.axis, self.field.axis)
        with np.errstate(invalid="ignore", divide="ignore"):
            unit = np.where(r[:, None] > 0.0, radial / r[:, None], 0.0)
        held = held + missing[:, None] * unit
        out = points.copy()
        out[self.rows[moving]] = held @ bone_transform[:3, :3] + bone_transform[3, :3]
        return out
