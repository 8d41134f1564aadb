"""Define and read what is stored: muscles, skeleton settings, skin settings.

This is the authoring layer of usdarm (the role UsdSkel's schema classes play):
snake_case Python over the camelCase properties of schemas/schema.usda. It
validates before it writes, and a bad value raises ``UsdArmError`` (a
ValueError) naming the prim and the attribute.

Reading goes the other way: ``read_muscle`` returns a MuscleSpec
(usdarm.muscle_spec) of numpy arrays that the rig and the checks use; ``muscle_findings`` lists every
problem of a spec so that ``usdarm check`` can report all of them and the
bake can refuse the first.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Mapping, Sequence

import numpy as np
from pxr import Gf, Sdf, Usd, UsdSkel, Vt

from . import _plugin, tokens
from .errors import ERROR, Finding, UsdArmError, number, numbers
from .kernels.tolerances import SLIDE_BAND
from .muscle_spec import DEFAULT_MAX_SHORTENING, KIND_POINT, KIND_SEGMENT, KIND_TRIANGLE, MuscleSpec

_plugin.register()  # the schema is known to every stage this module reads or writes

KIND_OF_TYPE = {
    tokens.POINT_MUSCLE: KIND_POINT,
    tokens.SEGMENT_MUSCLE: KIND_SEGMENT,
    tokens.TRIANGLE_MUSCLE: KIND_TRIANGLE,
}
TYPE_OF_KIND = {kind: type_name for type_name, kind in KIND_OF_TYPE.items()}

# Below this a length, area or direction counts as zero (relative to the
# muscle's own size, so the test holds in any stage unit).
DEGENERATE_RELATIVE = 1e-6
# Below this sine of the angle between arm:bDirection and origin -> insertion (0.06 degrees) the
# ellipsoid's b axis is undefined.
PARALLEL_SINE = 1e-3


@dataclass
class SkeletonSettings:
    """ArmSkeletonAPI: role -> joint path token ("" where unmapped), delta per joint."""

    roles: dict[str, str] = field(default_factory=dict)
    binding_offsets: np.ndarray = field(default_factory=lambda: np.zeros(0))


@dataclass
class SkinSettings:
    """ArmSkinAPI of a skin mesh."""

    muscles: list[str] = field(default_factory=list)
    alpha: float = 0.15
    blend_band: float = 0.1
    projection_target: str = "restValue"
    weight_smoothing: int = 12
    local_deformation: str = "bulge"
    relax_iterations: int = 0
    slide_iterations: int = 0
    slide_fold_limit: float = 180.0
    slide_fold_region: str = "skin"
    slide_fold_release: float = 0.0
    elbow_contact: str = "none"
    elbow_contact_fold_limit: float = 180.0
    muscle_containment: str = "none"
    limb_hold: str = "upperArm"
    tissue_stiffness_length: float = 1.0
    muscle_reach: float = 0.0


# --------------------------------------------------------------------------- validation


def _finite(values) -> bool:
    return bool(np.all(np.isfinite(np.asarray(values, dtype=np.float64))))


def muscle_findings(spec: MuscleSpec, joints: Sequence[str] | None = None) -> list[Finding]:
    """Every problem of a muscle spec; ``joints`` (the skeleton's joint tokens) checks attachments."""
    found: list[Finding] = []

    def bad(attribute: str, message: str) -> None:
        found.append(Finding(ERROR, spec.path, attribute, message))

    if spec.kind not in TYPE_OF_KIND:
        bad("", f"unknown muscle kind {spec.kind!r}")
        return found
    if not spec.skeleton:
        bad(tokens.SKELETON, "has no target; it must target the Skeleton the muscle attaches to")
    for attribute, joint in ((tokens.ORIGIN_JOINT, spec.origin_joint), (tokens.INSERTION_JOINT, spec.insertion_joint)):
        if not joint:
            bad(attribute, "is empty; it must name a joint of the skeleton")
        elif joints is not None and joint not in joints:
            bad(attribute, f"names {joint!r}, which is not a joint of {spec.skeleton or 'the skeleton'}")
    origin = np.asarray(spec.origin_point, dtype=np.float64)
    insertion = np.asarray(spec.insertion_point, dtype=np.float64)
    ends_ok = True
    for attribute, value in ((tokens.ORIGIN_POINT, origin), (tokens.INSERTION_POINT, insertion)):
        if value.shape != (3,) or not _finite(value):
            bad(attribute, f"must be 3 finite numbers, got {numbers(value)}")
            ends_ok = False
    scale = 1.0
    if ends_ok:
        length = float(np.linalg.norm(insertion - origin))
        scale = max(length, float(np.abs(origin).max(initial=0.0)), float(np.abs(insertion).max(initial=0.0)), 1e-30)
        if length <= DEGENERATE_RELATIVE * scale:
            bad(tokens.INSERTION_POINT, "equals arm:originPoint; a muscle needs distinct origin and insertion")
    if spec.field_function not in tokens.FIELD_FUNCTIONS:
        bad(tokens.FIELD_FUNCTION, f"is {spec.field_function!r}; allowed: {', '.join(tokens.FIELD_FUNCTIONS)}")
    if not (math.isfinite(spec.threshold) and 0.0 < spec.threshold < 1.0):
        bad(tokens.THRESHOLD, f"is {number(spec.threshold)}; it must lie in (0, 1)")
    if spec.interpolation not in tokens.INTERPOLATIONS:
        bad(tokens.INTERPOLATION, f"is {spec.interpolation!r}; allowed: {', '.join(tokens.INTERPOLATIONS)}")
    if spec.volume_mode not in tokens.VOLUME_MODES:
        bad(tokens.VOLUME_MODE, f"is {spec.volume_mode!r}; allowed: {', '.join(tokens.VOLUME_MODES)}")
    if not (math.isfinite(spec.max_shortening) and 0.0 <= spec.max_shortening < 1.0):
        bad(tokens.MAX_SHORTENING, f"is {spec.max_shortening}; it must lie in [0, 1)")

    if spec.kind == KIND_POINT:
        axes = np.asarray(spec.axes if spec.axes is not None else [], dtype=np.float64)
        if axes.shape != (3,) or not _finite(axes) or np.any(axes <= 0):
            bad(tokens.AXES, f"must be 3 finite semi-axes > 0, got {numbers(axes)}")
        b_dir = np.asarray(spec.b_direction if spec.b_direction is not None else [], dtype=np.float64)
        if b_dir.shape != (3,) or not _finite(b_dir) or np.linalg.norm(b_dir) == 0:
            bad(tokens.B_DIRECTION, f"must be a finite non-zero vector, got {numbers(b_dir)}")
        elif ends_ok and np.linalg.norm(insertion - origin) > 0:
            a_dir = (insertion - origin) / np.linalg.norm(insertion - origin)
            if np.linalg.norm(np.cross(a_dir, b_dir / np.linalg.norm(b_dir))) < PARALLEL_SINE:
                bad(tokens.B_DIRECTION, "is parallel to origin->insertion; it must point across the muscle")
        if not (math.isfinite(spec.center_fraction) and 0.0 <= spec.center_fraction <= 1.0):
            bad(tokens.CENTER_FRACTION, f"is {number(spec.center_fraction)}; it must lie in [0, 1]")
        return found

    points = np.asarray(spec.points if spec.points is not None else np.zeros((0, 3)), dtype=np.float64)
    radii = np.asarray(spec.radii if spec.radii is not None else [], dtype=np.float64)
    points_ok = points.ndim == 2 and points.shape[1] == 3 and _finite(points)
    if not points_ok:
        bad(tokens.POINTS, "must be finite 3-D points")
    if radii.size and (not _finite(radii) or np.any(radii <= 0)):
        bad(tokens.RADII, f"must be finite and > 0; smallest is {number(np.nanmin(radii)) if _finite(radii) else 'not finite'}")

    if spec.kind == KIND_SEGMENT:
        if points_ok and len(points) < 2:
            bad(tokens.POINTS, f"has {len(points)} points; a chain needs at least 2")
        elif points_ok:
            lengths = np.linalg.norm(np.diff(points, axis=0), axis=1)
            size = max(float(np.abs(points).max()), scale)
            for j in np.flatnonzero(lengths <= DEGENERATE_RELATIVE * size):
                bad(tokens.POINTS, f"segment {j} has zero length (points {j} and {j + 1} coincide)")
            if radii.size != len(points) - 1:
                bad(tokens.RADII, f"has {radii.size} values for {len(points) - 1} segments")
        return found

    # triangle mesh
    tris = np.asarray(spec.triangles if spec.triangles is not None else np.zeros((0, 3)), dtype=np.int64)
    if tris.ndim != 2 or tris.shape[1] != 3 or len(tris) == 0:
        bad(tokens.TRIANGLE_INDICES, "must hold a positive multiple of 3 indices")
        return found
    if points_ok and (tris.min() < 0 or tris.max() >= len(points)):
        bad(tokens.TRIANGLE_INDICES, f"holds indices outside [0, {len(points)})")
        return found
    vertex_radii = spec.vertex_radii
    if vertex_radii is not None:
        vertex_radii = np.asarray(vertex_radii, dtype=np.float64).reshape(-1)
        if points_ok and vertex_radii.size != len(points):
            bad(tokens.VERTEX_RADII, f"has {vertex_radii.size} values for {len(points)} points")
        if not _finite(vertex_radii) or np.any(vertex_radii <= 0):
            smallest = number(np.nanmin(vertex_radii)) if _finite(vertex_radii) else "not finite"
            bad(tokens.VERTEX_RADII, f"must be finite and > 0; smallest is {smallest}")
        if radii.size and radii.size != len(tris):  # unused beside vertex radii, but readable
            bad(tokens.RADII, f"has {radii.size} values for {len(tris)} triangles")
    elif radii.size != len(tris):
        bad(tokens.RADII, f"has {radii.size} values for {len(tris)} triangles")
    if points_ok:
        corners = points[tris]
        areas = 0.5 * np.linalg.norm(np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]), axis=1)
        size = max(float(np.abs(points).max()), scale)
        for k in np.flatnonzero(areas <= DEGENERATE_RELATIVE * size * size):
            bad(tokens.TRIANGLE_INDICES, f"triangle {k} is degenerate (zero area)")
    return found


