"""The built-in sample arm: skeleton, skin, muscles and animation as plain numpy data.

This module is pure numpy (no ``pxr``); the authoring layer turns it into a USD stage. It is the
embedded default input of every command, so it is built to look like an arm and to be
anatomically sensible (Min et al. 2000, DESIGN.md §2-§4).

Conventions (docs/CONTRACTS.md)
-------------------------------
* Units: centimetres (``METERS_PER_UNIT = 0.01``). Y up, the character faces +Z, its LEFT arm is on
  the +X side. An adult of about 175 cm: the sternal notch is at y = 143, the shoulder joint (GH)
  at y = 141, the wrist at y ~ 87, the fingertips at y ~ 69.
* 4x4 transforms are row-vector matrices, ``p' = [p, 1] @ M`` (translation in the last row), as
  in USD / Gf. Rows 0-2 of a joint's world matrix are its local X, Y, Z axes in world space.
* Quaternions are (w, x, y, z) and mean what ``Gf.Quatd`` means: ``Gf.Matrix4d().SetRotate(q)``
  is the row-vector matrix ``quat_to_matrix(q)``.
* Times are USD time codes (frames) at ``FPS = 24``.

What is here
------------
``JOINTS``, ``JOINT_PATHS``, ``JOINT_ROLES``, ``PARENTS``   the skeleton (parent before child)
``bind_transforms()``, ``rest_local_transforms()``          (J, 4, 4) world / local bind matrices
``animation()``, ``local_transforms_at(frame)``             the sample motion (frames 0..48)
``skin_mesh(resolution)``                                   closed triangle skin (points, counts, indices)
``MUSCLES``                                                 seven muscles as plain dicts
``BINDING_OFFSETS``, ``binding_offsets()``, ``ALPHA``       skin binding settings

Joint local axes (the same at every joint's bind pose; see ``bind_transforms``)
-------------------------------------------------------------------------------
* Thorax, SC, AC, ST: aligned with the world: +X lateral (left), +Y up, +Z anterior.
  A positive rotation about local +Z ELEVATES the clavicle (SC) / UPWARD-ROTATES the scapula (ST)
  (the lateral end goes up); about +Y retracts (lateral end goes back); about +X is the
  clavicle's axial rotation.
* GH, UH, UR, RA (the arm): +Y along the bone, pointing distally (down the arm, the bind
  abduction included); +Z anterior (world +Z, the arm lies in a frontal plane); +X = Y x Z points
  medially (and slightly up). Positive rotation about local +X is FLEXION (the distal end swings
  forward: shoulder flexion at GH, elbow flexion at UH, wrist flexion at RA); about local +Z is
  ABDUCTION (the arm swings out and up sideways, for this left arm); about local +Y is INTERNAL
  rotation at GH and PRONATION at UR (the palm, facing the thigh at bind, turns to face backward).
  All abduction axes (SC, ST, GH local Z) are parallel to world Z at bind, so the shoulder
  girdle's rotations and the gleno-humeral one add up in the frontal plane.

Muscles (``MUSCLES``, plain dicts; keys follow authoring.MuscleSpec)
--------------------------------------------------------------------
Every dict has: name, kind ("point" S^P | "segment" S^L | "triangle" S^T), origin_role /
origin_joint (role and joint path token), origin_point (3,), insertion_role / insertion_joint,
insertion_point (3,) (bind space, cm), field_function "wyvill", threshold 0.5, approx_volume
(cm^3, the paper's formula) and a note. Sizes are ISO-SURFACE sizes (CONTRACTS.md).
  point    : center_fraction (centre = origin + f (insertion - origin)), axes (a, b, c) with a
             along origin -> insertion, b_direction (3,) unit and perpendicular to it. Note that
             a is the belly's semi-axis, not |insertion - origin|: scale it by L'/L when the
             muscle's length changes.
  segment  : points (n+1, 3) from origin to insertion (points[0] = origin_point, points[-1] =
             insertion_point), radii (n,), t (n+1,) arc-length fractions.
  triangle : points (m, 3), triangles (k, 3) int64 wound counter-clockwise seen from outside
             (normals toward the skin), radii (k,), t (m,) row fractions (0 on the origin line,
             1 on the insertion).

Volumes (cm^3): paper's approximation (4/3 pi a b c; sum pi r^2 L; sum 2 A r) and, measured by
marching cubes, the true volume inside f = T of the summed Wyvill field:

    muscle            paper   true   source of the size
    bicepsBrachii       140    139   Holzbaur et al. 2007 (~140)
    tricepsBrachii      365    363   Holzbaur et al. 2007 (~370)
    brachialis           97    111   chosen (kept below Holzbaur's to fit under the biceps)
    brachioradialis      61     65   chosen (Holzbaur ~65)
    deltoid             241    487   Holzbaur: ~15 % of the limb's muscle volume, 200-250
    pectoralisMajor     316    495   chosen (clavicular + sternocostal heads)
    trapezius           189    286   chosen (upper and middle fibres, one side)

The sheets' true volumes are ~1.5-2x the paper's 2 A r: their triangles' fields add up where
triangles meet, so the iso-surface lies at up to 1.62 r over a shared vertex.

Skin (``skin_mesh``)
--------------------
An implicit surface (tapered capsules, ellipsoids and two lofts, smooth-min blended),
polygonized by marching cubes and Taubin-smoothed: ~30k vertices in ~0.4 s. The torso runs from
the waist (flat, rounded cut at y = 103) to a neck stub (y = 152.5); the right shoulder is rounded
off like a mannequin's; the left arm (in an A-pose) stands clear of the chest below the armpit (the
arm and the torso blend only above y = 125-133), the hand is a mitten with a thumb. The skin over the biceps,
triceps, brachialis and brachioradialis is their own iso-surface grown by a thin fat layer, so
it bulges where they are; the sheets are laid a few mm under the skin.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "ALPHA",
    "ANTERIOR",
    "ARM_DISTAL",
    "ARM_LATERAL",
    "BINDING_OFFSETS",
    "BIND_ABDUCTION_DEG",
    "BLEND_BAND",
    "FIRST_FRAME",
    "FOREARM_LENGTH",
    "FPS",
    "FULL_ABDUCTION_FRAME",
    "FULL_FLEXION_FRAME",
    "HAND_LENGTH",
    "HUMERUS_LENGTH",
    "JOINTS",
    "JOINT_PATHS",
    "JOINT_ROLES",
    "LAST_FRAME",
    "METERS_PER_UNIT",
    "MUSCLES",
    "PARENTS",
    "SKIN_RESOLUTION",
    "animation",
    "bind_positions",
    "bind_transforms",
    "binding_offsets",
    "bone_lengths",
    "joint_angles_at",
    "local_transforms_at",
    "matrix_to_quat",
    "muscle",
    "quat_to_matrix",
    "rest_local_transforms",
    "skin_mesh",
    "skin_signed_distance",
    "world_transforms",
]

METERS_PER_UNIT = 0.01
FPS = 24.0

# --------------------------------------------------------------------------------------------
# skeleton
# --------------------------------------------------------------------------------------------

#: (joint path token, role), parent before child: one chain from the thorax to the wrist.
JOINTS: list[tuple[str, str]] = [
    ("Thorax", "thorax"),
    ("Thorax/SC", "SC"),
    ("Thorax/SC/AC", "AC"),
    ("Thorax/SC/AC/ST", "ST"),
    ("Thorax/SC/AC/ST/GH", "GH"),
    ("Thorax/SC/AC/ST/GH/UH", "UH"),
    ("Thorax/SC/AC/ST/GH/UH/UR", "UR"),
    ("Thorax/SC/AC/ST/GH/UH/UR/RA", "RA"),
]
JOINT_PATHS: list[str] = [p for p, _ in JOINTS]
JOINT_ROLES: list[str] = [r for _, r in JOINTS]
#: (J,) parent index of each joint, -1 for the root.
PARENTS: np.ndarray = np.array([-1, 0, 1, 2, 3, 4, 5, 6], dtype=np.int64)
_J = {role: i for i, role in enumerate(JOINT_ROLES)}

#: Bind pose: the arm is abducted this much (degrees, in the frontal plane), an A-pose as modellers
#: bind in; elbow straight; forearm in neutral rotation. Why not the arm hanging (13 degrees, until
#: session 3): the armpit's skin has no slack at rest, and raising the arm to 103 degrees from 13
#: spanned a web across the opening armpit that enclosed 3.7 % more volume (plain LBS 3.8 %) and
#: stretched 3.4x; from 30, +2.3 % and 2.1x, for the same final pose.
BIND_ABDUCTION_DEG = 30.0
HUMERUS_LENGTH = 30.0  # GH -> UH (centre of the humeral head -> elbow flexion axis)
FOREARM_LENGTH = 25.0  # UH -> RA (elbow axis -> wrist centre)
UR_OFFSET = 2.5  # UH -> UR: the pronation joint sits just below the elbow, on the forearm axis
HAND_LENGTH = 19.0  # RA -> fingertips (the mitten's tip)

_TH = np.radians(BIND_ABDUCTION_DEG)
#: Unit directions of the bind arm: distal (down the humerus and forearm), lateral (perpendicular,
#: in the frontal plane, pointing away from the body) and anterior.
ARM_DISTAL = np.array([np.sin(_TH), -np.cos(_TH), 0.0])
ARM_LATERAL = np.array([np.cos(_TH), np.sin(_TH), 0.0])
ANTERIOR = np.array([0.0, 0.0, 1.0])

# Anatomical landmarks (cm). Shoulder joint: the humeral head's centre, under the acromion.
_GH = np.array([18.5, 141.0, -0.8])


def _arm(s: float, lateral: float = 0.0, anterior: float = 0.0) -> np.ndarray:
    """Bind-space point at s cm down the arm from GH, offset laterally / anteriorly (cm)."""
    return _GH + s * ARM_DISTAL + lateral * ARM_LATERAL + anterior * ANTERIOR


_JOINT_POSITIONS = np.array(
    [
        # thorax: the root, at the body centre in the middle of the ribcage (sternal notch 143,
        # lower ribs ~103). Its bone runs up to the SC joint; placed this low (rather than at
        # nipple height) so that the whole torso, the waist included, is nearer to it than to
        # the elbow once BINDING_OFFSETS["thorax"] applies.
        [0.0, 122.0, 0.0],
        # SC: sterno-clavicular joint, just lateral of the sternal notch (0, 143, 5.5)
        [2.3, 142.3, 4.6],
        # AC: acromio-clavicular joint, the clavicle's lateral end (clavicle ~15.5 cm)
        [16.6, 145.1, -1.6],
        # ST: scapulo-thoracic joint, placed on the scapula: mid spine of the scapula, on the
        # back of the thorax. Its rotation about local Z is the scapula's upward rotation.
        [12.0, 141.5, -5.6],
        # GH: gleno-humeral joint (humeral head centre)
        _GH,
        # UH: ulno-humeral joint (elbow flexion axis, between the epicondyles)
        _arm(HUMERUS_LENGTH),
        # UR: ulno-radial joint (pronation/supination), just below the elbow on the forearm axis
        _arm(HUMERUS_LENGTH + UR_OFFSET),
        # RA: radiocarpal joint (wrist centre)
        _arm(HUMERUS_LENGTH + FOREARM_LENGTH),
    ],
    dtype=np.float64,
)

_ARM_FRAME = np.stack([-ARM_LATERAL, ARM_DISTAL, ANTERIOR])  # rows: local X, Y, Z in world
_JOINT_FRAMES = np.stack([np.eye(3)] * 4 + [_ARM_FRAME] * 4)


def bind_positions() -> np.ndarray:
    """(J, 3) float64 joint positions at bind, cm, in ``JOINTS`` order."""
    return _JOINT_POSITIONS.copy()


def bind_transforms() -> np.ndarray:
    """(J, 4, 4) float64 world-space (= skeleton-space) bind matrices, row-vector convention.

    Rows 0-2 are the joint's local X, Y, Z axes in world space (see the module docstring for what
    rotating about each means); row 3 is the joint's position.
    """
    m = np.zeros((len(JOINTS), 4, 4))
    m[:, :3, :3] = _JOINT_FRAMES
    m[:, 3, :3] = _JOINT_POSITIONS
    m[:, 3, 3] = 1.0
    return m


def rest_local_transforms() -> np.ndarray:
    """(J, 4, 4) float64 joint-local rest matrices (relative to the parent), row-vector convention.

    world[j] = local[j] @ world[parent[j]]; the root's local matrix is its world matrix. This is
    the bind pose, and it equals ``local_transforms_at(0)``.
    """
    world = bind_transforms()
    local = world.copy()
    for j, p in enumerate(PARENTS):
        if p >= 0:
            local[j] = world[j] @ np.linalg.inv(world[p])
    return local


def bone_lengths() -> dict[str, float]:
    """Distance (cm) from each non-leaf joint to its child, keyed by role, plus "hand" (RA -> tip)."""
    out = {}
    for j, p in enumerate(PARENTS):
        if p >= 0:
            out[JOINT_ROLES[p]] = float(np.linalg.norm(_JOINT_POSITIONS[j] - _JOINT_POSITIONS[p]))
    out["hand"] = HAND_LENGTH
    return out


# --------------------------------------------------------------------------------------------
# rotations
# --------------------------------------------------------------------------------------------


def _axis_rotation(axis: int, degrees: float) -> np.ndarray:
    """(3, 3) row-vector matrix of a right-handed rotation about local axis 0/1/2 (x/y/z)."""
    c, s = np.cos(np.radians(degrees)), np.sin(np.radians(degrees))
    i, k = [(1, 2), (2, 0), (0, 1)][axis]
    m = np.eye(3)
    # row-vector form: e_i -> c e_i + s e_k, e_k -> -s e_i + c e_k
    m[i, i], m[i, k], m[k, i], m[k, k] = c, s, -s, c
    return m


def quat_to_matrix(q) -> np.ndarray:
    """Quaternion(s) (..., 4) as (w, x, y, z) -> (..., 3, 3) row-vector rotation matrices (as Gf)."""
    q = np.asarray(q, dtype=np.float64)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = np.moveaxis(q, -1, 0)
    col = np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
            np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
            np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
        ],
        -2,
    )  # column-vector matrix v' = R v
    return np.swapaxes(col, -1, -2)


def matrix_to_quat(m) -> np.ndarray:
    """(..., 3, 3) row-vector rotation matrices -> (..., 4) unit quaternions (w, x, y, z), w >= 0."""
    m = np.asarray(m, dtype=np.float64)
    r = np.swapaxes(m, -1, -2)  # column-vector form
    flat = r.reshape(-1, 3, 3)
    out = np.empty((flat.shape[0], 4))
    for n, a in enumerate(flat):
        tr = a[0, 0] + a[1, 1] + a[2, 2]
        if tr > 0:
            s = 2.0 * np.sqrt(tr + 1.0)
            q = [0.25 * s, (a[2, 1] - a[1, 2]) / s, (a[0, 2] - a[2, 0]) / s, (a[1, 0] - a[0, 1]) / s]
        elif a[0, 0] > a[1, 1] and a[0, 0] > a[2, 2]:
            s = 2.0 * np.sqrt(1.0 + a[0, 0] - a[1, 1] - a[2, 2])
            q = [(a[2, 1] - a[1, 2]) / s, 0.25 * s, (a[0, 1] + a[1, 0]) / s, (a[0, 2] + a[2, 0]) / s]
        elif a[1, 1] > a[2, 2]:
            s = 2.0 * np.sqrt(1.0 + a[1, 1] - a[0, 0] - a[2, 2])
            q = [(a[0, 2] - a[2, 0]) / s, (a[0, 1] + a[1, 0]) / s, 0.25 * s, (a[1, 2] + a[2, 1]) / s]
        else:
            s = 2.0 * np.sqrt(1.0 + a[2, 2] - a[0, 0] - a[1, 1])
            q = [(a[1, 0] - a[0, 1]) / s, (a[0, 2] + a[2, 0]) / s, (a[1, 2] + a[2, 1]) / s, 0.25 * s]
        q = np.asarray(q)
        out[n] = (q if q[0] >= 0 else -q) / np.linalg.norm(q)
    return out.reshape(m.shape[:-2] + (4,))


# --------------------------------------------------------------------------------------------
# animation
# --------------------------------------------------------------------------------------------

FIRST_FRAME = 0
#: Frame at which the elbow is flexed 130 degrees (and the forearm pronated 70 degrees).
FULL_FLEXION_FRAME = 24
#: Frame at which the arm is abducted furthest (elbow straight again).
FULL_ABDUCTION_FRAME = 48
LAST_FRAME = 48

ELBOW_FLEXION_DEG = 130.0
PRONATION_DEG = 70.0
#: The arm's abduction from hanging at FULL_ABDUCTION_FRAME: 13 degrees above horizontal (the pose
#: the sample has always ended in).
FINAL_ARM_ABDUCTION_DEG = 103.0
#: The shoulder's abduction from the bind pose to there (73 degrees), split in scapulohumeral rhythm
#: 2:1: gleno-humeral two thirds, scapulo-thoracic one third = clavicle elevation at SC + scapular
#: upward rotation at ST in the ratio 8 : 22.
SHOULDER_ABDUCTION_DEG = FINAL_ARM_ABDUCTION_DEG - BIND_ABDUCTION_DEG
GH_ABDUCTION_DEG = SHOULDER_ABDUCTION_DEG * 2.0 / 3.0
SC_ELEVATION_DEG = SHOULDER_ABDUCTION_DEG / 3.0 * 8.0 / 30.0
ST_UPWARD_ROTATION_DEG = SHOULDER_ABDUCTION_DEG / 3.0 * 22.0 / 30.0


def _ease(u):
    """Cosine ease in/out on [0, 1] (zero velocity at both ends)."""
    u = np.clip(u, 0.0, 1.0)
    return 0.5 - 0.5 * np.cos(np.pi * u)


def joint_angles_at(frame: float) -> dict[str, float]:
    """Joint angles (degrees) of the sample motion at a (fractional) frame.

    frames 0 -> 24: elbow flexion 0 -> 130 with pronation 0 -> 70 (ease in/out);
    frames 24 -> 48: elbow and forearm back to 0 while the shoulder abducts 0 -> 73 from the bind
    pose (to 103 from hanging: GH 48.7, SC elevation 6.5, ST upward rotation 17.8). Constant
    outside [0, 48].
    """
    f = float(frame)
    bend = _ease(f / FULL_FLEXION_FRAME) if f <= FULL_FLEXION_FRAME else 1.0 - _ease(
        (f - FULL_FLEXION_FRAME) / (FULL_ABDUCTION_FRAME - FULL_FLEXION_FRAME)
    )
    raise_ = _ease((f - FULL_FLEXION_FRAME) / (FULL_ABDUCTION_FRAME - FULL_FLEXION_FRAME))
    return {
        "elbow_flexion": ELBOW_FLEXION_DEG * float(bend),
        "pronation": PRONATION_DEG * float(bend),
        "gh_abduction": GH_ABDUCTION_DEG * float(raise_),
        "sc_elevation": SC_ELEVATION_DEG * float(raise_),
        "st_upward_rotation": ST_UPWARD_ROTATION_DEG * float(raise_),
    }


def _local_rotation_deltas(frame: float) -> np.ndarray:
    """(J, 3, 3) rotations applied in each joint's own frame (row-vector) at a frame."""
    a = joint_angles_at(frame)
    d = np.stack([np.eye(3)] * len(JOINTS))
    d[_J["SC"]] = _axis_rotation(2, a["sc_elevation"])
    d[_J["ST"]] = _axis_rotation(2, a["st_upward_rotation"])
    d[_J["GH"]] = _axis_rotation(2, a["gh_abduction"])
    d[_J["UH"]] = _axis_rotation(0, a["elbow_flexion"])
    d[_J["UR"]] = _axis_rotation(1, a["pronation"])
    return d


