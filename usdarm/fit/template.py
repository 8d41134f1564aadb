"""The template: landmark frames of a body and the map from the sample's bind space onto a target's.

Landmark frames (Frames): per bone a frame from the joint positions (humerus GH->UH, forearm
UH->RA, the forearm's frame parallel-transported from the humerus'), a body frame (up = the
stage's up axis, lateral = midline -> GH, anterior = lateral x up for a left arm) and the skin's
own cross-sections: the skin's radius around the humerus and forearm axis in DIRECTIONS
directions at HUMERUS_STATIONS + FOREARM_STATIONS stations, and the torso's depth and half width
near the shoulder, measured on the sample skin and on the target skin alike.

The map (TemplateMap.map): a point of the sample (cm, Y-up, left arm) in its bone's cylindrical
coordinates (fraction along the bone, direction around it, radius as a fraction of the skin's
radius in that direction) goes to the same coordinates on the target; torso points go by the body
frame scaled by the torso's size; the two blend smoothly near the shoulder. With ``lean`` (the
arm's muscles) the radius ratio is capped at the bone's length ratio (humerus or forearm): the
sample's arm carries 1-3 mm of fat, so skin beyond its proportions is taken as fat, not muscle.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..sample_arm import skeleton as sample_skeleton
from ..sample_arm import skin as sample_skin
from ..errors import UsdArmError
from ..kernels.rotations import rotate_minimal
from ..kernels.fields import smooth_step
from .surface import _perp, _unit

# Sample (template) geometry, cm: Y up, +X lateral for its left arm, +Z anterior.
_S_GH = sample_skeleton.bind_positions()[4]
_S_UP = np.array([0.0, 1.0, 0.0])
_S_LAT = np.array([1.0, 0.0, 0.0])
_S_ANT = np.array([0.0, 0.0, 1.0])

#: Stations (fractions along the bone) and directions where the skin's radius is measured.
HUMERUS_STATIONS = np.linspace(0.15, 0.95, 17)
FOREARM_STATIONS = np.linspace(0.05, 0.95, 13)
DIRECTIONS = 16
#: Torso depth stations: heights below GH as fractions of the shoulder half width.
TORSO_HEIGHTS = (0.1, 0.25, 0.4)
#: How much a sample point follows the arm rather than the body: a smooth step along the humerus,
#: from 0 at 0.07 humerus lengths above GH to 1 over 0.33 of its length (across the humeral head) ...
ARM_RAMP_ALONG = (0.07, 0.33)
#: ... times a smooth step across it, from 1 within ARM_RAMP_RADIAL - ARM_RAMP_RADIAL_WIDTH of the
#: skin's radius to 0 beyond ARM_RAMP_RADIAL of it (points far from the arm's axis are the torso's).
ARM_RAMP_RADIAL = 2.0
ARM_RAMP_RADIAL_WIDTH = 0.8


def _sample_first_hit(origin, directions, max_length, step=0.1):
    """As SkinSurface.first_hit, on the sample's implicit skin (cm): sampling then a secant."""
    t = np.arange(0.0, max_length + step, step)
    pts = origin[None, None, :] + t[None, :, None] * directions[:, None, :]
    d = sample_skin.skin_signed_distance(pts.reshape(-1, 3)).reshape(len(directions), len(t))
    out = np.full(len(directions), np.nan)
    for k in range(len(directions)):
        cross = np.flatnonzero((d[k, :-1] <= 0) & (d[k, 1:] > 0))
        if cross.size:
            i = cross[0]
            out[k] = t[i] + step * d[k, i] / (d[k, i] - d[k, i + 1])
    return out


# --------------------------------------------------------------------------- frames


