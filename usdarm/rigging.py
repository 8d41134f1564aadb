"""Rig any UsdSkel body: the sample's anatomical template transferred to another skeleton and skin.

``usdarm rig`` (rig_file) in four steps, read -> fit -> check -> write:

1. **Roles -> joints.** A joint map (role -> joint path, several roles may share a joint) or a
   guess from common naming conventions (guess_roles: MakeHuman, Mixamo/HumanIK, Rigify, Unreal).
   The arm chain is the joints from GH down to RA (twist helpers in between included).
2. **Landmark frames** (Frames): per bone a frame from the joint positions (humerus GH->UH,
   forearm UH->RA, the forearm's frame parallel-transported from the humerus'), a body frame
   (up = the stage's up axis, lateral = midline -> GH, anterior = lateral x up for a left arm)
   and the skin's own cross-sections: the skin's radius around the humerus and forearm axis in 16
   directions at 17 + 13 stations, and the torso's depth and half width near the shoulder,
   measured on the sample skin and on the target skin alike.
3. **Template map** (TemplateMap.map): a point of the sample (cm, Y-up, left arm) in its bone's
   cylindrical coordinates (fraction along the bone, direction around it, radius as a fraction of
   the skin's radius in that direction) goes to the same coordinates on the target; torso points
   go by the body frame scaled by the torso's size; the two blend smoothly near the shoulder. A
   right arm is the mirror image (sheets' triangles are re-wound). Sizes: an ellipsoid's a
   scales with its length, b and c with the map's stretch across it; chain radii with the
   stretch across each segment; sheet radii with the stretch along the skin normal. So every
   muscle keeps the fraction of its limb's cross-section it has in the sample (whose sizes are
   population volume data: Holzbaur et al. 2007), on the target's own limb. Sheets laid under
   the sample's skin are re-laid under the target's skin at the mapped depth.
4. **Inside the skin** (fit_inside): each muscle's iso-surface is polygonized and its vertices'
   signed distances to the target skin measured (closest point, sign by the interpolated vertex
   normal); a muscle reaching closer than a clearance to the skin is shrunk (ellipsoid b, c;
   chain radii) or pushed deeper (sheets) until it is inside.

The brachialis is authored with arm:interpolation = "translate" (TRANSLATE_CHAINS): with blended
joint transforms its belly, at the elbow, folded through the joint at full flexion.

Then the output layer (over the input): ArmSkeletonAPI roles and binding offsets, the seven
muscles, ArmSkinAPI on the skin that carries the chosen arm, and that skin's bindings. The
skin's UsdSkel weights stay (``rebind`` replaces them by the paper's binding). Only the chosen
arm's side of the body may bind to muscles: each muscle's field is weighed, per vertex, by an
eligibility from the UsdSkel weights (arm muscles: the arm's joints; sheets: every joint but
the other limbs' and the head's), authored as ``primvars:arm:muscleEligibility`` (vertex,
elementSize = muscles) beside the usual arm:* binding primvars.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pxr import Gf, Sdf, Usd, UsdGeom, UsdSkel, Vt

from . import authoring, sample_data, tokens
from .errors import UsdArmError
from .kernels import meshes as kmeshes
from .kernels.fields import DEFAULT_THRESHOLD
from .kernels.rotations import rotate_minimal

log = logging.getLogger("usdarm")

ROLES = tokens.ROLES
ARM_ROLES = ("GH", "UH", "UR", "RA")
#: Muscles of the template that lie on the arm (their skin: the arm's joints); the rest are sheets
#: of the shoulder girdle (their skin: the whole body but the other limbs and the head).
ARM_MUSCLES = ("bicepsBrachii", "tricepsBrachii", "brachialis", "brachioradialis")
MUSCLE_SCOPE = "Muscles"
ELIGIBILITY = tokens.PV_MUSCLE_ELIGIBILITY

# Sample (template) geometry, cm.
_S_GH = sample_data.bind_positions()[4]
_S_D = sample_data.ARM_DISTAL
_S_L = sample_data.ARM_LATERAL
_S_A = sample_data.ANTERIOR
_S_HUMERUS = sample_data.HUMERUS_LENGTH
_S_FOREARM = sample_data.FOREARM_LENGTH
_S_UP = np.array([0.0, 1.0, 0.0])
_S_LAT = np.array([1.0, 0.0, 0.0])
_S_ANT = np.array([0.0, 0.0, 1.0])
_S_THORAX = sample_data.bind_positions()[0]

#: Stations (fractions along the bone) and directions where the skin's radius is measured.
HUMERUS_STATIONS = np.linspace(0.15, 0.95, 17)
FOREARM_STATIONS = np.linspace(0.05, 0.95, 13)
DIRECTIONS = 16
#: Torso depth stations: heights below GH as fractions of the shoulder half width.
TORSO_HEIGHTS = (0.1, 0.25, 0.4)
#: Muscles stay this far inside the skin (fraction of the humerus length: 0.9 mm on a 30 cm one; the
#: sample has 1-3 mm of fat over its arm muscles).
CLEARANCE = 0.003
#: Finest grid fit_inside polygonizes a muscle on (cells along its longest side).
FIT_MAX_RESOLUTION = 96
#: Chains whose control points follow the attachments' displacements ("translate") instead of
#: blending the two joints' transforms ("rigidBlend", the default). The brachialis spans the elbow
#: from the front of the distal humerus to the ulna's coronoid, both anterior to the flexion axis;
#: blended transforms turn its middle point (0.93 down the humerus, t ~ 0.7) about the elbow with
#: the forearm, so at full flexion it folds through the joint to BEHIND the humerus axis (as
#: linear blend skinning folds the skin), and the skin bound to it loses its support. Translated
#: by the insertion's displacement, the belly slides up the front of the humerus as the muscle
#: shortens and thickens (radii by the chain's volume rule), staying on the flexion side.
TRANSLATE_CHAINS = ("brachialis",)


# --------------------------------------------------------------------------- roles


@dataclass
class RoleGuess:
    roles: dict[str, str]  # role -> joint path
    side: str  # "L" or "R"
    problems: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)

    @property
    def sure(self) -> bool:
        return not self.problems


_PREFIXES = re.compile(r"^(mixamorig\d*[:_]|def[-_.]|org[-_.]|cc_base_|bip\d*[ _]|b_|bone_|jnt_|j_)", re.I)
_ROLE_PATTERNS = {
    "SC": [r"clavicle", r"collar(bone)?", r"clav"],
    "SHOULDER": [r"shoulder"],  # MakeHuman: the scapula below the clavicle; Mixamo/HumanIK/Rigify: the clavicle
    "ST": [r"scapula"],
    "GH": [r"upper_?arm", r"uparm", r"humerus", r"arm"],
    "UH": [r"fore_?arm", r"lower_?arm", r"elbow", r"lowarm"],
    "RA": [r"wrist", r"hand", r"carpal"],
    "thorax": [r"spine", r"chest", r"upper_?chest", r"thorax", r"torso", r"back"],
}
_HELPER = re.compile(r"twist|roll|helper|share|adjust|_end$|nub|ik|pole|target|ctrl|mch", re.I)


def split_side(leaf: str) -> tuple[str | None, str]:
    """('L' | 'R' | None, base name lower-case without side, prefixes, separators or .001 copies)."""
    name = _PREFIXES.sub("", leaf)
    name = re.sub(r"[._]\d{3}$", "", name)  # Blender duplicates / Rigify segments: upper_arm.L.001
    side = None
    for word, s in (("left", "L"), ("right", "R")):
        m = re.search(word, name, re.I)
        if m:
            side, name = s, name[: m.start()] + name[m.end():]
            break
    if side is None:
        m = re.search(r"(?:^|[._\-\s])([lr])(?:$|[._\-\s])", name, re.I)
        if m:
            side, name = m.group(1).upper(), name[: m.start()] + name[m.end():]
    if side is None:
        m = re.search(r"[._\-\s]([lr])\d*$", name, re.I)
        if m:
            side, name = m.group(1).upper(), name[: m.start()]
    base = re.sub(r"[\s.\-]", "", name).strip("_").lower()
    return side, base


def _matches(base: str, key: str) -> bool:
    core = re.sub(r"_?\d+$", "", base)
    return any(re.fullmatch(p, core) for p in _ROLE_PATTERNS[key])


def guess_roles(joints: list[str], side: str | None = None) -> RoleGuess:
    """Guess the paper's roles from joint paths (parents are path prefixes, as UsdSkel stores them)."""
    parent = {}
    for j in joints:
        p = j.rsplit("/", 1)[0] if "/" in j else ""
        parent[j] = p if p in joints else ""
    depth = {j: j.count("/") for j in joints}
    info = {j: split_side(j.rsplit("/", 1)[-1]) for j in joints}
    sides = {s for s, _ in info.values() if s}
    problems, notes = [], []
    if side is None:
        side = "L" if "L" in sides or not sides else "R"
        if {"L", "R"} <= sides:
            notes.append("both arms found; rigging the left one (use --side R for the right)")
    side = side.upper()

    def candidates(key, pool=None):
        found = [j for j in (pool or joints) if info[j][0] == side and _matches(info[j][1], key)
                 and not _HELPER.search(j.rsplit("/", 1)[-1])]
        return sorted(found, key=lambda j: depth[j])

    def ancestors(j):
        out = []
        while parent.get(j):
            j = parent[j]
            out.append(j)
        return out

    def descendants(j):
        return [k for k in joints if k.startswith(j + "/")]

    roles: dict[str, str] = {}
    # GH: the most proximal upper-arm joint; everything else hangs off it
    gh = [j for j in candidates("GH") if not _matches(info[j][1], "UH")]
    gh = [j for j in gh if not any(a in gh for a in ancestors(j))]
    if not gh:
        problems.append(f"no upper-arm joint on side {side} (names like upperarm, upper_arm, Arm, humerus)")
        return RoleGuess(roles, side, problems, notes)
    if len(gh) > 1:
        problems.append(f"several upper-arm joints on side {side}: {', '.join(gh)}")
        return RoleGuess(roles, side, problems, notes)
    roles["GH"] = gh[0]
    below = descendants(gh[0])
    uh = candidates("UH", below)
    if not uh:
        problems.append(f"no forearm/elbow joint below {gh[0]}")
    else:
        roles["UH"] = roles["UR"] = uh[0]
        ra = candidates("RA", descendants(uh[0]))
        if not ra:
            problems.append(f"no wrist/hand joint below {uh[0]}")
        else:
            roles["RA"] = ra[0]
    above = ancestors(gh[0])
    sc = [j for j in above if info[j][0] == side and _matches(info[j][1], "SC")]
    shoulder = [j for j in above if info[j][0] == side and _matches(info[j][1], "SHOULDER")]
    scap = [j for j in above if info[j][0] == side and _matches(info[j][1], "ST")]
    if sc:
        roles["SC"] = sc[-1]  # the most proximal
        girdle = [j for j in shoulder + scap if depth[j] > depth[sc[-1]]]
        roles["AC"] = roles["ST"] = girdle[0] if girdle else sc[-1]
        if scap:
            roles["ST"] = scap[0]
    elif shoulder or scap:
        top = sorted(shoulder + scap, key=lambda j: depth[j])[0]
        roles["SC"] = roles["AC"] = roles["ST"] = top
        if scap:
            roles["ST"] = scap[0]
    else:
        problems.append(f"no clavicle/shoulder joint above {gh[0]}")
    if "SC" in roles:
        up = ancestors(roles["SC"])
        spine = [j for j in up if _matches(info[j][1], "thorax")]
        if spine:
            roles["thorax"] = spine[0]
        elif up:
            roles["thorax"] = up[0]
            notes.append(f"thorax: {up[0]} (the clavicle's parent; no spine/chest name found)")
        else:
            problems.append(f"no joint above {roles['SC']} to serve as the thorax")
    return RoleGuess(roles, side, problems, notes)