def local_transforms_at(frame: float) -> np.ndarray:
    """(J, 4, 4) float64 joint-local transforms at a (fractional) frame, row-vector convention.

    local = [delta rotation in the joint's own frame] then the rest local transform; the
    translations never change. ``local_transforms_at(0)`` is ``rest_local_transforms()`` exactly.
    """
    rest = rest_local_transforms()
    d = _local_rotation_deltas(frame)
    out = rest.copy()
    out[:, :3, :3] = d @ rest[:, :3, :3]
    return out


def world_transforms(local: np.ndarray) -> np.ndarray:
    """(J, 4, 4) skeleton-space transforms from (J, 4, 4) local ones (world = local @ parent's)."""
    world = np.array(local, dtype=np.float64, copy=True)
    for j, p in enumerate(PARENTS):
        if p >= 0:
            world[j] = local[j] @ world[p]
    return world


def animation(first: int = FIRST_FRAME, last: int = LAST_FRAME):
    """The sample motion sampled at every whole frame.

    Returns
    -------
    times        : (F,) float64 time codes (frames; ``FPS`` per second), first..last inclusive
                   (49 frames by default).
    rotations    : (F, J, 4) float64 joint-local rotations as quaternions (w, x, y, z).
    translations : (F, J, 3) float64 joint-local translations (constant: the rest ones).
    Scales are 1. Frame 0 is the bind pose exactly.
    """
    times = np.arange(first, last + 1, dtype=np.float64)
    local = np.stack([local_transforms_at(t) for t in times])
    rotations = matrix_to_quat(local[:, :, :3, :3])
    translations = local[:, :, 3, :3].copy()
    return times, rotations, translations


