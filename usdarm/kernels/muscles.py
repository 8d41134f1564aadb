"""Muscle shapes and their deformation (Min et al. 2000 §4.1-4.2; docs/DESIGN.md §3).

Shapes are plain dataclasses of float64 arrays in stage units (CONTRACTS.md):

    EllipsoidShape(center (3,), frame (3, 3) rows = unit a-, b-, c-directions, axes (3,))   S^P
    ChainShape(points (n+1, 3), radii (n,))                                                 S^L
    TriangleMeshShape(points (m, 3), triangles (k, 3) int64, radii (k,) [, vertex_radii (m,)])  S^T

each with the field function token and threshold T, ``field``, ``field_and_gradient`` and
``scaled``. Sizes (axes, radii) are ISO-SURFACE sizes: an isolated primitive's surface f = T lies
at exactly that distance; the support radius is R = r / s_T (``support``).

Deformation. Control points carry a fraction t in [0, 1] from origin to insertion
(``chain_fractions``, ``mesh_fractions``) and follow the two attachment joints
(``follow_attachments``); then the paper's volume rule gives the new sizes (``deform_ellipsoid``,
``deform_chain``, ``deform_mesh``; ``deform_muscle`` does all of it from the two skinning
transforms). The paper's rules keep only the paper's approximate volumes;
volume_hold.hold_volume corrects the true one. ``moved_shape`` carries a shape by a rigid transform.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Union

import numpy as np

from .fields import DEFAULT_FIELD_FUNCTION, DEFAULT_THRESHOLD, field_function, level_distance
from .primitives import ellipsoid_field, field_of_packed, pack_shells, segments_field, triangles_field
from .rotations import (
    any_perpendicular,
    minimal_rotation,
    nearest_rotation,
    normalized,
    rotate_minimal,
)
from .tolerances import COLLAPSE_FLOOR_REL

__all__ = [
    "ATTACHMENT_MODES",
    "ChainShape",
    "EllipsoidShape",
    "MuscleShape",
    "TriangleMeshShape",
    "chain_fractions",
    "deform_chain",
    "deform_ellipsoid",
    "deform_mesh",
    "deform_muscle",
    "follow_attachments",
    "mesh_fractions",
    "moved_shape",
    "segment_directions",
    "with_sizes_of",
]


def _f64(a) -> np.ndarray:
    return np.array(a, dtype=np.float64, copy=True)


def _check_sizes(sizes: np.ndarray, what: str) -> None:
    """Sizes divide field distances and fix the support: they must be positive and finite."""
    if not np.all(np.isfinite(sizes) & (sizes > 0.0)):
        raise ValueError(f"{what} must be positive and finite, got {sizes}")


@dataclass(eq=False)
class _SoftObject:
    """What every shape has: its field function token and threshold T (keyword-only, after each
    shape's own arrays), the level s_T and the kept values of its arrays."""

    field_function: str = field(default=DEFAULT_FIELD_FUNCTION, kw_only=True)
    threshold: float = field(default=DEFAULT_THRESHOLD, kw_only=True)

    def __post_init__(self):
        field_function(self.field_function)  # validate the token early

    @property
    def level(self) -> float:
        """s_T: normalized distance of the iso-surface, C(s_T) = T."""
        return level_distance(self.field_function, self.threshold)

    def field(self, x: np.ndarray) -> np.ndarray:
        """Summed field f(x) (n,) at points x (n, 3)."""
        return self._evaluate(np.asarray(x, dtype=np.float64).reshape(-1, 3), gradient=False)

    def field_and_gradient(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(f (n,), grad f (n, 3)) at points x (n, 3); grad in 1 / stage unit."""
        return self._evaluate(np.asarray(x, dtype=np.float64).reshape(-1, 3), gradient=True)

    def kept(self, name: str, compute, depends: tuple[str, ...]):
        """compute() (an array, or a tuple of arrays and numbers), kept on the shape with the
        values of the fields ``depends`` it came from and returned again while those fields
        hold the same numbers (a field assigned or changed in place: computed anew). Kept
        arrays are read-only, so no caller changes what the next one gets. The per-frame
        kernels ask the rest shape for the same frames every frame."""
        store = self.__dict__.setdefault("_kept", {})
        entry = store.get(name)
        values = [getattr(self, field) for field in depends]
        if entry is not None and entry[0] == depends and all(
            (old is None and new is None)
            or (old is not None and new is not None and np.array_equal(old, new))
            for old, new in zip(entry[1], values)
        ):
            return entry[2]
        result = compute()
        for array in (result if isinstance(result, tuple) else (result,)):
            if isinstance(array, np.ndarray):
                array.flags.writeable = False
        store[name] = (depends, [None if v is None else np.array(v) for v in values], result)
        return result

    def _share_kept(self, copy):
        """``copy`` (a replace() of this shape) starting with this shape's kept values (each
        still checked against its fields when asked for)."""
        if "_kept" in self.__dict__:
            copy._kept = dict(self._kept)
        return copy

    def _reach(self, above: float, count: int) -> float:
        """Normalized distance s_* (in units of each primitive's support) beyond which the summed
        field of ``count`` primitives is <= ``above``: each term is then <= above / count.
        1 for above <= 0 (the support itself)."""
        if above <= 0.0:
            return 1.0
        share = above / max(count, 1)
        return level_distance(self.field_function, share) if share < 1.0 else 0.0


@dataclass(eq=False)
class EllipsoidShape(_SoftObject):
    """S^P: a point primitive whose isolated iso-surface is the ellipsoid (center, frame, axes).

    center : (3,) stage units.   frame : (3, 3), rows the unit a-, b-, c-directions (a along
    origin -> insertion), right-handed.   axes : (3,) semi-axes (a, b, c).
    """

    center: np.ndarray
    frame: np.ndarray
    axes: np.ndarray

    def __post_init__(self):
        self.center = _f64(self.center).reshape(3)
        self.frame = _f64(self.frame).reshape(3, 3)
        self.axes = _f64(self.axes).reshape(3)
        _check_sizes(self.axes, "ellipsoid axes")
        super().__post_init__()

    @property
    def support(self) -> np.ndarray:
        """(3,) semi-axes of the ellipsoid outside which the field is exactly 0."""
        return self.axes / self.level

    def _evaluate(self, x, gradient):
        return ellipsoid_field(
            x, self.center, self.frame, self.axes, field_function(self.field_function),
            self.level, gradient=gradient,
        )

    def scaled(self, s: float) -> "EllipsoidShape":
        """A copy with the b and c axes times s (a is driven by the muscle's length)."""
        return replace(self, axes=self.axes * np.array([1.0, s, s]))

    def bounds(self, above: float = 0.0) -> np.ndarray:
        """(2, 3) axis-aligned box holding the set f > above (0: the support, T: the solid)."""
        semi = self.support * self._reach(above, 1)
        half = np.sqrt(((self.frame * semi[:, None]) ** 2).sum(axis=0))
        return np.stack([self.center - half, self.center + half])


@dataclass(eq=False)
class ChainShape(_SoftObject):
    """S^L: linked segments [points_j, points_j+1] with iso-surface radii radii_j.

    points : (n+1, 3) from origin to insertion.   radii : (n,) stage units.
    theta_references : optional (n, 3) unit vectors perpendicular to each segment, the
        direction of angle 0 of the cylindrical skin coordinates (parameterize.py). None: the
        perpendicular parallel-transported along the points (``theta_frames``). deform_chain
        sets them so that the angle follows the joints' rotation (twist included).
    """

    points: np.ndarray
    radii: np.ndarray
    theta_references: np.ndarray | None = None

    def __post_init__(self):
        self.points = _f64(self.points).reshape(-1, 3)
        self.radii = _f64(self.radii).reshape(-1)
        if len(self.radii) != len(self.points) - 1:
            raise ValueError(
                f"a chain of {len(self.points)} points needs {len(self.points) - 1} radii, "
                f"got {len(self.radii)}"
            )
        _check_sizes(self.radii, "chain radii")
        if self.theta_references is not None:
            self.theta_references = _f64(self.theta_references).reshape(len(self.radii), 3)
        super().__post_init__()

    def theta_frames(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per-segment unit direction d, angle-0 direction e1 and e2 = d x e1, each (n, 3).

        e1 is theta_references made perpendicular to d, or, without them, the perpendicular of
        the first segment to the world axis least along it, carried from segment to segment by
        the minimal rotation between their directions (parallel transport: no twist).

        Kept on the shape while its points and references hold the same numbers (``kept``):
        read-only arrays.
        """
        return self.kept("theta_frames", self._theta_frames, ("points", "theta_references"))

    def _theta_frames(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        d, _ = segment_directions(self.points)
        if self.theta_references is not None:
            along = np.einsum("ij,ij->i", self.theta_references, d)[:, None]
            e1 = normalized(self.theta_references - along * d)
        else:
            e1 = np.empty_like(d)
            e1[0] = any_perpendicular(d[:1])[0]
            for j in range(1, len(d)):  # a loop over segments (a handful), not over points
                e1[j] = normalized(rotate_minimal(e1[j - 1], d[j - 1], d[j]))
        return d, e1, np.cross(d, e1)

    @property
    def support(self) -> np.ndarray:
        """(n,) support radii R_j = r_j / s_T."""
        return self.radii / self.level

    def _evaluate(self, x, gradient):
        return segments_field(
            x, self.points[:-1], self.points[1:], self.support,
            field_function(self.field_function), gradient=gradient,
        )

    def scaled(self, s: float) -> "ChainShape":
        """A copy with every radius times s (it keeps this one's theta frames)."""
        return self._share_kept(replace(self, radii=self.radii * s))

    def bounds(self, above: float = 0.0) -> np.ndarray:
        """(2, 3) axis-aligned box holding the set f > above (0: the support, T: the solid)."""
        reach = self.support * self._reach(above, len(self.radii))
        r = np.maximum(np.r_[reach, 0.0], np.r_[0.0, reach])[:, None]
        return np.stack([(self.points - r).min(axis=0), (self.points + r).max(axis=0)])


@dataclass(eq=False)
class TriangleMeshShape(_SoftObject):
    """S^T: triangles of a mesh, each with its iso-surface radius.

    points : (m, 3).   triangles : (k, 3) int64 indices into points.   radii : (k,) stage units.
    vertex_radii : optional (m,) iso-surface radii per vertex: a SMOOTH sheet, the union of one
        curved shell per triangle (primitives.pack_shells: the triangle lifted onto a patch
        through its corners that follows the vertex normals, thickened by the radius
        interpolated from its corners), so the surface has no ridge where triangles meet and
        its thickness tapers with the radii. ``radii`` are then each triangle's largest corner
        radius (set from vertex_radii; what is passed is ignored). None: the paper's sum over
        flat triangles of radii ``radii``.
    """

    points: np.ndarray
    triangles: np.ndarray
    radii: np.ndarray | None = None
    vertex_radii: np.ndarray | None = None

    def __post_init__(self):
        self.points = _f64(self.points).reshape(-1, 3)
        self.triangles = np.array(self.triangles, dtype=np.int64).reshape(-1, 3)
        if self.triangles.size and (
            self.triangles.min() < 0 or self.triangles.max() >= len(self.points)
        ):
            raise ValueError("triangle indices out of range of the points")
        if self.vertex_radii is not None:
            self.vertex_radii = _f64(self.vertex_radii).reshape(-1)
            if len(self.vertex_radii) != len(self.points):
                raise ValueError(
                    f"{len(self.points)} points need as many vertex radii, got {len(self.vertex_radii)}"
                )
            _check_sizes(self.vertex_radii, "vertex radii")
            self.radii = self.vertex_radii[self.triangles].max(axis=1)
        if self.radii is None:
            raise ValueError("a triangle mesh needs radii or vertex_radii")
        self.radii = _f64(self.radii).reshape(-1)
        if len(self.radii) != len(self.triangles):
            raise ValueError(
                f"{len(self.triangles)} triangles need as many radii, got {len(self.radii)}"
            )
        _check_sizes(self.radii, "triangle radii")
        super().__post_init__()

    @property
    def smooth(self) -> bool:
        """True for a smooth sheet (vertex radii: the union of curved shells)."""
        return self.vertex_radii is not None

    @property
    def support(self) -> np.ndarray:
        """(k,) support radii R_k = r_k / s_T."""
        return self.radii / self.level

    @property
    def corners(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Triangle corners a, b, c, each (k, 3)."""
        p = self.points[self.triangles]
        return p[:, 0], p[:, 1], p[:, 2]

    def shells(self):
        """The smooth sheet's packed shells (primitives.pack_shells), kept on the shape while
        its points, triangles and vertex radii hold the same numbers (read-only arrays)."""
        return self.kept(
            "shells",
            lambda: pack_shells(self.points, self.triangles, self.vertex_radii / self.level),
            ("points", "triangles", "vertex_radii", "field_function", "threshold"),
        )

    def _evaluate(self, x, gradient):
        if self.smooth:
            kind, *arrays = self.shells()
            return field_of_packed(
                (kind, *(np.array(a) for a in arrays)), x, field_function(self.field_function),
                gradient=gradient,
            )
        a, b, c = self.corners
        return triangles_field(
            x, a, b, c, self.support, field_function(self.field_function), gradient=gradient
        )

    def scaled(self, s: float) -> "TriangleMeshShape":
        """A copy with every radius times s (it keeps this one's kept values)."""
        if self.smooth:
            return self._share_kept(replace(self, vertex_radii=self.vertex_radii * s))
        return self._share_kept(replace(self, radii=self.radii * s))

    def bounds(self, above: float = 0.0) -> np.ndarray:
        """(2, 3) axis-aligned box holding the set f > above (0: the support, T: the solid)."""
        p = self.points[self.triangles]  # (k, 3, 3)
        if self.smooth:
            # the union: one shell's term alone decides, each lifted by its patch's height
            lift = self.shells()[1][:, 28]
            r = (self.support * self._reach(above, 1) + lift)[:, None]
        else:
            r = (self.support * self._reach(above, len(self.radii)))[:, None]
        return np.stack([(p.min(axis=1) - r).min(axis=0), (p.max(axis=1) + r).max(axis=0)])


MuscleShape = Union[EllipsoidShape, ChainShape, TriangleMeshShape]


def segment_directions(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit directions (n, 3) and lengths (n,) of the segments of chain points (n+1, 3).

    A zero-length segment borrows its nearest neighbour's direction (all zero: the x-axis).
    """
    d = np.diff(np.asarray(points, dtype=np.float64), axis=0)
    length = np.linalg.norm(d, axis=1)
    good = length > 0.0
    if not good.any():
        return np.tile([1.0, 0.0, 0.0], (len(d), 1)), length
    index = np.arange(len(d))
    valid = index[good]
    nearest = valid[np.argmin(np.abs(index[:, None] - valid[None, :]), axis=1)]
    return d[nearest] / length[nearest, None], length


# --------------------------------------------------------------------------------------------
# following the skeleton


ATTACHMENT_MODES = ("rigidBlend", "translate")


def follow_attachments(
    points: np.ndarray,
    t: np.ndarray,
    m_origin: np.ndarray,
    m_insertion: np.ndarray,
    mode: str = "rigidBlend",
    *,
    origin: np.ndarray | None = None,
    insertion: np.ndarray | None = None,
) -> np.ndarray:
    """Control points moved by the origin and insertion joints (docs/DESIGN.md §3).

    Parameters
    ----------
    points : (n, 3) rest (bind-space) control points.
    t : (n,) fractions in [0, 1], 0 at the origin, 1 at the insertion.
    m_origin, m_insertion : (4, 4) skinning transforms, row-vector convention ([p, 1] @ M).
    mode : "rigidBlend" p' = (1 - t) [p,1] M_o + t [p,1] M_i, or
           "translate"  p' = [p + t d, 1] M_o with d = i M_i M_o^-1 - i: the insertion's displacement
           in the origin joint's frame (= p + (1 - t) d_o + t d_i, d_o = o M_o - o, d_i = i M_i - i,
           while the origin only translates).
    origin, insertion : (3,) rest attachment points, used by "translate" only; by default the
        mean of the points of smallest / largest t.

    Returns
    -------
    (n, 3) moved points.
    """
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    t = np.asarray(t, dtype=np.float64).reshape(-1)[:, None]
    m_origin = np.asarray(m_origin, dtype=np.float64)
    m_insertion = np.asarray(m_insertion, dtype=np.float64)
    if mode == "rigidBlend":
        moved_o = points @ m_origin[:3, :3] + m_origin[3, :3]
        moved_i = points @ m_insertion[:3, :3] + m_insertion[3, :3]
        return (1.0 - t) * moved_o + t * moved_i
    if mode == "translate":
        if origin is None:
            origin = points[t[:, 0] == t.min()].mean(axis=0)
        if insertion is None:
            insertion = points[t[:, 0] == t.max()].mean(axis=0)
        origin = np.asarray(origin, dtype=np.float64)
        insertion = np.asarray(insertion, dtype=np.float64)
        # In the origin joint's frame, where the origin stays put: the insertion moves by
        # d = i R - i with R = M_i M_o^-1, a point at fraction t by t d; then everything is
        # carried by M_o. While the origin only translates (M_o = translation by d_o) this is
        # exactly p + (1 - t) d_o + t d_i; when it turns, the muscle turns with it, so a
        # rigid motion of the whole skeleton moves the muscle rigidly (a blend of the
        # displacements in skeleton space would slide it).
        relative = m_insertion @ np.linalg.inv(m_origin)
        d_rel = insertion @ relative[:3, :3] + relative[3, :3] - insertion
        local = points + t * d_rel
        return local @ m_origin[:3, :3] + m_origin[3, :3]
    raise ValueError(f"unknown attachment mode {mode!r}; expected one of {ATTACHMENT_MODES}")


def chain_fractions(points: np.ndarray) -> np.ndarray:
    """Arc-length fractions (n+1,) of chain points (n+1, 3): 0 at the first, 1 at the last.

    A chain of zero length gets evenly spaced fractions.
    """
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    arc = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))]
    if arc[-1] <= 0.0:
        return np.linspace(0.0, 1.0, len(points))
    return arc / arc[-1]


def mesh_fractions(points: np.ndarray, origin: np.ndarray, insertion: np.ndarray) -> np.ndarray:
    """Fractions (m,) of points (m, 3) projected onto origin -> insertion, clamped to [0, 1].

    origin, insertion : (3,). Coincident attachments give 0 everywhere.
    """
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    o = np.asarray(origin, dtype=np.float64)
    axis = np.asarray(insertion, dtype=np.float64) - o
    length2 = float(axis @ axis)
    if length2 <= 0.0:
        return np.zeros(len(points))
    return np.clip((points - o) @ axis / length2, 0.0, 1.0)


# --------------------------------------------------------------------------------------------
# the paper's volume rules


def deform_ellipsoid(
    rest: EllipsoidShape,
    rest_origin: np.ndarray,
    rest_insertion: np.ndarray,
    origin_now: np.ndarray,
    insertion_now: np.ndarray,
    rot_origin: np.ndarray,
) -> EllipsoidShape:
    """S^P after its attachments moved, with the paper's volume rule.

    a' = a + (|i' - o'| - |i - o|) / 2 (tendons inextensible; the paper's a' = a |i' - o'| / |i - o| when
    the belly spans the muscle); k = c / b kept; b' = b sqrt(a / a'); c' = k b' (so a b c is kept).
    The a-direction becomes (i' - o') / |i' - o'|. The b-direction follows the origin joint's
    rotation and is then carried to the new a-direction by the minimal rotation (the frame stays
    orthonormal and right-handed). The centre keeps its rest fraction along origin -> insertion,
    and any rest offset off that axis, in the (b, c) directions.

    Parameters
    ----------
    rest : the rest shape (rest.frame[0] along rest_insertion - rest_origin).
    rest_origin, rest_insertion, origin_now, insertion_now : (3,) stage units.
    rot_origin : (3, 3) the origin joint's rotation in row-vector convention (v' = v @ rot), e.g.
        the upper-left block of its skinning transform; scale and shear are removed.
    """
    o, i = np.asarray(rest_origin, float), np.asarray(rest_insertion, float)
    o2, i2 = np.asarray(origin_now, float), np.asarray(insertion_now, float)
    axis, axis2 = i - o, i2 - o2
    length, length2 = np.linalg.norm(axis), np.linalg.norm(axis2)
    frame = rest.frame @ nearest_rotation(np.asarray(rot_origin, float))
    if length2 > 0.0:
        frame = frame @ minimal_rotation(frame[0], axis2 / length2)
    a, b, c = rest.axes
    # The belly takes the whole change of length; the tendons between the belly's
    # tips and the attachments do not stretch: a' = a + (|i'-o'| - |i-o|) / 2. When
    # the belly spans origin to insertion (2a = |i - o|) this is the paper's rule
    # a' = a |i'-o'| / |i-o|; for a belly shorter than its muscle (the biceps) it
    # thickens more, as a real belly does.
    a2 = max(a + 0.5 * (length2 - length), COLLAPSE_FLOOR_REL * a) if length > 0.0 else a
    ratio = a2 / a
    b2 = b / np.sqrt(ratio)
    axes = np.array([a2, b2, b2 * (c / b)])
    # centre: axial fraction along o -> i, plus the rest off-axis offset in the (b, c) frame
    rel = rest.center - o
    fraction = float(rel @ axis) / (length * length) if length > 0.0 else 0.0
    off_bc = (rel - fraction * axis) @ rest.frame[1:].T
    center = o2 + fraction * axis2 + off_bc @ frame[1:]
    return replace(rest, center=center, frame=frame, axes=axes)


def deform_chain(
    rest: ChainShape, points_now: np.ndarray, rotations: np.ndarray | None = None
) -> ChainShape:
    """S^L with moved points (n+1, 3) and the paper's rule r_j' = r_j sqrt(|l_j| / |l_j'|).

    A collapsing segment's length is floored at COLLAPSE_FLOOR_REL of its rest length.
    The theta references (angle 0 of the skin coordinates) are the rest ones turned by
    ``rotations`` (n, 3, 3), row-vector convention, per segment (e.g. the joints' rotations
    blended at the segment's fraction), then carried onto the new segment direction by the
    minimal rotation; without rotations, by the minimal rotation alone (docs/DESIGN.md §4).
    """
    points_now = np.asarray(points_now, dtype=np.float64).reshape(rest.points.shape)
    d_rest, e1_rest, _ = rest.theta_frames()
    d_now, length2 = segment_directions(points_now)
    if rotations is not None:
        rotations = np.asarray(rotations, dtype=np.float64).reshape(len(d_rest), 3, 3)
        d_rest = np.einsum("ni,nij->nj", d_rest, rotations)
        e1_rest = np.einsum("ni,nij->nj", e1_rest, rotations)
    references = normalized(rotate_minimal(e1_rest, d_rest, d_now))
    ratio = _floored_ratio(np.linalg.norm(np.diff(rest.points, axis=0), axis=1), length2)
    return replace(
        rest, points=points_now, radii=rest.radii * np.sqrt(ratio), theta_references=references
    )


def deform_mesh(rest: TriangleMeshShape, points_now: np.ndarray) -> TriangleMeshShape:
    """S^T with moved points (m, 3) and the paper's rule r_k' = r_k S_k / S_k' (areas S).

    A collapsing triangle's area is floored at COLLAPSE_FLOOR_REL of its rest area. A smooth
    sheet's vertex radius takes the ratio of the summed rest area of the triangles around the
    vertex to their summed floored area now (so its radii stay one smooth field).
    """
    points_now = np.asarray(points_now, dtype=np.float64).reshape(rest.points.shape)
    rest_areas = _triangle_areas(rest.points, rest.triangles)
    areas = _triangle_areas(points_now, rest.triangles)
    if rest.smooth:
        floored = np.maximum(areas, COLLAPSE_FLOOR_REL * rest_areas)
        around_rest = np.zeros(len(rest.points))
        around_now = np.zeros(len(rest.points))
        for c in range(3):
            np.add.at(around_rest, rest.triangles[:, c], rest_areas)
            np.add.at(around_now, rest.triangles[:, c], floored)
        ratio = np.divide(around_rest, around_now, out=np.ones_like(around_rest), where=around_now > 0.0)
        return replace(rest, points=points_now, vertex_radii=rest.vertex_radii * ratio)
    ratio = _floored_ratio(rest_areas, areas)
    return replace(rest, points=points_now, radii=rest.radii * ratio)


def _triangle_areas(points, triangles):
    p = points[triangles]
    return 0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1)


def _floored_ratio(rest, now):
    """rest / now with now floored at COLLAPSE_FLOOR_REL * rest; 1 where rest is 0."""
    floor = np.maximum(now, COLLAPSE_FLOOR_REL * rest)
    return np.divide(rest, floor, out=np.ones_like(rest), where=rest > 0.0)


def deform_muscle(
    rest: MuscleShape,
    rest_origin: np.ndarray,
    rest_insertion: np.ndarray,
    m_origin: np.ndarray,
    m_insertion: np.ndarray,
    *,
    mode: str = "rigidBlend",
    fractions: np.ndarray | None = None,
) -> MuscleShape:
    """Any muscle shape following its two attachment joints, with the paper's volume rule.

    Parameters
    ----------
    rest : EllipsoidShape, ChainShape or TriangleMeshShape in bind space.
    rest_origin, rest_insertion : (3,) attachment points in bind space.
    m_origin, m_insertion : (4, 4) skinning transforms of the origin / insertion joints
        (row-vector convention).
    mode : follow_attachments mode for the control points (chains, meshes).
    fractions : control-point fractions; by default chain_fractions(points) for a chain and
        mesh_fractions(points, origin, insertion) for a mesh. Unused for an ellipsoid.

    Returns
    -------
    The deformed shape, of the same kind. An ellipsoid uses o' = o M_o, i' = i M_i and the
    rotation block of M_o (deform_ellipsoid).
    """
    m_origin = np.asarray(m_origin, dtype=np.float64)
    m_insertion = np.asarray(m_insertion, dtype=np.float64)
    o = np.asarray(rest_origin, dtype=np.float64)
    i = np.asarray(rest_insertion, dtype=np.float64)
    if isinstance(rest, EllipsoidShape):
        return deform_ellipsoid(
            rest, o, i, o @ m_origin[:3, :3] + m_origin[3, :3],
            i @ m_insertion[:3, :3] + m_insertion[3, :3], m_origin[:3, :3],
        )
    if isinstance(rest, ChainShape):
        t = chain_fractions(rest.points) if fractions is None else np.asarray(fractions, float)
        moved = follow_attachments(
            rest.points, t, m_origin, m_insertion, mode, origin=o, insertion=i
        )
        # translate: the segments' angle references turn with the origin joint
        rotations = np.repeat(nearest_rotation(m_origin[:3, :3])[None], len(rest.radii), axis=0)
        if mode == "rigidBlend":
            # each segment turns with the joints' rotations blended at its middle fraction
            mid = 0.5 * (t[:-1] + t[1:])[:, None, None]
            blend = (1.0 - mid) * m_origin[:3, :3] + mid * m_insertion[:3, :3]
            rotations = nearest_rotation(blend)
        return deform_chain(rest, moved, rotations)
    if isinstance(rest, TriangleMeshShape):
        t = mesh_fractions(rest.points, o, i) if fractions is None else fractions
        moved = follow_attachments(
            rest.points, t, m_origin, m_insertion, mode, origin=o, insertion=i
        )
        return deform_mesh(rest, moved)
    raise TypeError(f"not a muscle shape: {type(rest).__name__}")


def moved_shape(shape: MuscleShape, matrix: np.ndarray) -> MuscleShape:
    """A copy of ``shape`` carried by the rigid (4, 4) transform ``matrix`` (row vectors):
    points, centre, frames and theta references move, sizes stay."""
    rotation, offset = matrix[:3, :3], matrix[3, :3]
    if isinstance(shape, EllipsoidShape):
        return replace(shape, center=shape.center @ rotation + offset, frame=shape.frame @ rotation)
    if isinstance(shape, ChainShape):
        references = shape.theta_references
        return replace(
            shape, points=shape.points @ rotation + offset,
            theta_references=None if references is None else references @ rotation,
        )
    return replace(shape, points=shape.points @ rotation + offset)



def with_sizes_of(shape: MuscleShape, sizes_from: MuscleShape) -> MuscleShape:
    """``shape`` (placed, bent, stretched) with the sizes of ``sizes_from`` (usually the rest shape).

    The skin's "bulge" deformation rebuilds a vertex on the deformed muscle and on
    this copy of it: the difference is the muscle's change of shape (thickening,
    thinning) without its motion, which the joints already give the skin.
    Sizes are cross-section sizes: the ellipsoid's b and c (its a follows the
    muscle's length, which is motion along the bone, not a bulge); the radii of
    a chain or a sheet.
    """
    if isinstance(shape, EllipsoidShape):
        axes = np.array(shape.axes, dtype=np.float64)
        axes[1:] = np.asarray(sizes_from.axes, dtype=np.float64)[1:]
        return replace(shape, axes=axes)
    if isinstance(shape, TriangleMeshShape) and shape.smooth:
        return replace(shape, vertex_radii=np.array(sizes_from.vertex_radii, dtype=np.float64))
    return replace(shape, radii=np.array(sizes_from.radii, dtype=np.float64))