def read_json_object(path: Path, *, holds: str) -> dict:
    """A JSON file's top-level object; one-line UsdArmError naming the file otherwise."""
    try:
        data = json.loads(Path(path).read_text())
    except FileNotFoundError:
        raise UsdArmError("", "", "does not exist", file=str(path)) from None
    except (OSError, ValueError) as exc:
        raise UsdArmError("", "", f"is not valid JSON ({' '.join(str(exc).split())[:120]})", file=str(path)) from None
    if not isinstance(data, dict):
        raise UsdArmError("", "", f"must hold a JSON object {holds}", file=str(path))
    return data


def read_joint_map(path: Path, joints: list[str]) -> dict[str, str]:
    """Read MAP.json (role -> joint path) and check it names roles and joints of the skeleton."""
    data = read_json_object(path, holds="from roles to joint paths")
    roles = {}
    for role, joint in data.items():
        if role not in ROLES:
            raise UsdArmError("", "", f"names role {role!r}; roles: {', '.join(ROLES)}", file=str(path))
        if not isinstance(joint, str) or joint not in joints:
            # accept a joint's leaf name when it is unique
            leaf = [j for j in joints if isinstance(joint, str) and j.rsplit("/", 1)[-1] == joint]
            if len(leaf) != 1:
                raise UsdArmError("", "", f"maps {role} to {joint!r}, which is not a joint of the skeleton", file=str(path))
            joint = leaf[0]
        roles[role] = joint
    missing = [r for r in ROLES if r not in roles]
    if missing:
        raise UsdArmError("", "", f"has no joint for {', '.join(missing)}; every role needs one", file=str(path))
    return roles