# --------------------------------------------------------------------------------------------
# implicit primitives for the skin (approximate signed distances, negative inside, cm)
# --------------------------------------------------------------------------------------------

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


def _frame_from(axis, hint):
    """Rows (a, b, c): a = unit axis, b = hint made perpendicular, c = a x b."""
    a = np.asarray(axis, dtype=np.float64)
    a = a / np.linalg.norm(a)
    b = np.asarray(hint, dtype=np.float64) - np.dot(hint, a) * a
    b = b / np.linalg.norm(b)
    return np.stack([a, b, np.cross(a, b)])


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


# --------------------------------------------------------------------------------------------
# muscles: point (ellipsoid) and chain muscles first (the skin's arm wraps them), sheets later
# --------------------------------------------------------------------------------------------

FIELD_FUNCTION = "wyvill"
THRESHOLD = 0.5


def _wyvill(s):
    """Wyvill's C(s) = 1 - 4/9 s^6 + 17/9 s^4 - 22/9 s^2 on [0, 1], 0 beyond."""
    u = np.clip(s, 0.0, 1.0) ** 2
    return 1.0 - 4.0 / 9.0 * u**3 + 17.0 / 9.0 * u**2 - 22.0 / 9.0 * u


def _wyvill_inverse(y):
    """s in [0, 1] with C(s) = y (C decreases on [0, 1]), by bisection."""
    y = np.asarray(y, dtype=np.float64)
    lo, hi = np.zeros_like(y), np.ones_like(y)
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        above = _wyvill(mid) > y
        lo, hi = np.where(above, mid, lo), np.where(above, hi, mid)
    return 0.5 * (lo + hi)