def _raise_first(findings: list[Finding]) -> None:
    errors = [f for f in findings if f.severity == ERROR]
    if errors:
        raise UsdArmError.from_finding(errors[0])


def _skeleton_joints(stage: Usd.Stage, skeleton: str) -> list[str] | None:
    prim = stage.GetPrimAtPath(skeleton) if skeleton else None
    if prim is None or not prim.IsValid():
        return None
    joints = UsdSkel.Skeleton(prim).GetJointsAttr().Get()
    return list(joints) if joints is not None else None


# --------------------------------------------------------------------------- muscles


def _vec3(value) -> Gf.Vec3f:
    x, y, z = (float(v) for v in np.asarray(value, dtype=np.float64).reshape(3))
    return Gf.Vec3f(x, y, z)


def _get(prim: Usd.Prim, name: str, default=None):
    attr = prim.GetAttribute(name)
    value = attr.Get() if attr else None
    return default if value is None else value


def _read_vec3(prim, name, default):
    return np.array(_get(prim, name, default), dtype=np.float64)


def _read_points(prim, name, default):
    return np.array(_get(prim, name, default), dtype=np.float64).reshape(-1, 3)


def _read_floats(prim, name, default):
    return np.array(_get(prim, name, default), dtype=np.float64).reshape(-1)