def complete_roles(roles: dict[str, str]) -> dict[str, str]:
    """Fill roles a guess leaves open from their neighbours (UR from UH, AC/ST from SC)."""
    out = dict(roles)
    out.setdefault("UR", out.get("UH", ""))
    out.setdefault("AC", out.get("SC", ""))
    out.setdefault("ST", out.get("AC", ""))
    return out


# --------------------------------------------------------------------------- geometry helpers


def _unit(v):
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _perp(v, axis):
    return _unit(v - (v @ axis) * axis)


def _smooth(x):
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


class SkinSurface:
    """A triangle skin for ray casts and signed distances (closest point, sign by the normal there)."""

    def __init__(self, points: np.ndarray, triangles: np.ndarray):
        import trimesh

        self.points = np.asarray(points, dtype=np.float64)
        tris = np.asarray(triangles, dtype=np.int64)
        if kmeshes.closed_mesh_volume(self.points, tris) < 0:
            tris = tris[:, ::-1]
        self.triangles = tris
        self.mesh = trimesh.Trimesh(self.points, tris, process=False)
        self.vertex_normals = kmeshes.vertex_normals(self.points, tris)
        corners = self.points[tris]
        self._a = corners[:, 0]
        self._e1 = corners[:, 1] - corners[:, 0]
        self._e2 = corners[:, 2] - corners[:, 0]
        self._centroid = corners.mean(axis=1)
        self._reach = np.linalg.norm(corners - self._centroid[:, None], axis=2).max(axis=1)

    def signed_distance(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(sd (n,) negative inside, closest points (n, 3), outward normals there (n, 3))."""
        import trimesh

        x = np.asarray(x, dtype=np.float64).reshape(-1, 3)
        closest, dist, tri = trimesh.proximity.closest_point(self.mesh, x)
        bary = trimesh.triangles.points_to_barycentric(self.points[self.triangles[tri]], closest)
        normal = (self.vertex_normals[self.triangles[tri]] * bary[:, :, None]).sum(axis=1)
        normal = _unit(normal)
        sign = np.where(((x - closest) * normal).sum(axis=1) >= 0.0, 1.0, -1.0)
        return sign * dist, closest, normal

    def first_hit(self, origin: np.ndarray, directions: np.ndarray, max_length: float) -> np.ndarray:
        """(k,) distance to the first surface crossing along each unit direction from one origin
        (Moller-Trumbore over the triangles within reach); nan where there is none."""
        near = np.linalg.norm(self._centroid - origin, axis=1) <= max_length + self._reach
        a, e1, e2 = self._a[near], self._e1[near], self._e2[near]
        out = np.full(len(directions), np.nan)
        if not len(a):
            return out
        for k, d in enumerate(directions):
            p = np.cross(d, e2)
            det = (e1 * p).sum(axis=1)
            ok = np.abs(det) > 1e-14
            inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
            s = origin - a
            u = (s * p).sum(axis=1) * inv
            q = np.cross(s, e1)
            v = (q @ d) * inv
            t = (e2 * q).sum(axis=1) * inv
            hit = ok & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 1e-9) & (t <= max_length)
            if hit.any():
                out[k] = t[hit].min()
        return out


def _sample_first_hit(origin, directions, max_length, step=0.1):
    """As SkinSurface.first_hit, on the sample's implicit skin (cm): sampling then a secant."""
    t = np.arange(0.0, max_length + step, step)
    pts = origin[None, None, :] + t[None, :, None] * directions[:, None, :]
    d = sample_data.skin_signed_distance(pts.reshape(-1, 3)).reshape(len(directions), len(t))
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
    pos = sample_data.bind_positions()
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
    def _arm(self, p):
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
        r_s = np.where(on_fore, _ring_value(s.radii2, FOREARM_STATIONS, frac, theta),
                       _ring_value(s.radii1, HUMERUS_STATIONS, frac, theta))
        base = np.where(on_fore[:, None], t.uh + (frac * t.forearm)[:, None] * t.d2, t.gh + (frac * t.humerus)[:, None] * t.d1)
        lat = np.where(on_fore[:, None], t.lat2, t.lat1)
        ant = np.where(on_fore[:, None], t.ant2, t.ant1)
        q = base + (k * u)[:, None] * lat + (k * v)[:, None] * ant
        # arm weight: 1 on the arm below the shoulder, 0 on the torso and above the humeral head
        w = _smooth((along / s.humerus + 0.07) / 0.33) * _smooth((2.0 - rho / r_s) / 0.8)
        return q, w

    def _body(self, p):
        s, t = self.s, self.t
        rel = p - s.origin
        x = rel @ s.lateral
        y = rel @ s.up
        z = rel @ s.anterior - self.center_s
        return (t.origin + (x * self.k_width)[:, None] * t.lateral + (y * self.k_width)[:, None] * t.up
                + (z * self.k_depth + self.center_t)[:, None] * t.anterior)

    def map(self, points, *, arm: bool = False) -> np.ndarray:
        """(n, 3) target points of sample points (n, 3) cm; ``arm``: by the arm's frames alone (the
        muscles of the arm, whose tendons ride on the humeral head, follow the arm everywhere)."""
        p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        on_arm, w = self._arm(p)
        if arm:
            return on_arm
        body = self._body(p)
        return body + w[:, None] * (on_arm - body)

    def stretch(self, points, directions, h: float = 0.3, *, arm: bool = False) -> np.ndarray:
        """(n,) |J e| of the map at points along unit directions e (n, 3) (central differences, cm)."""
        p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        e = _unit(np.asarray(directions, dtype=np.float64).reshape(-1, 3))
        return np.linalg.norm(self.map(p + h * e, arm=arm) - self.map(p - h * e, arm=arm), axis=1) / (2 * h)

    def direction(self, points, directions, h: float = 0.3, *, arm: bool = False) -> np.ndarray:
        p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        e = _unit(np.asarray(directions, dtype=np.float64).reshape(-1, 3))
        return _unit(self.map(p + h * e, arm=arm) - self.map(p - h * e, arm=arm))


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


# --------------------------------------------------------------------------- target


@dataclass
class Target:
    """What the fit needs of a rigged stage, in the skeleton's bind space."""

    joints: list[str]
    parents: np.ndarray
    positions: np.ndarray  # (J, 3)
    roles: dict[str, int]
    side: str
    up: np.ndarray
    skin_index: int
    surface: SkinSurface
    frames: Frames
    chain: list[int]  # GH ... RA

    def role_position(self, role):
        return self.positions[self.roles[role]]


def _up_in_skeleton(stage: Usd.Stage, skeleton: Usd.Prim) -> np.ndarray:
    axis = UsdGeom.GetStageUpAxis(stage)
    up_world = np.array([0.0, 0.0, 1.0]) if axis == UsdGeom.Tokens.z else np.array([0.0, 1.0, 0.0])
    l2w = np.array(UsdGeom.XformCache(Usd.TimeCode.EarliestTime()).GetLocalToWorldTransform(skeleton)).reshape(4, 4)
    return _unit(up_world @ np.linalg.inv(l2w[:3, :3]))


def _chain(parents, top: int, bottom: int) -> list[int] | None:
    out = [bottom]
    while out[-1] != top:
        p = int(parents[out[-1]])
        if p < 0:
            return None
        out.append(p)
    return out[::-1]


def build_target(rig, roles: dict[str, str], side: str) -> Target:
    """Frames and skin measurements of a rig's chosen arm."""
    from .rig import Rig  # noqa: F401  (type only)

    joints = rig.joints
    idx = {role: joints.index(j) for role, j in roles.items()}
    positions = rig.bind_transforms[:, 3, :3].copy()
    chain = _chain(rig.parents, idx["GH"], idx["RA"])
    if chain is None or idx["UH"] not in chain:
        raise UsdArmError(str(rig.skeleton.GetPath()), tokens.ROLE_ATTRIBUTES["RA"],
                          f"{roles['RA']} must lie below {roles['UH']}, below {roles['GH']} (GH -> UH -> RA)")
    for role in ("UH", "RA"):
        if np.linalg.norm(positions[idx[role]] - positions[idx["GH"]]) <= 0:
            raise UsdArmError(str(rig.skeleton.GetPath()), tokens.ROLE_ATTRIBUTES[role], f"sits on GH; bones need length")
    gh, uh, ra = positions[idx["GH"]], positions[idx["UH"]], positions[idx["RA"]]
    up = _up_in_skeleton(rig.stage, rig.skeleton)
    thorax = positions[idx["thorax"]]
    lat_vec = (gh - thorax) - ((gh - thorax) @ up) * up
    if np.linalg.norm(lat_vec) < 1e-6 * np.linalg.norm(uh - gh):
        raise UsdArmError(str(rig.skeleton.GetPath()), tokens.ROLE_ATTRIBUTES["thorax"],
                          "sits straight above or below GH; the thorax must be on the body's midline")
    lateral = _unit(lat_vec)
    anterior = _unit(np.cross(lateral, up) if side == "L" else np.cross(up, lateral))
    origin = thorax + ((gh - thorax) @ up) * up
    frames = Frames(gh=gh, uh=uh, ra=ra, up=up, lateral=lateral, anterior=anterior, origin=origin,
                    half_width=float(np.linalg.norm(lat_vec)))
    # the skin carrying the arm: the one with most points near the humerus and forearm
    best, best_count = -1, 0
    for s, skin in enumerate(rig.skins):
        d = np.minimum(_segment_distance(skin.bind_points, gh, uh), _segment_distance(skin.bind_points, uh, ra))
        count = int((d < 0.3 * frames.humerus).sum())
        if count > best_count:
            best, best_count = s, count
    if best < 0:
        raise UsdArmError(str(rig.skel_root.GetPath()), "", "has no skin around the arm's bones")
    skin = rig.skins[best]
    triangles = kmeshes.triangulate_faces(skin.face_vertex_counts, skin.face_vertex_indices)[0]
    surface = SkinSurface(skin.bind_points, triangles)
    frames.measure(surface.first_hit)
    return Target(joints=joints, parents=rig.parents, positions=positions, roles=idx, side=side, up=up,
                  skin_index=best, surface=surface, frames=frames, chain=chain)


def _segment_distance(x, a, b):
    ab = b - a
    t = np.clip(((x - a) @ ab) / (ab @ ab), 0.0, 1.0)
    return np.linalg.norm(x - (a + t[:, None] * ab), axis=1)


# --------------------------------------------------------------------------- muscles


@dataclass
class FittedMuscle:
    """A template muscle re-expressed on the target (target units), ready to author."""

    name: str
    kind: str
    origin_joint: str
    origin_point: np.ndarray
    insertion_joint: str
    insertion_point: np.ndarray
    axes: np.ndarray | None = None
    b_direction: np.ndarray | None = None
    center_fraction: float = 0.5
    points: np.ndarray | None = None
    radii: np.ndarray | None = None
    triangles: np.ndarray | None = None
    interpolation: str = "rigidBlend"  # how a chain's control points follow (TRANSLATE_CHAINS)
    shrink: float = 1.0  # how much fit_inside shrank it (1: not at all)
    clearance: float = 0.0  # smallest distance of its iso-surface inside the skin, target units

    def shape(self):
        from .kernels import muscles as km

        if self.kind == "point":
            a = _unit(self.insertion_point - self.origin_point)
            b = _perp(self.b_direction, a)
            center = self.origin_point + self.center_fraction * (self.insertion_point - self.origin_point)
            return km.EllipsoidShape(center=center, frame=np.stack([a, b, np.cross(a, b)]), axes=self.axes)
        if self.kind == "segment":
            return km.ChainShape(points=self.points, radii=self.radii)
        return km.TriangleMeshShape(points=self.points, triangles=self.triangles, radii=self.radii)


def _attach_joint(target: Target, role: str, point: np.ndarray) -> int:
    """The joint a landmark follows: its role's joint; on the arm, the bone of the chain at or below
    the role's joint that holds the point (twist helpers: a point halfway down the forearm
    follows the forearm's twist joint). A landmark never moves up the chain: the olecranon lies
    above the elbow axis but is the ulna's (UH)."""
    if role not in ARM_ROLES:
        return target.roles[role]
    chain = target.chain[target.chain.index(target.roles[role]):]
    others = {target.roles[r] for r in ARM_ROLES} - {target.roles[role]}
    for k, j in enumerate(chain):  # up to the next joint that has a role of its own
        if j in others:
            chain = chain[:k]
            break
    pos = target.positions[chain]
    for k in range(len(chain) - 1, 0, -1):
        ab = pos[k] - pos[k - 1]
        if (point - pos[k]) @ ab >= 0:
            return chain[k]
    return chain[0]


def transfer_muscles(target: Target, template_map: TemplateMap) -> list[FittedMuscle]:
    """Every muscle of the sample template mapped onto the target (no inside check yet)."""
    joints = target.joints
    mirror = target.side == "R"
    out = []
    for m in sample_data.MUSCLES:
        on_arm = m["name"] in ARM_MUSCLES
        o = template_map.map(m["origin_point"], arm=on_arm)[0]
        i = template_map.map(m["insertion_point"], arm=on_arm)[0]
        fm = FittedMuscle(
            name=m["name"], kind=m["kind"],
            origin_joint=joints[_attach_joint(target, m["origin_role"], o)], origin_point=o,
            insertion_joint=joints[_attach_joint(target, m["insertion_role"], i)], insertion_point=i,
        )
        if m["kind"] == "point":
            so, si = m["origin_point"], m["insertion_point"]
            a_dir = _unit(si - so)
            b_dir = _perp(m["b_direction"], a_dir)
            c_dir = np.cross(a_dir, b_dir)
            center = so + m["center_fraction"] * (si - so)
            a, b, c = m["axes"]
            kb = template_map.stretch(center, b_dir, arm=True)[0]
            kc = template_map.stretch(center, c_dir, arm=True)[0]
            fm.axes = np.array([a * np.linalg.norm(i - o) / np.linalg.norm(si - so), b * kb, c * kc])
            fm.b_direction = template_map.direction(center, b_dir, arm=True)[0]
            fm.center_fraction = float(m["center_fraction"])
        elif m["kind"] == "segment":
            pts = m["points"]
            fm.points = template_map.map(pts, arm=True)
            fm.origin_point, fm.insertion_point = fm.points[0].copy(), fm.points[-1].copy()
            mids = 0.5 * (pts[1:] + pts[:-1])
            axis = _unit(pts[1:] - pts[:-1])
            n1 = _unit(np.cross(axis, np.tile(_S_A, (len(axis), 1))))
            n2 = np.cross(axis, n1)
            k = np.sqrt(template_map.stretch(mids, n1, arm=True) * template_map.stretch(mids, n2, arm=True))
            fm.radii = m["radii"] * k
            if m["name"] in TRANSLATE_CHAINS:
                fm.interpolation = "translate"
        else:
            pts, tris = m["points"], m["triangles"]
            mapped = template_map.map(pts)
            corners = pts[tris]
            normals = _unit(np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]))
            k = template_map.stretch(corners.mean(axis=1), normals)
            fm.radii = m["radii"] * k
            fm.points = _relay_sheet(target, pts, mapped, m["radii"], template_map)
            fm.triangles = tris[:, ::-1].copy() if mirror else tris.copy()
        out.append(fm)
    return out