def _point_muscle(name, origin_role, origin, insertion_role, insertion, center_fraction, axes, b_hint, note):
    origin = np.asarray(origin, dtype=np.float64)
    insertion = np.asarray(insertion, dtype=np.float64)
    frame = _frame_from(insertion - origin, b_hint)
    a, b, c = axes
    return {
        "name": name,
        "kind": "point",
        "origin_role": origin_role,
        "origin_joint": JOINT_PATHS[_J[origin_role]],
        "origin_point": origin,
        "insertion_role": insertion_role,
        "insertion_joint": JOINT_PATHS[_J[insertion_role]],
        "insertion_point": insertion,
        "center_fraction": float(center_fraction),
        "axes": np.array(axes, dtype=np.float64),
        "b_direction": frame[1],
        "field_function": FIELD_FUNCTION,
        "threshold": THRESHOLD,
        "approx_volume": float(4.0 / 3.0 * np.pi * a * b * c),
        "note": note,
    }


def _chain_muscle(name, origin_role, insertion_role, points, radii, note):
    points = np.asarray(points, dtype=np.float64)
    radii = np.asarray(radii, dtype=np.float64)
    lengths = np.linalg.norm(np.diff(points, axis=0), axis=1)
    cum = np.r_[0.0, np.cumsum(lengths)]
    return {
        "name": name,
        "kind": "segment",
        "origin_role": origin_role,
        "origin_joint": JOINT_PATHS[_J[origin_role]],
        "origin_point": points[0].copy(),
        "insertion_role": insertion_role,
        "insertion_joint": JOINT_PATHS[_J[insertion_role]],
        "insertion_point": points[-1].copy(),
        "points": points,
        "radii": radii,
        "t": cum / cum[-1],
        "field_function": FIELD_FUNCTION,
        "threshold": THRESHOLD,
        "approx_volume": float(np.pi * (radii**2 * lengths).sum()),
        "note": note,
    }