def _read_triangles(prim, name, default):
    flat = np.array(_get(prim, name, default), dtype=np.int64).reshape(-1)
    if flat.size % 3:
        raise UsdArmError(str(prim.GetPath()), name, f"has {flat.size} indices, not a multiple of 3")
    return flat.reshape(-1, 3)


def _write_points(value):
    return Vt.Vec3fArray.FromNumpy(np.asarray(value, dtype=np.float32))


def _write_floats(value):
    return Vt.FloatArray.FromNumpy(np.asarray(value, dtype=np.float32))


def _write_triangles(value):
    return Vt.IntArray.FromNumpy(np.asarray(value, dtype=np.int32).reshape(-1))


#: Per kind, the attributes only that kind stores, in authoring order: (attribute, MuscleSpec
#: field, how it is written, how it is read, the value read where it is unauthored).
KIND_ATTRIBUTES = {
    KIND_POINT: (
        (tokens.AXES, "axes", _vec3, _read_vec3, (1, 1, 1)),
        (tokens.B_DIRECTION, "b_direction", _vec3, _read_vec3, (1, 0, 0)),
        (tokens.CENTER_FRACTION, "center_fraction", float, lambda p, n, d: float(_get(p, n, d)), 0.5),
    ),
    KIND_SEGMENT: (
        (tokens.POINTS, "points", _write_points, _read_points, []),
        (tokens.RADII, "radii", _write_floats, _read_floats, []),
    ),
    KIND_TRIANGLE: (
        (tokens.POINTS, "points", _write_points, _read_points, []),
        (tokens.RADII, "radii", _write_floats, _read_floats, []),
        (tokens.TRIANGLE_INDICES, "triangles", _write_triangles, _read_triangles, []),
        (tokens.VERTEX_RADII, "vertex_radii", _write_floats, _read_floats, []),
    ),
}