def _relay_sheet(target: Target, source_points, mapped, radii, template_map: TemplateMap) -> np.ndarray:
    """Sheet vertices laid under the sample's skin go under the target's skin at the mapped depth."""
    depth_s = -sample_data.skin_signed_distance(source_points)
    e = 1e-3
    grad = np.stack([
        sample_data.skin_signed_distance(source_points + e * np.eye(3)[k])
        - sample_data.skin_signed_distance(source_points - e * np.eye(3)[k]) for k in range(3)], axis=1) / (2 * e)
    normal_s = _unit(grad)
    laid = (depth_s > 0) & (depth_s < 2.0 * float(np.max(radii)) + 1.0)
    out = mapped.copy()
    if laid.any():
        depth_t = depth_s[laid] * template_map.stretch(source_points[laid], normal_s[laid])
        _, closest, normal = target.surface.signed_distance(mapped[laid])
        out[laid] = closest - depth_t[:, None] * normal
    return out


def fit_inside(target: Target, muscles: list[FittedMuscle], *, clearance: float | None = None,
               resolution: int | None = None, max_rounds: int = 16) -> None:
    """Shrink (ellipsoids, chains) or deepen (sheets) each muscle until its iso-surface is inside
    the target skin by ``clearance`` (default CLEARANCE x humerus length).

    resolution: polygonization grid; by default one that resolves the muscle's thinnest part
    (as the previews do, at most FIT_MAX_RESOLUTION): a coarse grid over a thin sheet overshoots
    its surface and made the fit shrink sheets that were inside.
    """
    from .binding import preview_resolution_for
    from .kernels import polygonize as kpolygonize

    if clearance is None:
        clearance = CLEARANCE * target.frames.humerus
    for fm in muscles:
        moved = 0.0
        grid = resolution or min(preview_resolution_for(fm.shape()), FIT_MAX_RESOLUTION)
        for round_ in range(max_rounds + 1):
            verts, _ = kpolygonize.polygonize(fm.shape(), grid, snap=False)
            sd, closest, normal = target.surface.signed_distance(verts)
            fm.clearance = float(-sd.max())
            over = sd + clearance
            if over.max() <= 0 or round_ == max_rounds:
                break
            worst = int(np.argmax(over))
            if fm.kind == "point":
                # first move it inward (keeps its size), then shrink b and c
                if moved < 0.35 * min(fm.axes[1], fm.axes[2]):
                    step = 1.2 * over[worst] * normal[worst]
                    fm.origin_point = fm.origin_point - step
                    fm.insertion_point = fm.insertion_point - step
                    moved += float(np.linalg.norm(step))
                else:
                    factor = max(0.8, 1.0 - over.max() / min(fm.axes[1], fm.axes[2]))
                    fm.axes = fm.axes * np.array([1.0, factor, factor])
                    fm.shrink *= factor
            elif fm.kind == "segment":
                bad = over > 0
                if moved < 0.35 * fm.radii.min():
                    push = np.zeros(len(fm.points))
                    nearest = np.linalg.norm(verts[bad][:, None, :] - fm.points[None], axis=2).argmin(axis=1)
                    np.maximum.at(push, nearest, 1.2 * over[bad])
                    _, _, n_pts = target.surface.signed_distance(fm.points)
                    fm.points = fm.points - push[:, None] * n_pts
                    fm.origin_point, fm.insertion_point = fm.points[0].copy(), fm.points[-1].copy()
                    moved += float(push.max())
                else:
                    factor = max(0.8, 1.0 - over.max() / fm.radii.min())
                    fm.radii = fm.radii * factor
                    fm.shrink *= factor
            else:
                # push the triangles under each offending surface point deeper along the skin normal
                bad = over > 0
                push = np.zeros(len(fm.points))
                centroids = fm.points[fm.triangles].mean(axis=1)
                tri = np.linalg.norm(verts[bad][:, None, :] - centroids[None, :, :], axis=2).argmin(axis=1)
                for c in range(3):
                    np.maximum.at(push, fm.triangles[tri, c], 1.5 * over[bad])
                _, _, n_pts = target.surface.signed_distance(fm.points)
                fm.points = fm.points - push[:, None] * n_pts
                if round_ >= max_rounds - 3:
                    fm.radii = fm.radii * 0.9
                    fm.shrink *= 0.9
        if fm.clearance < 0:
            log.warning("%s: still reaches %.3g outside the skin after shrinking", fm.name, -fm.clearance)