_BICEPS = _point_muscle(
    "bicepsBrachii",
    "ST", _arm(-2.0, -2.2, 4.0),  # coracoid process (short head; the long head's supraglenoid
    # tubercle is deeper, just above the humeral head)
    "UR", _arm(32.8, 0.2, 1.6),  # radial tuberosity, 2.8 cm below the elbow axis
    0.47, (9.1, 2.3, 1.6), ARM_LATERAL,  # belly over the front of the mid/distal humerus; wide ML
    "Holzbaur et al. 2007: ~140 cm^3 (both heads); paper volume 4/3 pi a b c",
)
_TRICEPS = _point_muscle(
    "tricepsBrachii",
    "ST", _arm(3.0, -1.0, -3.0),  # infraglenoid tubercle (long head), behind/below the glenoid
    "UH", _arm(29.2, 0.2, -3.4),  # olecranon, behind the elbow axis
    0.48, (13.6, 3.2, 2.0), ARM_LATERAL,  # three heads as one broad belly on the back of the arm
    "Holzbaur et al. 2007: ~370 cm^3 (three heads); paper volume 4/3 pi a b c",
)
_BRACHIALIS = _chain_muscle(
    "brachialis",
    "GH", "UH",
    [
        _arm(15.0, 1.5, 2.0),  # origin: anterior surface of the distal half of the humerus
        _arm(28.0, 1.0, 2.45),  # belly in front of the distal humerus and the elbow joint
        _arm(32.5, -0.7, 1.1),  # insertion: coronoid process / tuberosity of the ulna
    ],
    [1.45, 0.85],
    "chosen ~100 cm^3 (deep to the biceps); paper volume sum pi r^2 L",
)
_BRACHIORADIALIS = _chain_muscle(
    "brachioradialis",
    "GH", "UR",
    [
        _arm(21.5, 2.3, -0.2),  # origin: lateral supracondylar ridge of the humerus
        # (passes in front of the lateral epicondyle)
        _arm(34.0, 2.3, 1.9),  # belly ("mobile wad") on the radial border of the forearm
        _arm(44.0, 1.5, 2.5),  # musculotendinous junction, mid-forearm
        _arm(54.2, 0.6, 2.2),  # insertion: radial styloid (the thumb side faces forward here)
    ],
    [0.95, 0.8, 0.4],
    "chosen ~60 cm^3 (Holzbaur et al. 2007: ~65); paper volume sum pi r^2 L",
)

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
        if _wyvill(0.5 * mid / r1) + _wyvill(0.5 * mid / r2) > THRESHOLD:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def _muscle_bulges():
    """Skin primitives that wrap the point and chain muscles of the arm with a thin fat layer."""
    prims = []
    for m in (_BICEPS, _TRICEPS):
        o, i = m["origin_point"], m["insertion_point"]
        frame = _frame_from(i - o, m["b_direction"])
        center = o + m["center_fraction"] * (i - o)
        prims.append(_ellipsoid_prim(center, frame, m["axes"], blend=_BULGE_BLEND, grow=_FAT))
    for m in (_BRACHIALIS, _BRACHIORADIALIS):  # thinner fat over these, a narrower blend
        pts, radii = m["points"], m["radii"]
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