#: Kind attributes left unauthored where the spec has none: a smooth sheet's arm:vertexRadii
#: (None: the paper's sheet) and the arm:radii it replaces.
_OPTIONAL_ATTRIBUTES = (tokens.VERTEX_RADII, tokens.RADII)


def define_muscle(stage: Usd.Stage, path: str, spec: MuscleSpec) -> Usd.Prim:
    """Define the Arm*Muscle prim of ``spec`` at ``path`` (its kind picks the prim type).

    The spec is validated first (muscle_findings, with the target skeleton's joints); the first
    error raises UsdArmError naming the prim and the attribute, and nothing is authored.
    """
    spec = replace(spec, path=str(path))
    _raise_first(muscle_findings(spec, _skeleton_joints(stage, spec.skeleton)))
    if stage.GetPrimAtPath(spec.skeleton) is None or not stage.GetPrimAtPath(spec.skeleton).IsValid():
        raise UsdArmError(spec.path, tokens.SKELETON, f"targets {spec.skeleton}, which is not on the stage")
    prim = stage.DefinePrim(spec.path, TYPE_OF_KIND[spec.kind])
    prim.GetRelationship(tokens.SKELETON).SetTargets([Sdf.Path(spec.skeleton)])
    prim.GetAttribute(tokens.ORIGIN_JOINT).Set(spec.origin_joint)
    prim.GetAttribute(tokens.ORIGIN_POINT).Set(_vec3(spec.origin_point))
    prim.GetAttribute(tokens.INSERTION_JOINT).Set(spec.insertion_joint)
    prim.GetAttribute(tokens.INSERTION_POINT).Set(_vec3(spec.insertion_point))
    prim.GetAttribute(tokens.FIELD_FUNCTION).Set(spec.field_function)
    prim.GetAttribute(tokens.THRESHOLD).Set(float(spec.threshold))
    prim.GetAttribute(tokens.INTERPOLATION).Set(spec.interpolation)
    prim.GetAttribute(tokens.VOLUME_MODE).Set(spec.volume_mode)
    if np.float32(spec.max_shortening) != np.float32(DEFAULT_MAX_SHORTENING):  # the (float) fallback stays unauthored
        prim.GetAttribute(tokens.MAX_SHORTENING).Set(float(spec.max_shortening))
    for attribute, name, write, _, _ in KIND_ATTRIBUTES[spec.kind]:
        value = getattr(spec, name)
        if value is None and attribute in _OPTIONAL_ATTRIBUTES:
            continue  # unauthored: its fallback
        prim.GetAttribute(attribute).Set(write(value))
    return prim


def read_muscle(prim: Usd.Prim) -> MuscleSpec:
    """Read an Arm*Muscle prim into a MuscleSpec (no validation: see muscle_findings)."""
    type_name = str(prim.GetTypeName())
    if type_name not in KIND_OF_TYPE:
        raise UsdArmError(str(prim.GetPath()), "", f"is a {type_name or 'typeless prim'}, not an Arm*Muscle")
    kind = KIND_OF_TYPE[type_name]
    targets = prim.GetRelationship(tokens.SKELETON).GetForwardedTargets()
    own = {name: read(prim, attribute, default) for attribute, name, _, read, default in KIND_ATTRIBUTES[kind]}
    return MuscleSpec(
        path=str(prim.GetPath()),
        kind=kind,
        skeleton=str(targets[0]) if targets else "",
        origin_joint=str(_get(prim, tokens.ORIGIN_JOINT, "")),
        origin_point=_read_vec3(prim, tokens.ORIGIN_POINT, (0, 0, 0)),
        insertion_joint=str(_get(prim, tokens.INSERTION_JOINT, "")),
        insertion_point=_read_vec3(prim, tokens.INSERTION_POINT, (0, 0, 0)),
        field_function=str(_get(prim, tokens.FIELD_FUNCTION, "wyvill")),
        threshold=float(_get(prim, tokens.THRESHOLD, 0.5)),
        interpolation=str(_get(prim, tokens.INTERPOLATION, "rigidBlend")),
        volume_mode=str(_get(prim, tokens.VOLUME_MODE, "trueVolume")),
        max_shortening=float(_get(prim, tokens.MAX_SHORTENING, DEFAULT_MAX_SHORTENING)),
        **own,
    )


