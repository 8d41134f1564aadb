"""One description of a muscle: MuscleSpec (what an Arm*Muscle prim stores) and its kernel shape.

The three kinds are the paper's primitives: "point" (S^P, an ellipsoid), "segment" (S^L, a
chain of segments) and "triangle" (S^T, a sheet of triangles). Authoring writes and reads a
MuscleSpec (usdarm.authoring), binding turns it into the shape the kernels evaluate
(``shape_of``), fitting wraps one per transferred muscle (usdarm.fit.muscles.FittedMuscle), and
the built-in sample authors its muscles as specs. Pure numpy: no ``pxr`` here.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .kernels import muscles as kmuscles

KIND_POINT = "point"
KIND_SEGMENT = "segment"
KIND_TRIANGLE = "triangle"
KINDS = (KIND_POINT, KIND_SEGMENT, KIND_TRIANGLE)
#: An ellipsoid's b axis where none is given: +X, as the schema's arm:bDirection fallback.
DEFAULT_B_DIRECTION = (1.0, 0.0, 0.0)
#: The belly's shortening at full activation, as the schema's arm:maxShortening fallback (its
#: doc gives the source: Gordon, Huxley and Julian 1966).
DEFAULT_MAX_SHORTENING = 0.3


def _array(value, dtype, shape=None):
    if value is None:
        return None
    out = np.asarray(value, dtype=dtype)
    return out if shape is None else out.reshape(shape)


@dataclass
class MuscleSpec:
    """A muscle as stored, in bind space and stage units (arrays are float64, indices int64).

    kind: "point", "segment" or "triangle"; path: the prim's path ("" before it is authored).
    Only the fields of that kind are used: point -> axes (3,) iso-surface semi-axes (a along origin -> insertion), b_direction (3,),
    center_fraction; segment -> points (n+1, 3), radii (n,); triangle -> points (m, 3),
    triangles (k, 3), radii (k,) or vertex_radii (m,) (arm:vertexRadii: a smooth sheet, whose
    radii are not used). max_shortening: the belly's shortening at full activation
    (arm:maxShortening, a fraction in [0, 1)); the activation itself is animated, read from the
    stage at each time (usdarm.rig.Rig.muscle_activations). Values are converted to those dtypes (and chains and sheets to
    those shapes) on construction; muscle_findings (usdarm.authoring) says what is wrong with them.
    """

    kind: str
    skeleton: str
    origin_joint: str
    origin_point: np.ndarray
    insertion_joint: str
    insertion_point: np.ndarray
    path: str = ""
    field_function: str = "wyvill"
    threshold: float = 0.5
    interpolation: str = "rigidBlend"
    volume_mode: str = "trueVolume"
    axes: np.ndarray | None = None
    b_direction: np.ndarray | None = None
    center_fraction: float = 0.5
    points: np.ndarray | None = None
    radii: np.ndarray | None = None
    triangles: np.ndarray | None = None
    max_shortening: float = DEFAULT_MAX_SHORTENING
    vertex_radii: np.ndarray | None = None

    def __post_init__(self):
        self.path, self.skeleton = str(self.path), str(self.skeleton)
        self.origin_joint, self.insertion_joint = str(self.origin_joint), str(self.insertion_joint)
        self.origin_point = _array(self.origin_point, np.float64)
        self.insertion_point = _array(self.insertion_point, np.float64)
        self.axes = _array(self.axes, np.float64)
        if self.kind == KIND_POINT and self.b_direction is None:
            self.b_direction = DEFAULT_B_DIRECTION
        self.b_direction = _array(self.b_direction, np.float64)
        self.center_fraction = float(self.center_fraction)
        self.max_shortening = float(self.max_shortening)
        self.points = _array(self.points, np.float64, (-1, 3))
        self.radii = _array(self.radii, np.float64, (-1,))
        self.triangles = _array(self.triangles, np.int64, (-1, 3))
        self.vertex_radii = _array(self.vertex_radii, np.float64, (-1,))
        if self.vertex_radii is not None and self.vertex_radii.size == 0:
            self.vertex_radii = None  # unauthored: the paper's sheet

    @property
    def name(self) -> str:
        """The prim's name: the last element of ``path``."""
        return self.path.rsplit("/", 1)[-1]


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


def shape_of(spec: MuscleSpec) -> kmuscles.MuscleShape:
    """The kernel shape of a muscle spec, in the spec's (bind) space.

    An ellipsoid's frame: a along origin -> insertion, b = b_direction made perpendicular to a,
    c = a x b; its centre at center_fraction of the way from origin to insertion.
    """
    common = dict(field_function=spec.field_function, threshold=spec.threshold)
    if spec.kind == KIND_POINT:
        a_dir = _unit(spec.insertion_point - spec.origin_point)
        b_dir = spec.b_direction - (spec.b_direction @ a_dir) * a_dir
        b_dir = _unit(b_dir)
        c_dir = np.cross(a_dir, b_dir)
        center = spec.origin_point + spec.center_fraction * (spec.insertion_point - spec.origin_point)
        return kmuscles.EllipsoidShape(center=center, frame=np.stack([a_dir, b_dir, c_dir]), axes=spec.axes, **common)
    if spec.kind == KIND_SEGMENT:
        return kmuscles.ChainShape(points=spec.points, radii=spec.radii, **common)
    if spec.vertex_radii is not None:
        return kmuscles.TriangleMeshShape(
            points=spec.points, triangles=spec.triangles, vertex_radii=spec.vertex_radii, **common
        )
    return kmuscles.TriangleMeshShape(points=spec.points, triangles=spec.triangles, radii=spec.radii, **common)


def control_fractions(spec: MuscleSpec, shape: kmuscles.MuscleShape) -> np.ndarray | None:
    """Fraction t of each control point from origin (0) to insertion (1); None for an ellipsoid."""
    if spec.kind == KIND_SEGMENT:
        return kmuscles.chain_fractions(shape.points)
    if spec.kind == KIND_TRIANGLE:
        return kmuscles.mesh_fractions(shape.points, spec.origin_point, spec.insertion_point)
    return None