# --------------------------------------------------------------------------------------------
# sheet muscles (S^T): small triangle meshes laid under the skin, following its curvature
# --------------------------------------------------------------------------------------------

#: Clearance (cm) kept between a sheet muscle's iso-surface and the skin at rest: small, so that
#: the skin over the sheet still lies inside the sheet's field (f > ALPHA) and binds to it.
_SHEET_CLEARANCE = 0.25


def _triangle_distance(x, a, b, c):
    """(n,) distance from points x (n, 3) to the triangle (a, b, c) (Ericson's closest point)."""
    ab, ac = b - a, c - a
    ap, bp, cp = x - a, x - b, x - c
    d1, d2, d3, d4, d5, d6 = ap @ ab, ap @ ac, bp @ ab, bp @ ac, cp @ ab, cp @ ac
    va, vb, vc = d3 * d6 - d5 * d4, d5 * d2 - d1 * d6, d1 * d4 - d3 * d2
    total = va + vb + vc
    total = np.where(total == 0.0, 1e-30, total)
    q = a + (vb / total)[:, None] * ab + (vc / total)[:, None] * ac  # inside the face
    done = np.zeros(len(x), dtype=bool)

    def put(mask, value):
        nonlocal done
        mask = mask & ~done
        q[mask] = value[mask] if np.ndim(value) == 2 else value
        done |= mask

    def safe(num, den):
        return num / np.where(den == 0.0, 1e-30, den)

    put((d1 <= 0) & (d2 <= 0), a)
    put((d3 >= 0) & (d4 <= d3), b)
    put((d6 >= 0) & (d5 <= d6), c)
    put((vc <= 0) & (d1 >= 0) & (d3 <= 0), a + safe(d1, d1 - d3)[:, None] * ab)
    put((vb <= 0) & (d2 >= 0) & (d6 <= 0), a + safe(d2, d2 - d6)[:, None] * ac)
    put((va <= 0) & (d4 >= d3) & (d5 >= d6), b + safe(d4 - d3, (d4 - d3) + (d5 - d6))[:, None] * (c - b))
    return np.linalg.norm(x - q, axis=1)