def find_muscles(stage: Usd.Stage, root: str = "/") -> list[Usd.Prim]:
    """All Arm*Muscle prims under ``root``, in stage traversal order."""
    start = stage.GetPrimAtPath(root)
    if not start:
        return []
    return [p for p in Usd.PrimRange(start) if str(p.GetTypeName()) in KIND_OF_TYPE]


# --------------------------------------------------------------------------- skeleton settings


def apply_skeleton_settings(
    skeleton: Usd.Prim, *, roles: Mapping[str, str], binding_offsets: Sequence[float] | None = None
) -> None:
    """Apply ArmSkeletonAPI: map the paper's roles to joint tokens, and set delta per joint."""
    path = str(skeleton.GetPath())
    if not skeleton.IsA(UsdSkel.Skeleton):
        raise UsdArmError(path, "", "is not a UsdSkel Skeleton")
    joints = list(UsdSkel.Skeleton(skeleton).GetJointsAttr().Get() or [])
    for role, joint in roles.items():
        if role not in tokens.ROLE_ATTRIBUTES:
            raise UsdArmError(path, "", f"unknown joint role {role!r}; roles: {', '.join(tokens.ROLES)}")
        if joint and joint not in joints:
            raise UsdArmError(path, tokens.ROLE_ATTRIBUTES[role], f"names {joint!r}, which is not in skel:joints")
    offsets = None
    if binding_offsets is not None:
        offsets = np.asarray(binding_offsets, dtype=np.float64).reshape(-1)
        if offsets.size != len(joints):
            raise UsdArmError(path, tokens.BINDING_OFFSETS, f"has {offsets.size} values for {len(joints)} joints")
        if not _finite(offsets):
            raise UsdArmError(path, tokens.BINDING_OFFSETS, "holds a value that is not finite")
    skeleton.ApplyAPI(tokens.SKELETON_API)
    for role, joint in roles.items():
        skeleton.GetAttribute(tokens.ROLE_ATTRIBUTES[role]).Set(joint)
    if offsets is not None:
        skeleton.GetAttribute(tokens.BINDING_OFFSETS).Set(Vt.FloatArray.FromNumpy(offsets.astype(np.float32)))


def read_skeleton_settings(skeleton: Usd.Prim) -> SkeletonSettings:
    """Read ArmSkeletonAPI (empty settings when it is not applied)."""
    roles = {role: str(_get(skeleton, attribute, "")) for role, attribute in tokens.ROLE_ATTRIBUTES.items()}
    offsets = np.array(_get(skeleton, tokens.BINDING_OFFSETS, []), dtype=np.float64).reshape(-1)
    return SkeletonSettings(roles=roles, binding_offsets=offsets)


# --------------------------------------------------------------------------- skin settings


