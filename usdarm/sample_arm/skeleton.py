"""The sample's skeleton: the paper's eight joints, their bind pose and binding offsets (cm, Y up).

Joint local axes are described in the package docstring (usdarm.sample_arm).
"""

from __future__ import annotations

import numpy as np

#: Centimetres: the sample is authored in cm.
METERS_PER_UNIT = 0.01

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
#: bind in; elbow straight; forearm in neutral rotation. Not the arm hanging (13 degrees): the
#: armpit's skin has no slack at rest, and raising the arm to 103 degrees from 13 spans a web across
#: the opening armpit (+3.7 % enclosed volume, 3.4x stretch; from 30: +2.3 % and 2.1x).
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
