"""``usdarm check``: usd-core's validators plus usdarm's own, as one list of Findings.

Every finding reads ``SEVERITY prim-path[.attribute]: message`` (Finding.__str__).
Three kinds of stage are checked, each as far as it can be:

- an unbaked rig (or a bound one, ``usdarm bind`` output): everything below,
  then the Rig is built and bound (usdarm.binding.bind) so that whatever
  the bake would refuse is reported too, and a muscle that binds no skin
  vertex is a WARNING;
- a baked stage (``usdarm bake`` output, whose Skeletons are deactivated so
  the Rig cannot be built): the spec-level checks, the usd-core
  validators, non-finite values in every time sample (the baked points) and
  the closedness of the muscle preview meshes (ArmMusclePreviewAPI);
- anything that is not a readable stage: check_file raises UsdArmError (the
  CLI exits 2).

Spec-level checks, on every Skeleton, muscle and skin of the stage whether or
not it is under a SkelRoot: joint counts of bindTransforms / restTransforms /
arm:bindingOffsets, the role map and the muscle attachments name existing
joints, the animation source is a SkelAnimation with one value per joint,
muscle sizes are positive and finite (authoring.muscle_findings), every
authored arm:activation lies in [0, 1] (activation.activation_findings), muscle
previews are closed manifolds (an open skin is a WARNING: usdarm copes with
it), and no floating-point value anywhere (default or time sample) is NaN or
infinite. ``refuse_errors`` is the same verdict for bind, bake and rig.

usd-core's findings are reported as they are, none filtered, each naming the validator it
came from (``[validatorName.errorName]``). A bake leaves the SkelRoot a SkelRoot with its
Skeletons deactivated (usdarm/baked.py), which those validators pass.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
from pxr import Sdf, Usd, UsdGeom, UsdSkel, UsdValidation

from . import activation, authoring, baked, tokens
from .errors import ERROR, WARNING, Finding, UsdArmError
from .kernels import meshes as kmeshes
from .rig import Rig, open_stage

log = logging.getLogger("usdarm")

_SEVERITY = {
    UsdValidation.ValidationErrorType.Error: ERROR,
    UsdValidation.ValidationErrorType.Warn: WARNING,
    # Info is not a problem and has no Finding severity: not reported.
}

# Scalar types whose values are floating point (arrays of them too): the non-finite scan reads these.
_FLOAT_TYPE_PREFIXES = ("float", "double", "half", "point", "normal", "vector", "color", "texCoord",
                        "matrix", "quat", "frame", "timecode")


class _Findings(list):
    """A list of Findings that remembers which (prim, attribute) usdarm already found an error in."""

    def __init__(self):
        super().__init__()
        self.flagged: set[tuple[str, str]] = set()

    def add(self, finding: Finding) -> None:
        key = (finding.prim, finding.attribute)
        if finding.severity == ERROR:
            if key in self.flagged:
                return  # the same property told twice (say by the spec checks and the Rig)
            self.flagged.add(key)
        self.append(finding)

    def error(self, prim, attribute: str, message: str) -> None:
        self.add(Finding(ERROR, _path(prim), attribute, message))

    def warning(self, prim, attribute: str, message: str) -> None:
        self.add(Finding(WARNING, _path(prim), attribute, message))

    @property
    def has_errors(self) -> bool:
        return any(f.severity == ERROR for f in self)


def _path(prim) -> str:
    path = str(prim.GetPath()) if hasattr(prim, "GetPath") else str(prim)
    return "" if path == "/" else path


# --------------------------------------------------------------------------- entry points


def check_file(path: str | Path) -> list[Finding]:
    """Every finding about the stage at ``path``; raises UsdArmError when it cannot be read."""
    stage = open_stage(path)
    return check_stage(stage, file=str(path))


def refuse_errors(stage: Usd.Stage, *, file: str | None = None) -> list[Finding]:
    """The verdict ``usdarm check`` gives, before a command works on ``stage``.

    Raises UsdArmError with the first error's message (the line ``check`` prints for it);
    logs the warnings (one line each) and returns them. The Rig is not built here: the command
    builds it next, and the Rig's refusals are the errors check reports for it.
    """
    findings = check_stage(stage, file=file, build_rigs=False)
    errors = [f for f in findings if f.severity == ERROR]
    if errors:
        raise UsdArmError.from_finding(errors[0], file=file)
    for finding in findings:
        log.warning("%s", finding.text(file))
    return findings


def check_stage(stage: Usd.Stage, *, file: str | None = None, build_rigs: bool = True) -> list[Finding]:
    """Every finding about an open stage (in memory or not): usd-core's validators first, then usdarm's.

    build_rigs: also build and bind the Rig of every unbaked skeleton (what the bake would refuse).
    """
    found = _Findings()
    baked_roots = baked.baked_skel_roots(stage)
    # usd-core's findings are kept as they are; the de-duplication is among usdarm's own checks.
    found.extend(usd_validation_findings(stage))
    _check_time_range(stage, found)
    skeletons = [p for p in stage.Traverse() if p.IsA(UsdSkel.Skeleton)]
    joints_of = {}
    for skeleton in skeletons:
        joints_of[str(skeleton.GetPath())] = _check_skeleton(stage, skeleton, found)
    _check_muscles(stage, joints_of, found, baked_roots)
    _check_meshes(stage, found)
    _check_finite(stage, found)
    if build_rigs:
        _check_rigs(stage, skeletons, baked_roots, found, file=file)
    return list(found)


# --------------------------------------------------------------------------- usd-core validators


_CONTEXT = None


def _validation_context() -> UsdValidation.ValidationContext:
    global _CONTEXT
    if _CONTEXT is None:
        validators = list(UsdValidation.ValidationRegistry().GetOrLoadAllValidators())
        _CONTEXT = UsdValidation.ValidationContext(validators)
    return _CONTEXT


def _site_location(site) -> tuple[str, str]:
    """(prim path, property name) of a validation error site; ("", "") for the stage or a layer."""
    if site.IsProperty():
        prop = site.GetProperty()
        return _path(prop.GetPrim()), prop.GetName()
    if site.IsPrim():
        return _path(site.GetPrim()), ""
    spec = site.GetPropertySpec()
    if spec:
        return _path(spec.path.GetPrimPath()), spec.name
    spec = site.GetPrimSpec()
    if spec:
        return _path(spec.path), ""
    return "", ""


def usd_validation_findings(stage: Usd.Stage) -> list[Finding]:
    """Run every validator usd-core registers on ``stage``; one Finding per error site, none filtered."""
    findings = []
    for error in _validation_context().Validate(stage):
        if error.HasNoError():
            continue
        severity = _SEVERITY.get(error.GetType())
        if severity is None:
            continue
        identifier = error.GetIdentifier()
        message = " ".join(error.GetMessage().split()) + f" [{identifier}]"
        sites = list(error.GetSites()) or [None]
        for site in sites:
            prim, attribute = _site_location(site) if site is not None and site.IsValid() else ("", "")
            findings.append(Finding(severity, prim, attribute, message))
    return findings


# --------------------------------------------------------------------------- spec-level checks


def _check_time_range(stage: Usd.Stage, found: _Findings) -> None:
    if stage.HasAuthoredTimeCodeRange() and stage.GetEndTimeCode() < stage.GetStartTimeCode():
        found.error("", "", f"startTimeCode {stage.GetStartTimeCode():g} is after endTimeCode "
                            f"{stage.GetEndTimeCode():g}: the stage's time range is empty")


def _count(value) -> int:
    return 0 if value is None else len(value)


def _check_skeleton(stage: Usd.Stage, prim: Usd.Prim, found: _Findings) -> list[str]:
    """Joint counts, role map, delta and animation source of one Skeleton; returns its joints."""
    skel = UsdSkel.Skeleton(prim)
    joints = [str(j) for j in (skel.GetJointsAttr().Get() or [])]
    n = len(joints)
    if n == 0:
        found.error(prim, "skel:joints", "is empty")
    if len(set(joints)) != n:
        found.error(prim, "skel:joints", "names a joint twice")
    binds = skel.GetBindTransformsAttr().Get()
    if _count(binds) != n:
        found.error(prim, "bindTransforms", f"has {_count(binds)} matrices for {n} joints")
    rest = skel.GetRestTransformsAttr().Get()
    if _count(rest) not in (0, n):
        found.error(prim, "restTransforms", f"has {_count(rest)} matrices for {n} joints")

    settings = authoring.read_skeleton_settings(prim)
    for role, joint in settings.roles.items():
        if joint and joint not in joints:
            found.error(prim, tokens.ROLE_ATTRIBUTES[role], f"names {joint!r}, which is not in skel:joints")
    if settings.binding_offsets.size not in (0, n):
        found.error(prim, tokens.BINDING_OFFSETS, f"has {settings.binding_offsets.size} values for {n} joints")

    rel = UsdSkel.BindingAPI(prim).GetAnimationSourceRel()
    targets = rel.GetForwardedTargets() if rel else []
    if targets:
        anim_prim = stage.GetPrimAtPath(targets[0])
        if not anim_prim or not anim_prim.IsA(UsdSkel.Animation):
            found.error(prim, "skel:animationSource", f"targets {targets[0]}, which is not a SkelAnimation")
        else:
            _check_animation(UsdSkel.Animation(anim_prim), found)
    return joints


def _check_animation(anim: UsdSkel.Animation, found: _Findings) -> None:
    joints = anim.GetJointsAttr().Get() or []
    for name, attr in (("translations", anim.GetTranslationsAttr()), ("rotations", anim.GetRotationsAttr()),
                       ("scales", anim.GetScalesAttr())):
        times = [Usd.TimeCode.Default()] + [Usd.TimeCode(t) for t in attr.GetTimeSamples()]
        for time in times:
            value = attr.Get(time)
            if value is not None and len(value) != len(joints):
                when = "" if time.IsDefault() else f" at time {time.GetValue():g}"
                found.error(anim.GetPrim(), name, f"has {len(value)} values for {len(joints)} joints{when}")
                break


def _deactivated_by_bake(stage: Usd.Stage, path: str, baked_roots: list[Sdf.Path]) -> bool:
    """A bake deactivates its skeleton (see bake.write_bake): its muscles are then informative only."""
    prim = stage.GetPrimAtPath(path)
    return bool(prim) and not prim.IsActive() and _under(prim.GetPath(), baked_roots)


def _check_muscles(stage: Usd.Stage, joints_of: dict[str, list[str]], found: _Findings,
                   baked_roots: list[Sdf.Path] = ()) -> None:
    for prim in authoring.find_muscles(stage):
        try:
            spec = authoring.read_muscle(prim)
        except UsdArmError as exc:
            found.error(exc.prim, exc.attribute, exc.message)
            continue
        joints = joints_of.get(spec.skeleton)
        if spec.skeleton and joints is None and not _deactivated_by_bake(stage, spec.skeleton, baked_roots):
            found.error(prim, tokens.SKELETON, f"targets {spec.skeleton}, which is not a Skeleton on the stage")
        for finding in authoring.muscle_findings(spec, joints) + activation.activation_findings(prim):
            found.add(finding)


def _mesh_topology(prim: Usd.Prim, found: _Findings) -> tuple[np.ndarray, np.ndarray] | None:
    """faceVertexCounts and faceVertexIndices when they make a valid polygon mesh, else None (reported)."""
    mesh = UsdGeom.Mesh(prim)
    points = mesh.GetPointsAttr().Get()
    if points is None:  # a bake may author points at time samples only
        samples = mesh.GetPointsAttr().GetTimeSamples()
        points = mesh.GetPointsAttr().Get(samples[0]) if samples else None
    counts = np.array(mesh.GetFaceVertexCountsAttr().Get() or [], dtype=np.int64)
    indices = np.array(mesh.GetFaceVertexIndicesAttr().Get() or [], dtype=np.int64)
    if points is None or len(points) == 0:
        found.error(prim, "points", "is empty")
        return None
    if counts.size == 0:
        found.error(prim, "faceVertexCounts", "is empty")
        return None
    if np.any(counts < 3):
        found.error(prim, "faceVertexCounts", "has a face with fewer than 3 vertices")
        return None
    if int(counts.sum()) != indices.size:
        found.error(prim, "faceVertexIndices", f"has {indices.size} indices; faceVertexCounts sums to {int(counts.sum())}")
        return None
    if indices.min() < 0 or indices.max() >= len(points):
        found.error(prim, "faceVertexIndices", f"holds indices outside [0, {len(points)})")
        return None
    return counts, indices


def _check_closed(prim: Usd.Prim, what: str, found: _Findings, *, required: bool = True) -> None:
    """A closed manifold: an error where ``required`` (muscle previews), else a warning (skins)."""
    topology = _mesh_topology(prim, found)
    if topology is None:
        return
    manifold = kmeshes.is_closed_manifold(*topology)
    if not manifold:
        report = found.error if required else found.warning
        report(prim, "faceVertexIndices", f"{what} is not a closed manifold: {manifold.reason}")


def _check_meshes(stage: Usd.Stage, found: _Findings) -> None:
    """Skins (meshes bound to a Skeleton) and muscle previews must be closed manifolds."""
    for prim in stage.Traverse():
        if not prim.IsA(UsdGeom.Mesh):
            continue
        if tokens.MUSCLE_PREVIEW_API in prim.GetAppliedSchemas():
            _check_closed(prim, "the muscle preview", found)
            rel = prim.GetRelationship(tokens.PREVIEW_MUSCLE)
            targets = rel.GetForwardedTargets() if rel else []
            target = stage.GetPrimAtPath(targets[0]) if targets else None
            if not (target and str(target.GetTypeName()) in authoring.KIND_OF_TYPE):
                found.warning(prim, tokens.PREVIEW_MUSCLE, "does not target an Arm*Muscle prim")
            continue
        if _bound_skeleton(prim) or authoring.has_skin_api(prim):
            # usdarm copes with an open skin (production skins are open at the neck, the cuffs, the
            # eyes): binding and skinning work on its faces and vertices and need no closed surface
            _check_closed(prim, "the skin", found, required=False)


def _bound_skeleton(prim: Usd.Prim) -> str:
    """The skel:skeleton target that ``prim`` inherits ("" when none), whether or not it exists.

    (UsdSkel.BindingAPI.GetInheritedSkeleton warns on stderr about a missing target; this does not.)
    """
    while prim and not prim.IsPseudoRoot():
        rel = prim.GetRelationship("skel:skeleton")
        if rel and rel.HasAuthoredTargets():
            targets = rel.GetForwardedTargets()
            return str(targets[0]) if targets else ""
        prim = prim.GetParent()
    return ""


def _float_array(value) -> np.ndarray | None:
    """A floating-point value (scalar, Gf vector/matrix/quaternion or Vt array) as float64, else None."""
    if value is None:
        return None
    if isinstance(value, (float, int)):
        return np.array([value], dtype=np.float64)
    if hasattr(value, "GetReal") and hasattr(value, "GetImaginary"):  # Gf.Quat*
        return np.array([value.GetReal(), *value.GetImaginary()], dtype=np.float64)
    try:
        array = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        try:  # Vt arrays of quaternions
            return np.array([[q.GetReal(), *q.GetImaginary()] for q in value], dtype=np.float64).reshape(-1, 4)
        except (TypeError, ValueError, AttributeError):
            return None
    return array if array.ndim else array.reshape(1)


def _check_finite(stage: Usd.Stage, found: _Findings) -> None:
    """No NaN or infinity in any floating-point attribute, default or time sample."""
    for prim in stage.Traverse():
        for attr in prim.GetAttributes():
            if not str(attr.GetTypeName().scalarType).startswith(_FLOAT_TYPE_PREFIXES):
                continue
            key = (_path(prim), attr.GetName())
            if key in found.flagged or not attr.HasAuthoredValue():
                continue
            for time in [Usd.TimeCode.Default()] + [Usd.TimeCode(t) for t in attr.GetTimeSamples()]:
                array = _float_array(attr.Get(time))
                if array is None or array.size == 0 or np.all(np.isfinite(array)):
                    continue
                where = ""
                if attr.GetTypeName().isArray:
                    element = int(np.flatnonzero(~np.isfinite(array.reshape(len(array), -1)).all(axis=1))[0])
                    where = f" (element {element})"
                when = "" if time.IsDefault() else f" at time {time.GetValue():g}"
                found.error(prim, attr.GetName(), f"holds a value that is not finite{where}{when}")
                break


# --------------------------------------------------------------------------- the rig


def _under(path: Sdf.Path, roots: list[Sdf.Path]) -> bool:
    return any(path.HasPrefix(root) for root in roots)


def _check_rigs(stage: Usd.Stage, skeletons: list[Usd.Prim], baked_roots: list[Sdf.Path], found: _Findings,
                *, file: str | None) -> None:
    """Build and bind the Rig of every unbaked skeleton: what the bake would refuse, and unbound muscles."""
    wanted = [str(p.GetPath()) for p in skeletons if not _under(p.GetPath(), baked_roots)]
    if not skeletons and baked_roots:
        return  # a bake: its skeleton is deactivated, its points are final
    if not skeletons:
        wanted = [None]  # Rig names what is missing (no Skeleton, a skin whose skeleton is gone)
    from . import binding  # numba and scipy: imported only when a rig is to be bound

    for skeleton in wanted:
        try:
            bound = binding.bind(Rig(stage, file=file, skeleton=skeleton))
        except UsdArmError as exc:
            found.error(exc.prim, exc.attribute, exc.message)
            continue
        except Exception:
            if not found.has_errors:
                raise  # an internal error on a stage that looks valid: a bug to surface
            log.debug("rig of %s not built: the stage has errors already", skeleton, exc_info=True)
            continue
        _check_muscle_binding(bound, found)


def _check_muscle_binding(bound_rig, found: _Findings) -> None:
    """A WARNING for every muscle that binds no skin vertex (binding.BoundRig in)."""
    rig = bound_rig.rig
    bound = np.zeros(len(rig.muscles), dtype=np.int64)
    listed = np.zeros(len(rig.muscles), dtype=bool)
    for skin in bound_rig.skins:
        index = skin.muscles.muscle_index if skin.muscles is not None else None
        for slot, m in enumerate(skin.skin.muscle_ids):
            listed[m] = True
            if index is not None:
                bound[m] += int(np.count_nonzero(index == slot))
    for m, muscle in enumerate(rig.muscles):
        if bound[m]:
            continue
        if listed[m]:
            why = "its field stays below arm:alpha at every skin vertex of the skins that list it"
        else:
            why = "no skin lists it in arm:muscles"
        found.warning(muscle.spec.path, "", f"binds no skin vertex: {why}")