# --------------------------------------------------------------------------- eligibility


def excluded_branches(target: Target) -> set[int]:
    """Joints of the other limbs and the head: branches off the spine below/beside the chosen arm."""
    parents = target.parents
    sc = target.roles["SC"]
    ancestors = []
    j = int(parents[sc])
    while j >= 0:
        ancestors.append(j)
        j = int(parents[j])
    keep_path = set(ancestors) | {sc}
    children = {}
    for c, p in enumerate(parents):
        children.setdefault(int(p), []).append(c)

    def subtree(j):
        out, stack = [], [j]
        while stack:
            k = stack.pop()
            out.append(k)
            stack.extend(children.get(k, []))
        return out

    excluded = set()
    scale = target.frames.humerus
    for a in ancestors:
        for c in children.get(a, []):
            if c in keep_path:
                continue
            sub = subtree(c)
            extent = np.linalg.norm(target.positions[sub] - target.positions[c], axis=1).max()
            if len(sub) >= 3 and extent > 0.3 * scale:
                excluded.update(sub)
    return excluded


#: Weight smoothing passes for the paper's binding on a rigged body: (WEIGHT_SPREAD humerus /
#: median edge)^2, clipped to WEIGHT_SMOOTHING_RANGE -- the sample's 40 passes over 0.55 cm
#: edges spread a joint's transition over ~12 % of the humerus, and umbrella passes spread as
#: their square root; EDGE_FLOOR (stage units) keeps a zero median edge finite.
WEIGHT_SPREAD = 0.116
WEIGHT_SMOOTHING_RANGE = (4, 200)
EDGE_FLOOR = 1e-12