def apply_skin_settings(
    mesh: Usd.Prim,
    *,
    muscles: Sequence[str],
    alpha: float = 0.15,
    blend_band: float = 0.1,
    projection_target: str = "restValue",
    weight_smoothing: int = 12,
    local_deformation: str = "bulge",
    relax_iterations: int = 0,
    slide_iterations: int = 0,
    slide_fold_limit: float = 180.0,
    slide_fold_region: str = "skin",
    slide_fold_release: float = 0.0,
    elbow_contact: str = "none",
    elbow_contact_fold_limit: float = 180.0,
    muscle_containment: str = "none",
    limb_hold: str = "upperArm",
    tissue_stiffness_length: float = 1.0,
    muscle_reach: float = 0.0,
) -> None:
    """Apply ArmSkinAPI to a skin mesh: the muscles that deform it and how it binds to them."""
    path = str(mesh.GetPath())
    if not (math.isfinite(alpha) and 0.0 < alpha < 1.0):
        raise UsdArmError(path, tokens.ALPHA, f"is {alpha}; it must lie in (0, 1) and below the muscles' threshold")
    if not (math.isfinite(blend_band) and 0.0 <= blend_band <= alpha):
        raise UsdArmError(path, tokens.BLEND_BAND, f"is {blend_band}; it must lie in [0, arm:alpha = {alpha}]")
    if projection_target not in tokens.PROJECTION_TARGETS:
        raise UsdArmError(
            path, tokens.PROJECTION_TARGET, f"is {projection_target!r}; allowed: {', '.join(tokens.PROJECTION_TARGETS)}"
        )
    if local_deformation not in tokens.LOCAL_DEFORMATIONS:
        raise UsdArmError(
            path, tokens.LOCAL_DEFORMATION, f"is {local_deformation!r}; allowed: {', '.join(tokens.LOCAL_DEFORMATIONS)}"
        )
    if int(relax_iterations) != relax_iterations or relax_iterations < 0:
        raise UsdArmError(path, tokens.RELAX_ITERATIONS, f"is {relax_iterations}; it must be a whole number >= 0")
    if int(slide_iterations) != slide_iterations or slide_iterations < 0:
        raise UsdArmError(path, tokens.SLIDE_ITERATIONS, f"is {slide_iterations}; it must be a whole number >= 0")
    if not (math.isfinite(slide_fold_limit) and 0.0 < slide_fold_limit <= 180.0):
        raise UsdArmError(path, tokens.SLIDE_FOLD_LIMIT, f"is {slide_fold_limit}; it must lie in (0, 180] degrees")
    if slide_fold_region not in tokens.SLIDE_FOLD_REGIONS:
        raise UsdArmError(path, tokens.SLIDE_FOLD_REGION,
                          f"is {slide_fold_region!r}; allowed: {', '.join(tokens.SLIDE_FOLD_REGIONS)}")
    if not (math.isfinite(slide_fold_release) and (slide_fold_release == 0.0 or slide_fold_release > SLIDE_BAND)):
        raise UsdArmError(path, tokens.SLIDE_FOLD_RELEASE,
                          f"is {slide_fold_release}; it must be 0 (never) or above {SLIDE_BAND}, sliding's band")
    if elbow_contact not in tokens.ELBOW_CONTACTS:
        raise UsdArmError(path, tokens.ELBOW_CONTACT, f"is {elbow_contact!r}; allowed: {', '.join(tokens.ELBOW_CONTACTS)}")
    if not (math.isfinite(elbow_contact_fold_limit) and 0.0 < elbow_contact_fold_limit <= 180.0):
        raise UsdArmError(path, tokens.ELBOW_CONTACT_FOLD_LIMIT,
                          f"is {elbow_contact_fold_limit}; it must lie in (0, 180] degrees")
    if muscle_containment not in tokens.MUSCLE_CONTAINMENTS:
        raise UsdArmError(path, tokens.MUSCLE_CONTAINMENT,
                          f"is {muscle_containment!r}; allowed: {', '.join(tokens.MUSCLE_CONTAINMENTS)}")
    if limb_hold not in tokens.LIMB_HOLDS:
        raise UsdArmError(path, tokens.LIMB_HOLD, f"is {limb_hold!r}; allowed: {', '.join(tokens.LIMB_HOLDS)}")
    if int(weight_smoothing) != weight_smoothing or weight_smoothing < 0:
        raise UsdArmError(path, tokens.WEIGHT_SMOOTHING, f"is {weight_smoothing}; it must be a whole number >= 0")
    if not (math.isfinite(tissue_stiffness_length) and tissue_stiffness_length > 0.0):
        raise UsdArmError(path, tokens.TISSUE_STIFFNESS_LENGTH, f"is {tissue_stiffness_length}; it must be > 0")
    if not (math.isfinite(muscle_reach) and muscle_reach >= 0.0):
        raise UsdArmError(path, tokens.MUSCLE_REACH, f"is {muscle_reach}; it must be >= 0")
    stage = mesh.GetStage()
    for muscle in muscles:
        target = stage.GetPrimAtPath(str(muscle))
        if not target or str(target.GetTypeName()) not in KIND_OF_TYPE:
            raise UsdArmError(path, tokens.MUSCLES, f"targets {muscle}, which is not an Arm*Muscle prim")
    mesh.ApplyAPI(tokens.SKIN_API)
    mesh.GetRelationship(tokens.MUSCLES).SetTargets([Sdf.Path(str(m)) for m in muscles])
    mesh.GetAttribute(tokens.ALPHA).Set(float(alpha))
    mesh.GetAttribute(tokens.BLEND_BAND).Set(float(blend_band))
    mesh.GetAttribute(tokens.PROJECTION_TARGET).Set(projection_target)
    mesh.GetAttribute(tokens.WEIGHT_SMOOTHING).Set(int(weight_smoothing))
    mesh.GetAttribute(tokens.LOCAL_DEFORMATION).Set(local_deformation)
    mesh.GetAttribute(tokens.RELAX_ITERATIONS).Set(int(relax_iterations))
    mesh.GetAttribute(tokens.SLIDE_ITERATIONS).Set(int(slide_iterations))
    if slide_fold_limit != 180.0:  # the fallback (no limit) is left unauthored
        mesh.GetAttribute(tokens.SLIDE_FOLD_LIMIT).Set(float(slide_fold_limit))
    if slide_fold_region != "skin":  # the fallback (every vertex) is left unauthored
        mesh.GetAttribute(tokens.SLIDE_FOLD_REGION).Set(slide_fold_region)
    if slide_fold_release != 0.0:  # the fallback (never released) is left unauthored
        mesh.GetAttribute(tokens.SLIDE_FOLD_RELEASE).Set(float(slide_fold_release))
    if elbow_contact != "none":  # the fallback (no contact) is left unauthored
        mesh.GetAttribute(tokens.ELBOW_CONTACT).Set(elbow_contact)
    if elbow_contact_fold_limit != 180.0:  # the fallback (the skin's own limit there) is left unauthored
        mesh.GetAttribute(tokens.ELBOW_CONTACT_FOLD_LIMIT).Set(float(elbow_contact_fold_limit))
    if muscle_containment != "none":  # the fallback (previews as the muscles give them) is left unauthored
        mesh.GetAttribute(tokens.MUSCLE_CONTAINMENT).Set(muscle_containment)
    mesh.GetAttribute(tokens.LIMB_HOLD).Set(limb_hold)
    if tissue_stiffness_length != 1.0:  # the fallback is left unauthored
        mesh.GetAttribute(tokens.TISSUE_STIFFNESS_LENGTH).Set(float(tissue_stiffness_length))
    if muscle_reach != 0.0:  # the fallback (the field's own reach) is left unauthored
        mesh.GetAttribute(tokens.MUSCLE_REACH).Set(float(muscle_reach))