@dataclass
class Frames:
    """Landmark frames and skin measurements of one body (the sample's or a target's).

    gh, uh, ra : (3,) joint positions.  humerus, forearm : lengths.  d1, d2 : unit bone axes.
    lat1, ant1 / lat2, ant2 : the arm's lateral and anterior unit directions around each bone.
    up, lateral, anterior : body directions.  origin : the midline point at GH height.
    half_width : |GH - midline|.  radii1 (len(HUMERUS_STATIONS), DIRECTIONS), radii2 likewise:
    the skin's radius around each bone.  torso_center, torso_depth : per TORSO_HEIGHTS, the
    torso's front-back centre (offset along anterior from the midline) and depth.
    """

    gh: np.ndarray
    uh: np.ndarray
    ra: np.ndarray
    up: np.ndarray
    lateral: np.ndarray
    anterior: np.ndarray
    origin: np.ndarray
    half_width: float
    humerus: float = 0.0
    forearm: float = 0.0
    d1: np.ndarray = None
    d2: np.ndarray = None
    lat1: np.ndarray = None
    ant1: np.ndarray = None
    lat2: np.ndarray = None
    ant2: np.ndarray = None
    radii1: np.ndarray = None
    radii2: np.ndarray = None
    torso_center: np.ndarray = None
    torso_depth: np.ndarray = None

    def __post_init__(self):
        self.humerus = float(np.linalg.norm(self.uh - self.gh))
        self.forearm = float(np.linalg.norm(self.ra - self.uh))
        self.d1 = _unit(self.uh - self.gh)
        self.d2 = _unit(self.ra - self.uh)
        left = (np.cross(self.lateral, self.up) @ self.anterior) > 0  # anterior = lateral x up for a left arm
        self.ant1 = _perp(self.anterior, self.d1)
        self.lat1 = _unit(np.cross(self.ant1, self.d1) if left else np.cross(self.d1, self.ant1))
        self.ant2 = _unit(rotate_minimal(self.ant1, self.d1, self.d2))
        self.lat2 = _unit(rotate_minimal(self.lat1, self.d1, self.d2))

    def angles(self) -> np.ndarray:
        return np.linspace(0.0, 2 * np.pi, DIRECTIONS, endpoint=False)

    def ring(self, bone: int) -> tuple[np.ndarray, np.ndarray]:
        """(DIRECTIONS, 3) unit directions around a bone (angle 0 lateral, 90 deg anterior)."""
        lat, ant = (self.lat1, self.ant1) if bone == 1 else (self.lat2, self.ant2)
        a = self.angles()
        return np.cos(a)[:, None] * lat + np.sin(a)[:, None] * ant

    def measure(self, hit) -> None:
        """Skin radii around the bones and the torso's depth; hit(origin, dirs, max_len) -> (k,)."""
        reach = 0.6 * self.humerus
        rows = []
        for bone, stations, base, axis, length in ((1, HUMERUS_STATIONS, self.gh, self.d1, self.humerus),
                                                   (2, FOREARM_STATIONS, self.uh, self.d2, self.forearm)):
            ring = self.ring(bone)
            radii = np.array([hit(base + t * length * axis, ring, reach) for t in stations])
            rows.append(_robust_radii(radii))
        self.radii1, self.radii2 = rows
        centers, depths = [], []
        for h in TORSO_HEIGHTS:
            o = self.origin - h * self.half_width * self.up
            dirs = np.stack([self.anterior, -self.anterior])
            front, back = hit(o, dirs, 2.0 * self.half_width)
            if not (np.isfinite(front) and np.isfinite(back)):
                front = back = 0.6 * self.half_width
            centers.append(0.5 * (front - back))
            depths.append(front + back)
        self.torso_center = np.array(centers)
        self.torso_depth = np.array(depths)


def _robust_radii(radii: np.ndarray) -> np.ndarray:
    """Fill misses and clamp outliers (a ray that leaves the arm into the torso) per station."""
    radii = np.array(radii, dtype=np.float64)
    for i, row in enumerate(radii):
        good = np.isfinite(row)
        med = np.median(row[good]) if good.any() else np.nan
        row = np.where(good, row, med)
        radii[i] = np.clip(row, 0.5 * med, 1.6 * med)
    # stations with no hit at all take their neighbours'
    bad = ~np.isfinite(radii).all(axis=1)
    if bad.all():
        raise UsdArmError("", "", "the skin has no surface around the arm's bones (is the skin bound to this arm?)")
    good_rows = np.flatnonzero(~bad)
    for i in np.flatnonzero(bad):
        radii[i] = radii[good_rows[np.argmin(np.abs(good_rows - i))]]
    return radii


def sample_frames() -> Frames:
    """The template's frames, measured on the sample's implicit skin (cm)."""
    pos = sample_skeleton.bind_positions()
    origin = np.array([0.0, _S_GH[1], 0.0])
    frames = Frames(gh=pos[4], uh=pos[5], ra=pos[7], up=_S_UP, lateral=_S_LAT, anterior=_S_ANT,
                    origin=origin, half_width=float(abs(_S_GH[0])))
    frames.measure(_sample_first_hit)
    return frames


# --------------------------------------------------------------------------- the map