#: Skin sliding for a rigged body whose median edge is at most this fraction of its humerus.
SLIDE_MAX_EDGE = 0.05
#: ... and how many iterations.
SLIDE_ITERATIONS = 60


def slide_iterations_for(median_edge: float, target) -> int:
    """arm:slideIterations for a body: sliding spreads the crease's stretch over a fine mesh
    (MakeHuman, edges 0.025 humerus lengths: worst arm stretch at full flexion 3.0x without
    sliding, 1.3x / 1.6x with it (default / Mixamo rig), plain skinning 2.1x / 2.3x), but on a coarse one a vertex slides off the surface along facets a
    third of the arm's radius long (the test humanoid, 0.09-0.10: 2.0x -> 3.4x), so those keep 0."""
    return SLIDE_ITERATIONS if median_edge <= SLIDE_MAX_EDGE * target.frames.humerus else 0


def eligibility(target: Target, skin, muscles: list[FittedMuscle]) -> np.ndarray:
    """(M, n) float32 in [0, 1]: how much each skin vertex (of ``skin``, a binding.BoundSkin) may
    bind to each muscle, from the joints its weights follow."""
    parents = target.parents
    n_j = len(target.joints)
    arm_joints = np.zeros(n_j, dtype=bool)
    gh = target.roles["GH"]
    for j in range(n_j):
        k = j
        while k >= 0 and k != gh:
            k = int(parents[k])
        arm_joints[j] = k == gh
    for role in ("SC", "AC", "ST"):
        arm_joints[target.roles[role]] = True
    girdle_joints = np.ones(n_j, dtype=bool)
    girdle_joints[list(excluded_branches(target))] = False
    skel_index = skin.joint_mapper[skin.joint_indices]  # (n, k) skeleton joint indices
    w = skin.joint_weights.astype(np.float64)
    total = np.maximum(w.sum(axis=1), 1e-12)
    e_arm = (w * arm_joints[skel_index]).sum(axis=1) / total
    e_girdle = (w * girdle_joints[skel_index]).sum(axis=1) / total
    rows = [(_smooth((e_arm - 0.25) / 0.5) if fm.name in ARM_MUSCLES else _smooth((e_girdle - 0.25) / 0.5))
            for fm in muscles]
    return np.array(rows, dtype=np.float32)


