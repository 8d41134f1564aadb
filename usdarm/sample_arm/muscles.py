"""The sample's muscles: two ellipsoids and two chains on the arm; the three sheets come from sheets.py.

Muscle records (``MUSCLES``: SampleMuscle, each wrapping the MuscleSpec that is authored)
----------------------------------------------------------------------------------------
Every record has: name, spec (kind "point" S^P | "segment" S^L | "triangle" S^T; origin_joint,
origin_point (3,), insertion_joint, insertion_point (3,), bind space, cm; field_function "wyvill",
threshold 0.5), origin_role / insertion_role, approx_volume (cm^3, the paper's formula) and a note. Sizes are ISO-SURFACE sizes (docs/CONTRACTS.md).
  point    : center_fraction (centre = origin + f (insertion - origin)), axes (a, b, c) with a
             along origin -> insertion, b_direction (3,) unit and perpendicular to it. Note that
             a is the belly's semi-axis, not |insertion - origin|: scale it by L'/L when the
             muscle's length changes.
  segment  : points (n+1, 3) from origin to insertion (points[0] = origin_point, points[-1] =
             insertion_point), radii (n,); the record's t (n+1,) arc-length fractions.
  triangle : points (m, 3), triangles (k, 3) int64 wound counter-clockwise seen from outside
             (normals toward the skin), vertex_radii (m,) (smooth sheets: arm:vertexRadii); the
             record's t (m,) row fractions (0 on the origin line, 1 on the insertion).

Volumes (cm^3): paper's approximation (4/3 pi a b c; sum pi r^2 L; sum 2 A r, r the mean of a
triangle's corner radii) and, measured by marching cubes, the true volume inside f = T of the
Wyvill field:

    muscle            paper   true   source of the size
    bicepsBrachii       140    140   Holzbaur et al. 2007 (~140)
    tricepsBrachii      365    364   Holzbaur et al. 2007 (~370)
    brachialis           97    111   chosen (kept below Holzbaur's to fit under the biceps)
    brachioradialis      61     66   chosen (Holzbaur ~65)
    deltoid             186    211   Holzbaur: ~15 % of the limb's muscle volume, 200-250
    pectoralisMajor     290    320   chosen (clavicular + sternocostal heads, ~300)
    trapezius           161    176   chosen (upper and middle fibres, one side, ~190)

The sheets are smooth (kernels.muscles.TriangleMeshShape with vertex radii): the union of one
curved shell per triangle, so the true volume is the paper's 2 A r plus the rim round the sheet's
boundary (10-15 % here).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..kernels.fields import field_function
from ..muscle_spec import KIND_POINT, KIND_SEGMENT, MuscleSpec
from .skeleton import _J, JOINT_PATHS, _arm, ARM_LATERAL

FIELD_FUNCTION = "wyvill"
THRESHOLD = 0.5


#: The sample's field function (the kernels' Wyvill C(s) = 1 - 4/9 s^6 + 17/9 s^4 - 22/9 s^2 on [0, 1]).
WYVILL = field_function(FIELD_FUNCTION)


def _frame_from(axis, hint):
    """Rows (a, b, c): a = unit axis, b = hint made perpendicular, c = a x b."""
    a = np.asarray(axis, dtype=np.float64)
    a = a / np.linalg.norm(a)
    b = np.asarray(hint, dtype=np.float64) - np.dot(hint, a) * a
    b = b / np.linalg.norm(b)
    return np.stack([a, b, np.cross(a, b)])


@dataclass
class SampleMuscle:
    """One muscle of the sample: its MuscleSpec (bind space, cm; path and skeleton are set when the
    stage is authored) and what the sample knows about it beyond what is stored.

    origin_role, insertion_role: the roles of its attachment joints (the template's fit maps them
    to another skeleton's joints); approx_volume: the paper's volume formula, cm^3; note: where its
    size comes from; t: control-point fractions from origin (0) to insertion (1), None for an
    ellipsoid.
    """

    name: str
    spec: MuscleSpec
    origin_role: str
    insertion_role: str
    approx_volume: float
    note: str
    t: np.ndarray | None = None


def sample_muscle(name, kind, origin_role, origin_point, insertion_role, insertion_point, *, approx_volume, note,
                  t=None, **fields) -> SampleMuscle:
    """A SampleMuscle attached to the sample's joints of those roles; fields: those of its kind."""
    spec = MuscleSpec(
        kind=kind, skeleton="", origin_joint=JOINT_PATHS[_J[origin_role]], origin_point=origin_point,
        insertion_joint=JOINT_PATHS[_J[insertion_role]], insertion_point=insertion_point,
        field_function=FIELD_FUNCTION, threshold=THRESHOLD, **fields,
    )
    return SampleMuscle(name, spec, origin_role, insertion_role, float(approx_volume), note,
                        None if t is None else np.asarray(t, dtype=np.float64))


def _point_muscle(name, origin_role, origin, insertion_role, insertion, center_fraction, axes, b_hint, note):
    origin = np.asarray(origin, dtype=np.float64)
    insertion = np.asarray(insertion, dtype=np.float64)
    frame = _frame_from(insertion - origin, b_hint)
    a, b, c = axes
    return sample_muscle(name, KIND_POINT, origin_role, origin, insertion_role, insertion,
                         center_fraction=float(center_fraction), axes=np.array(axes, dtype=np.float64),
                         b_direction=frame[1], approx_volume=4.0 / 3.0 * np.pi * a * b * c, note=note)


def _chain_muscle(name, origin_role, insertion_role, points, radii, note):
    points = np.asarray(points, dtype=np.float64)
    radii = np.asarray(radii, dtype=np.float64)
    lengths = np.linalg.norm(np.diff(points, axis=0), axis=1)
    cum = np.r_[0.0, np.cumsum(lengths)]
    return sample_muscle(name, KIND_SEGMENT, origin_role, points[0].copy(), insertion_role, points[-1].copy(),
                         points=points, radii=radii, t=cum / cum[-1],
                         approx_volume=np.pi * (radii**2 * lengths).sum(), note=note)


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


#: Suggested skin-to-muscle binding threshold alpha (< T = 0.5): a skin vertex binds to the muscle
#: of strongest field where that field exceeds ALPHA. A Wyvill field ends at twice a primitive's
#: iso size (a smooth sheet's at twice its interpolated radius), so with a few mm of fat over the
#: muscles the skin sees small values. Of the skin vertices within 1.5 cm of each muscle's
#: iso-surface, these have f > ALPHA (ALPHA = 0.05 | 0.10): biceps 99 | 84 %, triceps 100 | 100 %,
#: brachialis 63 | 50 %, brachioradialis 12 | 4 %, deltoid 34 | 27 %, pectoralis major 38 | 23 %,
#: trapezius 28 | 17 %. No skin vertex lies inside a muscle (f < 0.41 everywhere). arm:blendBand
#: must be <= ALPHA.
ALPHA = 0.05
#: Suggested arm:blendBand for ALPHA (the band below alpha over which local deformation fades out).
BLEND_BAND = 0.04


def _build_muscles():
    from .sheets import _deltoid, _pectoralis, _trapezius  # the sheets are laid under the skin

    return [_BICEPS, _TRICEPS, _BRACHIALIS, _BRACHIORADIALIS, _deltoid(), _pectoralis(), _trapezius()]


def muscle(name: str) -> SampleMuscle:
    """The ``MUSCLES`` entry called ``name`` (KeyError if there is none)."""
    for m in __getattr__("MUSCLES"):
        if m.name == name:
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