class TemplateMap:
    """Sample bind space (cm) -> target bind space: points, and the stretch along a direction."""

    def __init__(self, source: Frames, target: Frames):
        self.s = source
        self.t = target
        self.k_width = target.half_width / source.half_width
        self.k_depth = float(np.mean(target.torso_depth / source.torso_depth))
        self.center_s = float(np.mean(source.torso_center))
        self.center_t = float(np.mean(target.torso_center))

    # arm: cylindrical coordinates along GH -> UH -> RA
    def _arm(self, p, lean: bool = False):
        s, t = self.s, self.t
        rel = p - s.gh
        along = rel @ s.d1
        u = rel @ s.lat1
        v = rel @ s.ant1
        on_fore = along > s.humerus
        frac = np.where(on_fore, (along - s.humerus) / s.forearm, along / s.humerus)
        rho = np.hypot(u, v)
        theta = np.mod(np.arctan2(v, u), 2 * np.pi)
        k1 = _ring_ratio(t.radii1, s.radii1, HUMERUS_STATIONS, frac, theta)
        k2 = _ring_ratio(t.radii2, s.radii2, FOREARM_STATIONS, frac, theta)
        k = np.where(on_fore, k2, k1)
        if lean:
            # no more than the bone's own scale: what the skin adds beyond it is fat, not muscle
            k = np.minimum(k, np.where(on_fore, t.forearm / s.forearm, t.humerus / s.humerus))
        r_s = np.where(on_fore, _ring_value(s.radii2, FOREARM_STATIONS, frac, theta),
                       _ring_value(s.radii1, HUMERUS_STATIONS, frac, theta))
        base = np.where(on_fore[:, None], t.uh + (frac * t.forearm)[:, None] * t.d2, t.gh + (frac * t.humerus)[:, None] * t.d1)
        lat = np.where(on_fore[:, None], t.lat2, t.lat1)
        ant = np.where(on_fore[:, None], t.ant2, t.ant1)
        q = base + (k * u)[:, None] * lat + (k * v)[:, None] * ant
        # arm weight: 1 on the arm below the shoulder, 0 on the torso and above the humeral head
        start, width = ARM_RAMP_ALONG
        w = smooth_step((along / s.humerus + start) / width) * smooth_step((ARM_RAMP_RADIAL - rho / r_s) / ARM_RAMP_RADIAL_WIDTH)
        return q, w

    def _body(self, p):
        s, t = self.s, self.t
        rel = p - s.origin
        x = rel @ s.lateral
        y = rel @ s.up
        z = rel @ s.anterior - self.center_s
        return (t.origin + (x * self.k_width)[:, None] * t.lateral + (y * self.k_width)[:, None] * t.up
                + (z * self.k_depth + self.center_t)[:, None] * t.anterior)

    def map(self, points, *, arm: bool = False, lean: bool = False) -> np.ndarray:
        """(n, 3) target points of sample points (n, 3) cm; ``arm``: by the arm's frames alone (the
        muscles of the arm, whose tendons ride on the humeral head, follow the arm everywhere);
        ``lean`` (with arm): the radius about the bone scaled by the skin's ratio but never more
        than the bone's length ratio (the module doc)."""
        p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        on_arm, w = self._arm(p, lean=lean and arm)
        if arm:
            return on_arm
        body = self._body(p)
        return body + w[:, None] * (on_arm - body)

    def stretch(self, points, directions, h: float = 0.3, *, arm: bool = False, lean: bool = False) -> np.ndarray:
        """(n,) |J e| of the map at points along unit directions e (n, 3) (central differences, cm)."""
        p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        e = _unit(np.asarray(directions, dtype=np.float64).reshape(-1, 3))
        return np.linalg.norm(self.map(p + h * e, arm=arm, lean=lean) - self.map(p - h * e, arm=arm, lean=lean),
                              axis=1) / (2 * h)

    def direction(self, points, directions, h: float = 0.3, *, arm: bool = False, lean: bool = False) -> np.ndarray:
        p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        e = _unit(np.asarray(directions, dtype=np.float64).reshape(-1, 3))
        return _unit(self.map(p + h * e, arm=arm, lean=lean) - self.map(p - h * e, arm=arm, lean=lean))


def _ring_value(radii, stations, frac, theta):
    """Bilinear lookup of radii (stations, DIRECTIONS) at fractions (n,) and angles (n,)."""
    f = np.clip(frac, stations[0], stations[-1])
    i = np.clip(np.searchsorted(stations, f) - 1, 0, len(stations) - 2)
    a = (f - stations[i]) / (stations[i + 1] - stations[i])
    step = 2 * np.pi / DIRECTIONS
    j = np.floor(theta / step).astype(int) % DIRECTIONS
    b = theta / step - np.floor(theta / step)
    j2 = (j + 1) % DIRECTIONS
    lo = radii[i, j] * (1 - b) + radii[i, j2] * b
    hi = radii[i + 1, j] * (1 - b) + radii[i + 1, j2] * b
    return lo * (1 - a) + hi * a


def _ring_ratio(target, source, stations, frac, theta):
    ratio = target / source
    # smooth around the ring (a ray's outlier would dent the map)
    ratio = (np.roll(ratio, 1, axis=1) + 2 * ratio + np.roll(ratio, -1, axis=1)) / 4
    return _ring_value(ratio, stations, frac, theta)