def muscle_binding(skin, muscles, eligible: np.ndarray):
    """usdarm.binding.muscle_binding_for with each muscle's field weighed by ``eligible`` (M, n)."""
    from .binding import muscle_binding_for

    return muscle_binding_for(skin, muscles, eligible)


# --------------------------------------------------------------------------- the command


@dataclass
class RigReport:
    roles: dict[str, str]
    side: str
    skin: str
    muscles: list[FittedMuscle]
    bound_vertices: int
    guessed: bool
    notes: list[str] = field(default_factory=list)

    def lines(self) -> list[str]:
        out = [f"{'guessed' if self.guessed else 'mapped'} roles (side {self.side}):"]
        out += [f"  {role:6s} {self.roles[role]}" for role in ROLES]
        out += [f"  note: {n}" for n in self.notes]
        return out + self.muscle_lines()

    def muscle_lines(self) -> list[str]:
        out = []
        out.append(f"skin {self.skin}: {self.bound_vertices} vertices bound to muscles")
        for fm in self.muscles:
            shrunk = "" if fm.shrink >= 0.999 else f", shrunk x{fm.shrink:.2f}"
            out.append(f"  {fm.name}: {fm.kind}, {fm.origin_joint.rsplit('/', 1)[-1]} -> "
                       f"{fm.insertion_joint.rsplit('/', 1)[-1]}, {fm.clearance:.3g} inside the skin{shrunk}")
        return out


def resolve_roles(joints: list[str], joint_map: Path | None, side: str | None, *, file: str | None = None):
    """(roles, side, guessed, notes) from a map or a guess; an unsure guess raises UsdArmError."""
    if joint_map is not None:
        roles = read_joint_map(joint_map, joints)
        if side is None:
            s, _ = split_side(roles["GH"].rsplit("/", 1)[-1])
            side = s or "L"
        return roles, side.upper(), False, []
    guess = guess_roles(joints, side)
    if not guess.sure:
        found = ", ".join(f"{r}={j.rsplit('/', 1)[-1]}" for r, j in guess.roles.items()) or "nothing"
        raise UsdArmError("", "", f"cannot guess the joint roles ({'; '.join(guess.problems)}; found {found}); "
                          "write a --joint-map MAP.json from the roles thorax, SC, AC, ST, GH, UH, UR, RA to joint paths",
                          file=file)
    return complete_roles(guess.roles), guess.side, True, guess.notes