def _sheet_field(points, tris, radius, x):
    """(n,) summed Wyvill field of a sheet (iso radius ``radius``, T = 0.5) at points x (n, 3)."""
    f = np.zeros(len(x))
    for i, j, k in tris:
        f += _wyvill(0.5 * _triangle_distance(x, points[i], points[j], points[k]) / radius)
    return f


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


def _lay_sheet(place, tris, n_points, radius, free):
    """Points (n, 3) of a sheet laid under the skin so that its TRUE iso-surface clears the skin.

    place(depth (n,)) -> (n, 3) puts each vertex ``depth`` under the skin (vertices not in
    ``free``, e.g. insertions deep inside the arm, stay where ``place`` puts them). Start: the
    iso height of a flat sheet over a vertex shared by k triangles, 2 r C^-1(T / k), plus the
    clearance. Then, a few times over: at every vertex, edge midpoint and face centroid, find the
    summed field's iso-surface along the skin normal, read the skin's signed distance there, and
    push the vertices of any sample that is short of the clearance deeper by the shortfall.
    """
    tris = np.asarray(tris)
    k = np.bincount(tris.ravel(), minlength=n_points)
    depth = 2.0 * radius * _wyvill_inverse(THRESHOLD / np.maximum(k, 1)) + _SHEET_CLEARANCE
    edges = np.unique(np.sort(np.vstack([tris[:, [0, 1]], tris[:, [1, 2]], tris[:, [2, 0]]]), axis=1), axis=0)
    # samples as (m, 3) vertex-weight rows over up to three vertices
    idx = np.vstack([np.stack([np.arange(n_points)] * 3, 1), np.c_[edges, edges[:, :1]], tris])
    wts = np.vstack([np.tile([1.0, 0.0, 0.0], (n_points, 1)), np.tile([0.5, 0.5, 0.0], (len(edges), 1)),
                     np.full((len(tris), 3), 1.0 / 3.0)])
    is_free = np.zeros(n_points, dtype=bool)
    is_free[free] = True
    use = is_free[idx].any(axis=1)
    idx, wts = idx[use], wts[use]
    for _ in range(4):
        points = place(depth)
        q = (points[idx] * wts[:, :, None]).sum(axis=1)
        n = _skin_normals(q)
        lo = np.zeros(len(q))
        hi = np.full(len(q), 4.0 * radius)
        for _ in range(16):  # the field decreases along the normal beyond the sheet
            mid = 0.5 * (lo + hi)
            inside = _sheet_field(points, tris, radius, q + mid[:, None] * n) > THRESHOLD
            lo, hi = np.where(inside, mid, lo), np.where(inside, hi, mid)
        short = skin_signed_distance(q + hi[:, None] * n) + _SHEET_CLEARANCE
        push = np.zeros(n_points)
        for c in range(3):
            np.maximum.at(push, idx[:, c], np.where(wts[:, c] > 0, short, 0.0))
        if push[is_free].max() <= 0.01:
            break
        depth = depth + np.where(is_free, np.maximum(push, 0.0), 0.0)
    return place(depth)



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


def _sheet_muscle(name, origin_role, origin_point, insertion_role, insertion_point, points, tris, radius, t, note):
    points = np.asarray(points, dtype=np.float64)
    corners = points[tris]
    areas = 0.5 * np.linalg.norm(np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]), axis=1)
    radii = np.full(len(tris), float(radius))
    return {
        "name": name,
        "kind": "triangle",
        "origin_role": origin_role,
        "origin_joint": JOINT_PATHS[_J[origin_role]],
        "origin_point": np.asarray(origin_point, dtype=np.float64),
        "insertion_role": insertion_role,
        "insertion_joint": JOINT_PATHS[_J[insertion_role]],
        "insertion_point": np.asarray(insertion_point, dtype=np.float64),
        "points": points,
        "triangles": tris,
        "radii": radii,
        "t": np.asarray(t, dtype=np.float64),
        "field_function": FIELD_FUNCTION,
        "threshold": THRESHOLD,
        "approx_volume": float((2.0 * areas * radii).sum()),
        "note": note,
    }