def read_skin_settings(mesh: Usd.Prim) -> SkinSettings:
    """Read ArmSkinAPI of a skin mesh (schema fallbacks where unauthored)."""
    rel = mesh.GetRelationship(tokens.MUSCLES)
    return SkinSettings(
        muscles=[str(p) for p in rel.GetForwardedTargets()] if rel else [],
        alpha=float(_get(mesh, tokens.ALPHA, 0.15)),
        blend_band=float(_get(mesh, tokens.BLEND_BAND, 0.1)),
        projection_target=str(_get(mesh, tokens.PROJECTION_TARGET, "restValue")),
        weight_smoothing=int(_get(mesh, tokens.WEIGHT_SMOOTHING, 12)),
        local_deformation=str(_get(mesh, tokens.LOCAL_DEFORMATION, "bulge")),
        relax_iterations=int(_get(mesh, tokens.RELAX_ITERATIONS, 0)),
        slide_iterations=int(_get(mesh, tokens.SLIDE_ITERATIONS, 0)),
        slide_fold_limit=float(_get(mesh, tokens.SLIDE_FOLD_LIMIT, 180.0)),
        slide_fold_region=str(_get(mesh, tokens.SLIDE_FOLD_REGION, "skin")),
        slide_fold_release=float(_get(mesh, tokens.SLIDE_FOLD_RELEASE, 0.0)),
        elbow_contact=str(_get(mesh, tokens.ELBOW_CONTACT, "none")),
        elbow_contact_fold_limit=float(_get(mesh, tokens.ELBOW_CONTACT_FOLD_LIMIT, 180.0)),
        muscle_containment=str(_get(mesh, tokens.MUSCLE_CONTAINMENT, "none")),
        limb_hold=str(_get(mesh, tokens.LIMB_HOLD, "upperArm")),
        tissue_stiffness_length=float(_get(mesh, tokens.TISSUE_STIFFNESS_LENGTH, 1.0)),
        muscle_reach=float(_get(mesh, tokens.MUSCLE_REACH, 0.0)),
    )


def has_skin_api(prim: Usd.Prim) -> bool:
    return tokens.SKIN_API in prim.GetAppliedSchemas()