def rig_stage(stage: Usd.Stage, layer: Sdf.Layer, *, roles: dict[str, str], side: str, rebind: bool = False,
              file: str | None = None, guessed: bool = False, notes=()) -> RigReport:
    """Fit the template to ``stage`` and author it into ``layer`` (the root of a stage over the input)."""
    from . import binding as kbinding
    from .bake import write_binding
    from .rig import Rig

    rig0 = Rig(stage, file=file)
    for role, joint in roles.items():
        if joint not in rig0.joints:
            raise UsdArmError(str(rig0.skeleton.GetPath()), tokens.ROLE_ATTRIBUTES[role],
                              f"names {joint!r}, which is not in skel:joints", file=file)
    target = build_target(rig0, roles, side)
    tmap = TemplateMap(sample_frames(), target.frames)
    muscles = transfer_muscles(target, tmap)
    fit_inside(target, muscles)

    over = Usd.Stage.Open(layer)
    over.SetEditTarget(over.GetRootLayer())
    skel_path = str(rig0.skeleton.GetPath())
    skeleton = over.GetPrimAtPath(skel_path)
    offsets = np.zeros(len(rig0.joints))
    offsets[target.roles["thorax"]] = sample_data.BINDING_OFFSETS["thorax"] * tmap.k_width
    authoring.apply_skeleton_settings(skeleton, roles=roles, binding_offsets=offsets)
    scope = f"{rig0.skel_root.GetPath()}/{MUSCLE_SCOPE}{side}"
    UsdGeom.Scope.Define(over, scope)
    paths = []
    for fm in muscles:
        path = f"{scope}/{fm.name[:1].upper()}{fm.name[1:]}"
        common = dict(skeleton=skel_path, origin_joint=fm.origin_joint, origin_point=fm.origin_point,
                      insertion_joint=fm.insertion_joint, insertion_point=fm.insertion_point)
        if fm.kind == "point":
            prim = authoring.define_point_muscle(over, path, axes=fm.axes, b_direction=fm.b_direction,
                                                 center_fraction=fm.center_fraction, **common)
        elif fm.kind == "segment":
            prim = authoring.define_segment_muscle(over, path, points=fm.points, radii=fm.radii,
                                                   interpolation=fm.interpolation, **common)
        else:
            prim = authoring.define_triangle_muscle(over, path, points=fm.points, triangles=fm.triangles,
                                                    radii=fm.radii, **common)
        bounds = np.asarray(fm.shape().bounds(DEFAULT_THRESHOLD), dtype=np.float32)  # the solid f >= T
        prim.GetAttribute("extent").Set(Vt.Vec3fArray.FromNumpy(bounds))
        prim.SetDocumentation(f"usdarm rig: the sample's {fm.name} transferred to this body")
        paths.append(path)
    skin0 = rig0.skins[target.skin_index]
    # weight smoothing for the paper's binding (--rebind, or a skin without weights): the sample's
    # 40 passes over 0.55 cm edges spread a joint's transition over ~12 % of the humerus
    edges = kmeshes.unique_edges(skin0.face_vertex_counts, skin0.face_vertex_indices)
    edge = float(np.median(np.linalg.norm(skin0.bind_points[edges[:, 0]] - skin0.bind_points[edges[:, 1]], axis=1)))
    smoothing = int(np.clip(round((WEIGHT_SPREAD * target.frames.humerus / max(edge, EDGE_FLOOR)) ** 2), *WEIGHT_SMOOTHING_RANGE))
    authoring.apply_skin_settings(over.GetPrimAtPath(skin0.path), muscles=paths, alpha=sample_data.ALPHA,
                                  blend_band=sample_data.BLEND_BAND, projection_target="restValue",
                                  weight_smoothing=smoothing, slide_iterations=slide_iterations_for(edge, target))

    # bindings: read the composed result back as a rig, keep (or replace) the joint weights
    rig = Rig(over, file=file)
    bound_muscles = tuple(kbinding.bind_muscle(m) for m in rig.muscles)
    # the muscle binding of the rigged skin is weighed by eligibility; other skins' are not ours to write
    skins = [kbinding.bind_skin(rig, s, bound_muscles, rebind=rebind, bind_muscles=False) for s in rig.skins]
    recomputed = [s.path for s in skins if s.joints_computed]
    index = next(i for i, s in enumerate(skins) if s.path == skin0.path)
    eligible = eligibility(target, skins[index], muscles)
    values = muscle_binding(skins[index].skin, bound_muscles, eligible)
    skins[index] = dataclasses.replace(skins[index], muscles=values, muscles_computed=True)
    skin = skins[index]
    bound = kbinding.BoundRig(rig=rig, skins=tuple(skins), muscles=bound_muscles)
    with Sdf.ChangeBlock():
        write_binding(layer, bound)
        for path in recomputed:  # the new weights index the skeleton's joint order
            spec = Sdf.CreatePrimInLayer(layer, Sdf.Path(path))
            joints_attr = spec.attributes.get("skel:joints") or Sdf.AttributeSpec(
                spec, "skel:joints", Sdf.ValueTypeNames.TokenArray, Sdf.VariabilityUniform)
            joints_attr.default = Vt.TokenArray(list(rig.joints))
        spec = Sdf.CreatePrimInLayer(layer, Sdf.Path(skin.path))
        name = f"primvars:{ELIGIBILITY}"
        attr = spec.attributes.get(name) or Sdf.AttributeSpec(spec, name, Sdf.ValueTypeNames.FloatArray)
        attr.SetInfo("interpolation", "vertex")
        attr.SetInfo("elementSize", len(muscles))
        attr.default = Vt.FloatArray.FromNumpy(np.ascontiguousarray(eligible.T.reshape(-1)))
    return RigReport(roles=roles, side=side, skin=skin.path, muscles=muscles,
                     bound_vertices=int((values.local_weight > 0).sum()), guessed=guessed, notes=list(notes))


def rig_file(input_path: Path, output_path: Path, *, joint_map: Path | None = None, side: str | None = None,
             rebind: bool = False, print_guess=None) -> RigReport:
    """``usdarm rig``: a layer over the input with the fitted muscles, roles and bindings."""
    from .files import atomic_output, check_output, new_layer_over
    from .rig import Rig, layer_stack_paths, open_stage

    if side is not None and side.upper() not in ("L", "R"):
        raise UsdArmError("", "", f"--side must be L or R, got {side!r}")
    stage = open_stage(input_path)
    inputs = layer_stack_paths(stage)
    check_output(output_path, inputs)
    rig0 = Rig(stage, file=str(input_path))
    roles, side, guessed, notes = resolve_roles(rig0.joints, joint_map, side, file=str(input_path))
    if guessed and print_guess is not None:
        print_guess(roles, side, notes)
    with atomic_output(output_path, inputs=inputs) as tmp:
        layer = new_layer_over(stage, tmp, final_path=output_path, comment="usdarm rig: muscles fitted to this body")
        report = rig_stage(stage, layer, roles=roles, side=side, rebind=rebind, file=str(input_path),
                           guessed=guessed, notes=notes)
        layer.Save()
    return report