_DELTOID_RADIUS = 0.52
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

    points = _lay_sheet(place, tris, 22, r, np.arange(21))
    t = np.r_[np.zeros(7), np.full(7, 0.4), np.full(7, 0.7), 1.0]
    origin = _arm(-3.2, 1.2, -0.6)  # acromion (lateral border), the middle of the origin line
    return _sheet_muscle("deltoid", "AC", origin, "GH", apex, points, tris, r, t,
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
        rows = [origin_row]
        for i, t in ((1, 1.0 / 3.0), (2, 2.0 / 3.0)):
            guess = (1 - t) * origin_row + t * ins
            d = (1 - t) * odir + t * idir
            d /= np.linalg.norm(d, axis=1, keepdims=True)
            rows.append(_under_skin(guess - 6.0 * d, d, depth[i]))
        return np.vstack(rows + [ins])

    points = _lay_sheet(place, tris, 24, r, np.arange(18))
    t = np.repeat([0.0, 1.0 / 3.0, 2.0 / 3.0, 1.0], 6)
    origin = points[2:4].mean(axis=0)  # manubrium / body of the sternum
    return _sheet_muscle("pectoralisMajor", "thorax", origin, "GH", ins.mean(axis=0), points, tris, r, t,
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
        rows = [origin_row]
        for i, t in ((1, 1.0 / 3.0), (2, 2.0 / 3.0)):
            guess = (1 - t) * origin_row + t * ins_row
            d = (1 - t) * odir + t * idir
            d /= np.linalg.norm(d, axis=1, keepdims=True)
            rows.append(_under_skin(guess - 6.0 * d, d, depth[i]))
        return np.vstack(rows + [ins_row])

    points = _lay_sheet(place, tris, 24, r, np.arange(24))
    t = np.repeat([0.0, 1.0 / 3.0, 2.0 / 3.0, 1.0], 6)
    origin = points[1:3].mean(axis=0)  # spinous processes C7 - T1
    insertion = points[19].copy()  # acromion
    return _sheet_muscle("trapezius", "thorax", origin, "AC", insertion, points, tris, r, t,
                         "chosen ~190 cm^3 (upper + middle fibres, one side); paper volume sum 2 A r")


# --------------------------------------------------------------------------------------------
# binding settings
# --------------------------------------------------------------------------------------------

#: delta(v) (cm) of the paper's face-to-joint metric d(f, v) = min(|f_c - v|, |f_c - child(v)|,
#: |f_c - l(v)| + delta(v)) per joint role. The thorax's bone (root -> SC) is short and near the
#: midline, so without an offset the side of the chest and the waist bind to the humerus or
#: even the elbow; -10 makes the thorax win on the whole torso (side included) while every face
#: of the arm more than ~8 cm below the shoulder still binds to GH / UH / UR / RA.
BINDING_OFFSETS: dict[str, float] = {
    "thorax": -10.0,
    "SC": 0.0,
    "AC": 0.0,
    "ST": 0.0,
    "GH": 0.0,
    "UH": 0.0,
    "UR": 0.0,
    "RA": 0.0,
}


def binding_offsets() -> np.ndarray:
    """(J,) float64 ``BINDING_OFFSETS`` in ``JOINTS`` order (as arm:bindingOffsets is authored)."""
    return np.array([BINDING_OFFSETS[r] for r in JOINT_ROLES], dtype=np.float64)


#: Suggested skin-to-muscle binding threshold alpha (< T = 0.5): a skin vertex binds to the muscle
#: of strongest field where that field exceeds ALPHA. A Wyvill field ends at twice a primitive's
#: iso size, and the summed field of a sheet ends within ~0.4 r of its (bulged) iso-surface over
#: shared vertices, so with a few mm of fat over the muscles the skin sees small values. Of the
#: skin vertices within 1.5 cm of each muscle, these have f > ALPHA (ALPHA = 0.05 | 0.10):
#: biceps 98 | 83 %, triceps 100 | 100 %, brachialis 63 | 49 %, brachioradialis 12 | 4 %,
#: deltoid 10 | 4 %, pectoralis major 8 | 3 %, trapezius 1 | 1 %. No skin vertex lies inside a
#: muscle (f < 0.33 everywhere). arm:blendBand must be <= ALPHA.
ALPHA = 0.05
#: Suggested arm:blendBand for ALPHA (the band below alpha over which local deformation fades out).
BLEND_BAND = 0.04


def _build_muscles():
    return [_BICEPS, _TRICEPS, _BRACHIALIS, _BRACHIORADIALIS, _deltoid(), _pectoralis(), _trapezius()]


def muscle(name: str) -> dict:
    """The ``MUSCLES`` entry called ``name`` (KeyError if there is none)."""
    for m in __getattr__("MUSCLES"):
        if m["name"] == name:
            return m
    raise KeyError(name)


_MUSCLES = None


def __getattr__(name):  # MUSCLES is built on first use (the sheets are laid on the skin)
    global _MUSCLES
    if name == "MUSCLES":
        if _MUSCLES is None:
            _MUSCLES = _build_muscles()
        return _MUSCLES
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
