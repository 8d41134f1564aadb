"""The rig: a read-only view of a stage's skeleton, muscles and skins.

Built once from a stage (rest data, bindings, preview meshes computed here and
never again), then asked for time-dependent data with the time as an argument
(``rig.skinning_transforms(time)``), like UsdSkel's SkeletonQuery. Nothing
here writes to the stage; evaluate.py turns a rig and a time into points and
bake.py is the only writer.

Validation happens here, before any work: every problem that would make the
evaluation meaningless raises UsdArmError naming the prim and attribute.
"""

from __future__ import annotations

import logging
import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pxr import Sdf, Usd, UsdGeom, UsdSkel

from . import activation, authoring, tokens
from .authoring import MuscleSpec, SkinSettings
from .errors import ERROR, UsdArmError, number
from .kernels.pose_table import PoseGrid
from .kernels.tolerances import SLIDE_BAND

log = logging.getLogger("usdarm")

#: How far a vertex's UsdSkel joint weights may sum from 1: float32 rounding of a few
#: influences stays below 1e-5; a dropped or doubled influence moves the sum by far more.
WEIGHT_SUM_TOLERANCE = 1e-3
#: Above this magnitude a float32's square overflows (sqrt of float32's largest value, 3.4e38).
FLOAT32_SQUARE_LIMIT = 1.8e19


def _np_matrices(values) -> np.ndarray:
    """Vt.Matrix4dArray -> (J, 4, 4) float64 (row-vector convention, as stored)."""
    if values is None or len(values) == 0:
        return np.zeros((0, 4, 4))
    # Vt arrays expose their buffer: one copy instead of one small array per matrix (the
    # same numbers, ~100x faster for a 163-joint skeleton)
    return np.array(values, dtype=np.float64).reshape(-1, 4, 4)


def _np_matrix(value) -> np.ndarray:
    return np.array(value, dtype=np.float64).reshape(4, 4)


@dataclass(frozen=True, eq=False)
class MuscleBinding:
    """Per-vertex skin-to-muscle binding of one skin, in its authored dtypes (primvars:arm:*).

    muscle_index (n,) int32: slot in the skin's arm:muscles (-1: bound to no muscle);
    muscle_element (n,) int32 and muscle_coords (n, 3) float32: the vertex's rest parameters
    on that muscle (kernels.parameterize); rest_field (n,) float32: the muscle's field there
    at rest; local_weight (n,) float32 in [0, 1]: how much the muscle's motion counts.
    """

    muscle_index: np.ndarray
    muscle_element: np.ndarray
    muscle_coords: np.ndarray
    rest_field: np.ndarray
    local_weight: np.ndarray


@dataclass(frozen=True, eq=False)
class SkinBinding:
    """How one skin is bound, as authored on the stage.

    joint_indices, joint_weights: (n, k) int32 / float32, UsdSkel's layout,
    indices into the skin's own joint order (see Skin.joint_mapper).
    muscles: the arm:* muscle binding primvars, None where they are not authored.
    """

    joint_indices: np.ndarray
    joint_weights: np.ndarray
    muscles: MuscleBinding | None = None


@dataclass
class Skin:
    """A skinned mesh at rest.

    points: (n, 3) float64 mesh-local rest points; bind_points = points @ geom_bind,
    the skeleton's bind space (points itself where that changes no bit: neither is changed in
    place). face_vertex_counts (F,) int32 as stored, face_vertex_indices (N,) int64;
    triangles (t, 3) a fan triangulation for volumes and renders.
    """

    path: str
    points: np.ndarray
    bind_points: np.ndarray
    face_vertex_counts: np.ndarray
    face_vertex_indices: np.ndarray
    geom_bind: np.ndarray
    joint_order: list[str]  # the skin's own skel:joints, or the skeleton's
    joint_mapper: np.ndarray  # (len(joint_order),) index of each skin joint in the skeleton
    settings: SkinSettings | None  # ArmSkinAPI, None for a skin with no muscles
    authored: SkinBinding | None = None  # the bindings the stage authors (usdarm.binding completes them)
    muscle_ids: list[int] = field(default_factory=list)  # rig muscle index per arm:muscles target
    has_normals: bool = False
    normals_interpolation: str = ""
    skel_to_local: np.ndarray = field(default_factory=lambda: np.eye(4))  # skeleton space -> mesh space
    eligibility: np.ndarray | None = None  # (M, n) primvars:arm:muscleEligibility, None: every vertex
    tissue_thickness: np.ndarray | None = None  # (n,) primvars:arm:tissueThickness, None: no tissue layer


@dataclass(frozen=True, eq=False)
class StoredPreview:
    """A muscle's rest preview mesh as `usdarm bind` stores it on the muscle prim (arm:restPreview:*).

    key: kernels.preview.preview_key of the shape and resolution it was built for (binding
    reuses it only while that matches). faces (t, 3) int32; rest_points (v, 3) float64
    (skeleton bind space); element (v,) int32 and coords (v, 3) float64 (its parameterization);
    spacing, volume, and for chains and sheets lattice_spacing, lattice_volume, volume_exponent
    (nan where not authored): kernels.preview.PreviewMesh's measures.
    """

    key: str
    faces: np.ndarray
    rest_points: np.ndarray
    element: np.ndarray
    coords: np.ndarray
    spacing: float
    volume: float
    lattice_spacing: float = math.nan
    lattice_volume: float = math.nan
    volume_exponent: float = math.nan


def read_stored_preview(prim: Usd.Prim) -> StoredPreview | None:
    """The arm:restPreview:* data authored on a muscle prim, None where any part is missing or
    the arrays disagree in length (a preview that is not whole is rebuilt, not read)."""
    def get(name):
        attr = prim.GetAttribute(name)
        return attr.Get() if attr and attr.HasAuthoredValue() else None

    key, faces, points, element, coords = (get(name) for name in (
        tokens.REST_PREVIEW_KEY, tokens.REST_PREVIEW_FACES, tokens.REST_PREVIEW_POINTS,
        tokens.REST_PREVIEW_ELEMENTS, tokens.REST_PREVIEW_COORDS))
    spacing, volume = get(tokens.REST_PREVIEW_SPACING), get(tokens.REST_PREVIEW_VOLUME)
    if any(v is None for v in (key, faces, points, element, coords, spacing, volume)):
        return None
    faces = np.asarray(faces, dtype=np.int32)
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    element = np.asarray(element, dtype=np.int32)
    coords = np.asarray(coords, dtype=np.float64).reshape(-1, 3)
    if (faces.size % 3 or len(element) != len(points) or len(coords) != len(points)
            or (faces.size and not 0 <= int(faces.min()) <= int(faces.max()) < len(points))):
        return None
    measures = {}
    for name, attribute in (("lattice_spacing", tokens.REST_PREVIEW_LATTICE_SPACING),
                            ("lattice_volume", tokens.REST_PREVIEW_LATTICE_VOLUME),
                            ("volume_exponent", tokens.REST_PREVIEW_VOLUME_EXPONENT)):
        value = get(attribute)
        if value is not None:
            measures[name] = float(value)
    return StoredPreview(str(key), faces.reshape(-1, 3), points, element, coords, float(spacing), float(volume),
                         **measures)


@dataclass(frozen=True, eq=False)
class StoredPoseTable:
    """A muscle's pose table as `usdarm bind --pose-tables` stores it on the muscle prim
    (arm:poseTable:*; muscle_tables.restore_table makes a MuscleTable of it).

    key: muscle_tables.table_key of what it was built from. grid: its PoseGrid; pivot (3,),
    length, volume_mode; scales (nodes,) float64, volumes and paper_volumes (nodes,) float32;
    offsets (nodes * v * 3,) int16 (int32 where a value lies outside int16's range) steps, times
    offset_scale the preview offsets in stage units: the authored int32 in half the memory (the
    sample's tables hold 16.7 MB of them as int32), which the restored table keeps as they are.
    """

    key: str
    grid: PoseGrid
    pivot: np.ndarray
    length: float
    volume_mode: str
    scales: np.ndarray
    volumes: np.ndarray
    paper_volumes: np.ndarray
    offsets: np.ndarray
    offset_scale: float


def read_stored_pose_table(prim: Usd.Prim) -> StoredPoseTable | None:
    """The arm:poseTable:* data authored on a muscle prim, None where any part is missing or the
    arrays disagree in length (a table that is not whole is ignored, not read)."""
    def get(name):
        attr = prim.GetAttribute(name)
        return attr.Get() if attr and attr.HasAuthoredValue() else None

    names = (tokens.POSE_TABLE_KEY, tokens.POSE_TABLE_CENTER, tokens.POSE_TABLE_AXES, tokens.POSE_TABLE_LOW,
             tokens.POSE_TABLE_STEP, tokens.POSE_TABLE_COUNTS, tokens.POSE_TABLE_RESIDUAL, tokens.POSE_TABLE_PIVOT,
             tokens.POSE_TABLE_LENGTH, tokens.POSE_TABLE_VOLUME_MODE, tokens.POSE_TABLE_SCALES,
             tokens.POSE_TABLE_VOLUMES, tokens.POSE_TABLE_PAPER_VOLUMES, tokens.POSE_TABLE_OFFSETS,
             tokens.POSE_TABLE_OFFSET_SCALE)
    values = [get(name) for name in names]
    if any(v is None for v in values):
        return None
    (key, center, axes, low, step, counts, residual, pivot, length, mode, scales, volumes, paper_volumes,
     offsets, offset_scale) = values
    center = np.asarray(center, dtype=np.float64)
    low = np.asarray(low, dtype=np.float64)
    step = np.asarray(step, dtype=np.float64)
    counts = np.asarray(counts, dtype=np.int64)
    axes = np.asarray(axes, dtype=np.float64).reshape(len(counts), -1) if len(counts) else np.zeros((0, 6))
    scales = np.asarray(scales, dtype=np.float64)
    volumes = np.asarray(volumes, dtype=np.float32)
    paper_volumes = np.asarray(paper_volumes, dtype=np.float32)
    offsets = np.asarray(offsets, dtype=np.int32)
    if offsets.size and np.iinfo(np.int16).min <= offsets.min() and offsets.max() <= np.iinfo(np.int16).max:
        offsets = offsets.astype(np.int16)  # a copy: the authored Vt array is let go
    nodes = int(np.prod(counts))
    if (center.shape != (6,) or axes.shape != (len(counts), 6) or low.shape != counts.shape
            or step.shape != counts.shape or np.any(counts < 1) or len(scales) != nodes
            or len(volumes) != nodes or len(paper_volumes) != nodes or offsets.size % (3 * max(nodes, 1))):
        return None
    return StoredPoseTable(str(key), PoseGrid(center, axes, low, step, counts, float(residual)),
                           np.asarray(pivot, dtype=np.float64).reshape(3), float(length), str(mode), scales,
                           volumes, paper_volumes, offsets, float(offset_scale))


@dataclass
class Muscle:
    """A muscle as authored: its spec, the skeleton indices of its two joints, and the rest preview
    and pose table `usdarm bind` stored for it (None: none stored)."""

    spec: MuscleSpec
    origin_joint: int  # index into the skeleton's joint order
    insertion_joint: int
    stored_preview: StoredPreview | None = None
    stored_pose_table: StoredPoseTable | None = None


class Rig:
    """A read-only view of one skeleton's arm on a stage: joints, muscles, skins, time queries.

    usdarm.binding.bind(rig) adds the bind-time data (rest shapes, weights, muscle binding)
    as a new BoundRig, which usdarm.evaluate.Evaluator evaluates.
    """

    def __init__(self, stage: Usd.Stage, *, file: str | None = None, skeleton: str | None = None):
        self.stage = stage
        self.file = file
        self._cache = UsdSkel.Cache()
        self.skel_root, self.skeleton = self._find_skeleton(skeleton)
        # Validate before UsdSkel's cache reads the skeleton: it prints warnings of its own on stderr.
        self.joints: list[str] = [str(j) for j in (UsdSkel.Skeleton(self.skeleton).GetJointsAttr().Get() or [])]
        self._validate_skeleton()
        self._validate_influence_sizes()
        self._cache.Populate(UsdSkel.Root(self.skel_root), Usd.PrimDefaultPredicate)
        self.skel_query = self._cache.GetSkelQuery(UsdSkel.Skeleton(self.skeleton))
        if not self.skel_query:
            raise self._error(self.skeleton, "skel:joints", "does not make a valid Skeleton")
        self.joints = [str(j) for j in self.skel_query.GetJointOrder()]
        topology = self.skel_query.GetTopology()
        self.parents = np.array([topology.GetParent(i) for i in range(len(self.joints))], dtype=np.int64)
        self.bind_transforms = _np_matrices(self.skel_query.GetJointWorldBindTransforms())
        self.skeleton_settings = authoring.read_skeleton_settings(self.skeleton)
        self._validate_skeleton_settings()
        self.anim_query = self.skel_query.GetAnimQuery()
        self.muscles: list[Muscle] = self._read_muscles()
        self.activations = activation.MuscleActivations([self.stage.GetPrimAtPath(m.spec.path) for m in self.muscles])
        self.skins: list[Skin] = self._read_skins()
        # Muscle previews live under the SkelRoot: skeleton space -> SkelRoot space.
        rest_xforms = UsdGeom.XformCache(Usd.TimeCode.EarliestTime())
        self.skel_to_root = _np_matrix(rest_xforms.GetLocalToWorldTransform(self.skeleton)) @ np.linalg.inv(
            _np_matrix(rest_xforms.GetLocalToWorldTransform(self.skel_root))
        )

    # ------------------------------------------------------------------ time

    def skinning_transforms(self, time: float) -> np.ndarray:
        """(J, 4, 4) inverse(bind) * joint skel-space transform at ``time``, skeleton joint order."""
        return _np_matrices(self.skel_query.ComputeSkinningTransforms(Usd.TimeCode(time)))

    def muscle_activations(self, time: float) -> np.ndarray:
        """(M,) arm:activation of each muscle at ``time``, in [0, 1], rig muscle order (0: relaxed)."""
        return self.activations.at(time)

    def joint_skel_transforms(self, time: float) -> np.ndarray:
        """(J, 4, 4) joint transforms in skeleton space at ``time``."""
        return _np_matrices(self.skel_query.ComputeJointSkelTransforms(Usd.TimeCode(time)))

    def animation_times(self) -> list[float]:
        """Authored time samples of the skeleton's animation, joint transforms and blend-shape
        weights (empty when static)."""
        if not self.anim_query:
            return []
        times = set(self.anim_query.GetJointTransformTimeSamples())
        times.update(self.anim_query.GetBlendShapeWeightTimeSamples())
        return sorted(float(t) for t in times)

    def time_codes(self, start: float | None = None, end: float | None = None) -> list[float]:
        """Times to evaluate in [start, end]: the union of authored samples and whole frames.

        The range defaults to the stage's start/end time codes (or the
        animation's samples when those are unauthored).
        """
        samples = self.animation_times()
        asked = (start, end)
        if start is None:
            start = self.stage.GetStartTimeCode() if self.stage.HasAuthoredTimeCodeRange() else (min(samples) if samples else 0.0)
        if end is None:
            end = self.stage.GetEndTimeCode() if self.stage.HasAuthoredTimeCodeRange() else (max(samples) if samples else start)
        if not (math.isfinite(start) and math.isfinite(end)) or end < start:
            raise UsdArmError("", "", f"the time range [{start:g}, {end:g}] is empty (start after end)", file=self.file)
        self._warn_outside_animation(asked, start, end, samples)
        times = {float(t) for t in samples if start <= t <= end}
        times.update(float(f) for f in range(math.ceil(start), math.floor(end) + 1))
        if not times:
            times = {float(start)}
        return sorted(times)

    def animation_range(self, samples: list[float] | None = None) -> tuple[float, float] | None:
        """(first, last) time the skeleton moves over: its animation's samples, else the stage's range."""
        samples = self.animation_times() if samples is None else samples
        if len(samples) > 1:
            return min(samples), max(samples)
        if self.stage.HasAuthoredTimeCodeRange():
            return self.stage.GetStartTimeCode(), self.stage.GetEndTimeCode()
        return None

    def _warn_outside_animation(self, asked, start: float, end: float, samples: list[float]) -> None:
        """One warning line when a requested range reaches past the animation (those frames hold a pose)."""
        span = self.animation_range(samples)
        if span is None or asked == (None, None) or (start >= span[0] and end <= span[1]):
            return
        first, last = span
        if end < first or start > last:
            held = f"every frame holds the pose at {number(first if end < first else last)}"
        else:
            held = "frames outside it hold the first or last pose"
        log.warning("%srange %s-%s lies outside the animation (%s-%s): %s",
                    f"{self.file}: " if self.file else "", number(start), number(end), number(first),
                    number(last), held)

    # ------------------------------------------------------------------ reading

    def _error(self, prim, attribute: str, message: str) -> UsdArmError:
        return UsdArmError(str(prim.GetPath()) if hasattr(prim, "GetPath") else str(prim), attribute, message, file=self.file)

    def _find_skeleton(self, wanted: str | None):
        skeletons = [p for p in self.stage.Traverse() if p.IsA(UsdSkel.Skeleton)]
        if wanted:
            skeletons = [p for p in skeletons if str(p.GetPath()) == wanted]
        if not skeletons:
            for prim in self.stage.Traverse():  # name a skin whose skeleton is gone, where there is one
                rel = prim.GetRelationship("skel:skeleton")
                targets = rel.GetForwardedTargets() if rel else []
                target = self.stage.GetPrimAtPath(targets[0]) if targets else None
                if targets and not (target and target.IsA(UsdSkel.Skeleton)):
                    raise self._error(prim, "skel:skeleton", f"targets {targets[0]}, which is not a Skeleton on the stage")
            raise UsdArmError("", "", "has no UsdSkel Skeleton" if not wanted else f"has no Skeleton at {wanted}", file=self.file)
        skeleton = skeletons[0]
        root = skeleton.GetParent()
        while root and not root.IsA(UsdSkel.Root):
            root = root.GetParent()
        if not root or root.IsPseudoRoot():
            raise self._error(skeleton, "", "is not under a SkelRoot")
        return root, skeleton

    def _validate_skeleton(self) -> None:
        skel = UsdSkel.Skeleton(self.skeleton)
        n = len(self.joints)
        if n == 0:
            raise self._error(self.skeleton, "skel:joints", "is empty")
        binds = skel.GetBindTransformsAttr().Get()
        if binds is None or len(binds) != n:
            raise self._error(
                self.skeleton, "bindTransforms", f"has {0 if binds is None else len(binds)} matrices for {n} joints"
            )
        if not np.all(np.isfinite(_np_matrices(binds))):
            raise self._error(self.skeleton, "bindTransforms", "holds a value that is not finite")
        rest = skel.GetRestTransformsAttr().Get()
        if rest is not None and len(rest) not in (0, n):
            raise self._error(self.skeleton, "restTransforms", f"has {len(rest)} matrices for {n} joints")
        if rest is not None and len(rest) and not np.all(np.isfinite(_np_matrices(rest))):
            raise self._error(self.skeleton, "restTransforms", "holds a value that is not finite")
        binding = UsdSkel.BindingAPI(self.skeleton)
        anim_targets = binding.GetAnimationSourceRel().GetForwardedTargets() if binding.GetAnimationSourceRel() else []
        if anim_targets:
            anim_prim = self.stage.GetPrimAtPath(anim_targets[0])
            if not anim_prim or not anim_prim.IsA(UsdSkel.Animation):
                raise self._error(self.skeleton, "skel:animationSource", f"targets {anim_targets[0]}, which is not a SkelAnimation")
            self._validate_animation(UsdSkel.Animation(anim_prim))

    def _validate_influence_sizes(self) -> None:
        """jointIndices and jointWeights agree on influences per point (UsdSkel's cache warns on stderr else)."""
        for prim in Usd.PrimRange(self.skel_root):
            api = UsdSkel.BindingAPI(prim)
            indices_pv, weights_pv = api.GetJointIndicesPrimvar(), api.GetJointWeightsPrimvar()
            if not (indices_pv and indices_pv.HasAuthoredValue() and weights_pv and weights_pv.HasAuthoredValue()):
                continue
            if weights_pv.GetElementSize() != indices_pv.GetElementSize():
                raise self._error(prim, "primvars:skel:jointWeights",
                                  f"has elementSize {weights_pv.GetElementSize()}; primvars:skel:jointIndices "
                                  f"has {indices_pv.GetElementSize()}")

    def _validate_animation(self, anim: UsdSkel.Animation) -> None:
        prim = anim.GetPrim()
        joints = anim.GetJointsAttr().Get() or []
        for name, attr in (("translations", anim.GetTranslationsAttr()), ("rotations", anim.GetRotationsAttr()),
                           ("scales", anim.GetScalesAttr())):
            times = attr.GetTimeSamples() or ([Usd.TimeCode.Default()] if attr.HasAuthoredValue() else [])
            for t in times:
                value = attr.Get(t)
                if value is None:
                    continue
                if len(value) != len(joints):
                    raise self._error(prim, name, f"has {len(value)} values for {len(joints)} joints at time {t}")
                if not np.all(np.isfinite(np.array(value, dtype=np.float64))):
                    raise self._error(prim, name, f"holds a value that is not finite at time {t}")

    def _validate_skeleton_settings(self) -> None:
        settings = self.skeleton_settings
        for role, joint in settings.roles.items():
            if joint and joint not in self.joints:
                raise self._error(self.skeleton, tokens.ROLE_ATTRIBUTES[role], f"names {joint!r}, which is not in skel:joints")
        offsets = settings.binding_offsets
        if offsets.size not in (0, len(self.joints)):
            raise self._error(self.skeleton, tokens.BINDING_OFFSETS, f"has {offsets.size} values for {len(self.joints)} joints")
        if not np.all(np.isfinite(offsets)):
            raise self._error(self.skeleton, tokens.BINDING_OFFSETS, "holds a value that is not finite")
        if offsets.size == 0:
            settings.binding_offsets = np.zeros(len(self.joints))
        extent = self.skeleton_extent()
        if extent > 0 and np.any(settings.binding_offsets <= -extent):
            joint = int(np.argmin(settings.binding_offsets))
            raise self._error(
                self.skeleton, tokens.BINDING_OFFSETS,
                f"is {number(settings.binding_offsets[joint])} for {self.joints[joint]!r}, at or below minus the "
                f"skeleton's extent ({number(extent)}): the face-to-joint distance turns negative and that joint "
                f"takes every face")

    def _read_muscles(self) -> list[Muscle]:
        muscles = []
        for prim in authoring.find_muscles(self.stage, str(self.skel_root.GetPath())):
            spec = authoring.read_muscle(prim)
            if spec.skeleton and spec.skeleton != str(self.skeleton.GetPath()):
                continue  # belongs to another skeleton
            findings = authoring.muscle_findings(spec, self.joints)
            errors = [f for f in findings + activation.activation_findings(prim) if f.severity == ERROR]
            if errors:
                raise UsdArmError.from_finding(errors[0], file=self.file)
            muscle = Muscle(spec=spec, origin_joint=self.joints.index(spec.origin_joint),
                            insertion_joint=self.joints.index(spec.insertion_joint),
                            stored_preview=read_stored_preview(prim),
                            stored_pose_table=read_stored_pose_table(prim))
            self._validate_muscle_fits(prim, muscle)
            muscles.append(muscle)
        return muscles

    def skeleton_extent(self) -> float:
        """Diagonal of the bounding box of the joints' bind positions (stage units; 0 for one joint)."""
        positions = self.bind_transforms[:, 3, :3]
        return float(np.linalg.norm(positions.max(axis=0) - positions.min(axis=0)))

    def _on_one_chain(self, a: int, b: int) -> bool:
        """True when joint ``a`` is ``b`` or an ancestor of it, or the other way round."""
        for low, high in ((a, b), (b, a)):
            joint = low
            while joint >= 0:
                if joint == high:
                    return True
                joint = int(self.parents[joint])
        return False

    def _validate_muscle_fits(self, prim: Usd.Prim, muscle: Muscle) -> None:
        """A muscle spans one chain of the skeleton and its sizes fit inside the skeleton's extent."""
        spec = muscle.spec
        if not self._on_one_chain(muscle.origin_joint, muscle.insertion_joint):
            raise self._error(prim, tokens.INSERTION_JOINT,
                              f"names {spec.insertion_joint!r}, which is not on one chain with arm:originJoint "
                              f"{spec.origin_joint!r} (neither is an ancestor of the other)")
        extent = self.skeleton_extent()
        sizes = [(tokens.AXES, spec.axes), (tokens.RADII, spec.radii), (tokens.VERTEX_RADII, spec.vertex_radii)]
        for attribute, values in sizes:
            if values is None or np.size(values) == 0:
                continue
            largest = float(np.max(np.abs(np.asarray(values, dtype=np.float64))))
            if largest > FLOAT32_SQUARE_LIMIT:
                raise self._error(prim, attribute, f"holds {number(largest)}, whose square overflows float32")
            if extent > 0 and largest > extent:
                raise self._error(prim, attribute, f"holds {number(largest)}, larger than the skeleton's whole "
                                                   f"extent ({number(extent)}): the muscle cannot fit the body")
        for attribute, values in ((tokens.ORIGIN_POINT, spec.origin_point), (tokens.INSERTION_POINT, spec.insertion_point),
                                  (tokens.POINTS, spec.points)):
            if values is not None and np.size(values) and np.max(np.abs(np.asarray(values, dtype=np.float64))) > FLOAT32_SQUARE_LIMIT:
                raise self._error(prim, attribute, "holds a coordinate whose square overflows float32")

    def muscle_index(self, path: str) -> int:
        for i, m in enumerate(self.muscles):
            if m.spec.path == path:
                return i
        raise KeyError(path)

    def _skinned_meshes(self) -> list[Usd.Prim]:
        """Meshes under the SkelRoot bound to this skeleton (by UsdSkel's inherited binding)."""
        found = []
        skel_path = self.skeleton.GetPath()
        for prim in Usd.PrimRange(self.skel_root):
            if not prim.IsA(UsdGeom.Mesh):
                continue
            if tokens.MUSCLE_PREVIEW_API in prim.GetAppliedSchemas():
                continue
            query = self._cache.GetSkinningQuery(prim)
            if query and query.HasJointInfluences() and query.IsRigidlyDeformed():
                continue  # rigidly skinned (constant influences): the bake writes UsdSkel's transform (other_prims.py)
            bound = UsdSkel.BindingAPI(prim).GetInheritedSkeleton()
            if bound and bound.GetPrim().GetPath() == skel_path:
                found.append(prim)
        return found

    def _read_skins(self) -> list[Skin]:
        skins = []
        xform_cache = UsdGeom.XformCache(Usd.TimeCode.EarliestTime())
        skel_l2w = _np_matrix(xform_cache.GetLocalToWorldTransform(self.skeleton))
        for prim in self._skinned_meshes():
            skins.append(self._read_skin(prim, skel_l2w, xform_cache))
        if not skins:
            raise self._error(self.skel_root, "", f"has no mesh bound to {self.skeleton.GetPath()} (skel:skeleton)")
        return skins

    def _read_skin(self, prim: Usd.Prim, skel_l2w: np.ndarray, xform_cache) -> Skin:
        mesh = UsdGeom.Mesh(prim)
        path = str(prim.GetPath())
        points = mesh.GetPointsAttr().Get(Usd.TimeCode.Default())
        if points is None or len(points) == 0:
            raise self._error(prim, "points", "is empty")
        points = np.array(points, dtype=np.float64).reshape(-1, 3)
        if not np.all(np.isfinite(points)):
            bad = int(np.flatnonzero(~np.all(np.isfinite(points), axis=1))[0])
            raise self._error(prim, "points", f"point {bad} is not finite")
        # counts as USD stores them (int32: the kernels widen them as they need; 3.7 MB less
        # at 980k faces); the indices as int64, which the kernels take as they are (a triangle
        # mesh's are its triangles: triangulate_faces gives a view of them)
        counts = np.array(mesh.GetFaceVertexCountsAttr().Get() or [], dtype=np.int32)
        indices = np.array(mesh.GetFaceVertexIndicesAttr().Get() or [], dtype=np.int64)
        if counts.size == 0:
            raise self._error(prim, "faceVertexCounts", "is empty")
        if np.any(counts < 3):
            raise self._error(prim, "faceVertexCounts", "has a face with fewer than 3 vertices")
        if int(counts.sum()) != indices.size:
            raise self._error(prim, "faceVertexIndices", f"has {indices.size} indices; faceVertexCounts sums to {int(counts.sum())}")
        if indices.min() < 0 or indices.max() >= len(points):
            raise self._error(prim, "faceVertexIndices", f"holds indices outside [0, {len(points)})")

        binding_api = UsdSkel.BindingAPI(prim)
        geom_bind_attr = binding_api.GetGeomBindTransformAttr()
        geom_bind = _np_matrix(geom_bind_attr.Get()) if geom_bind_attr and geom_bind_attr.HasAuthoredValue() else np.eye(4)
        if not np.all(np.isfinite(geom_bind)):
            raise self._error(prim, "primvars:skel:geomBindTransform", "holds a value that is not finite")
        joints_attr = binding_api.GetJointsAttr()
        skin_joints = [str(j) for j in joints_attr.Get()] if joints_attr and joints_attr.HasAuthoredValue() else list(self.joints)
        mapper = []
        for j in skin_joints:
            if j not in self.joints:
                raise self._error(prim, "skel:joints", f"names {j!r}, which is not a joint of {self.skeleton.GetPath()}")
            mapper.append(self.joints.index(j))
        bind_points = points @ geom_bind[:3, :3] + geom_bind[3, :3]
        if np.array_equal(bind_points.view(np.int64), points.view(np.int64)):
            # an identity geomBindTransform: one array for both, bit for bit the same values (a
            # bake holds it all through: 11 MB at 490k vertices)
            bind_points = points

        settings = authoring.read_skin_settings(prim) if authoring.has_skin_api(prim) else None
        muscle_ids = []
        if settings is not None:
            targets = settings.muscles or [m.spec.path for m in self.muscles]
            for target in targets:
                try:
                    muscle_ids.append(self.muscle_index(target))
                except KeyError:
                    raise self._error(prim, tokens.MUSCLES, f"targets {target}, which is not a muscle of this skeleton")
            if not (0.0 < settings.alpha < 1.0):
                raise self._error(prim, tokens.ALPHA, f"is {number(settings.alpha)}; it must lie in (0, 1)")
            if not (0.0 <= settings.blend_band <= settings.alpha):
                raise self._error(prim, tokens.BLEND_BAND, f"is {number(settings.blend_band)}; it must lie in [0, arm:alpha]")
            if settings.relax_iterations < 0:
                raise self._error(prim, tokens.RELAX_ITERATIONS, f"is {settings.relax_iterations}; it must be >= 0")
            if settings.slide_iterations < 0:
                raise self._error(prim, tokens.SLIDE_ITERATIONS, f"is {settings.slide_iterations}; it must be >= 0")
            if not (np.isfinite(settings.slide_fold_limit) and 0.0 < settings.slide_fold_limit <= 180.0):
                raise self._error(prim, tokens.SLIDE_FOLD_LIMIT,
                                  f"is {number(settings.slide_fold_limit)}; it must lie in (0, 180] degrees")
            release = settings.slide_fold_release
            if not (np.isfinite(release) and (release == 0.0 or release > SLIDE_BAND)):
                raise self._error(prim, tokens.SLIDE_FOLD_RELEASE,
                                  f"is {number(release)}; it must be 0 (never) or above {SLIDE_BAND}, "
                                  "sliding's band")
            if not (np.isfinite(settings.elbow_contact_fold_limit) and 0.0 < settings.elbow_contact_fold_limit <= 180.0):
                raise self._error(prim, tokens.ELBOW_CONTACT_FOLD_LIMIT,
                                  f"is {number(settings.elbow_contact_fold_limit)}; it must lie in (0, 180] degrees")
            if settings.local_deformation not in tokens.LOCAL_DEFORMATIONS:
                raise self._error(prim, tokens.LOCAL_DEFORMATION, f"is {settings.local_deformation!r}")
            if settings.projection_target not in tokens.PROJECTION_TARGETS:
                raise self._error(prim, tokens.PROJECTION_TARGET, f"is {settings.projection_target!r}")
            if settings.slide_fold_region not in tokens.SLIDE_FOLD_REGIONS:
                raise self._error(prim, tokens.SLIDE_FOLD_REGION,
                                  f"is {settings.slide_fold_region!r}; allowed: {', '.join(tokens.SLIDE_FOLD_REGIONS)}")
            if settings.elbow_contact not in tokens.ELBOW_CONTACTS:
                raise self._error(prim, tokens.ELBOW_CONTACT,
                                  f"is {settings.elbow_contact!r}; allowed: {', '.join(tokens.ELBOW_CONTACTS)}")
            if settings.muscle_containment not in tokens.MUSCLE_CONTAINMENTS:
                raise self._error(prim, tokens.MUSCLE_CONTAINMENT,
                                  f"is {settings.muscle_containment!r}; allowed: {', '.join(tokens.MUSCLE_CONTAINMENTS)}")
            if settings.limb_hold not in tokens.LIMB_HOLDS:
                raise self._error(prim, tokens.LIMB_HOLD,
                                  f"is {settings.limb_hold!r}; allowed: {', '.join(tokens.LIMB_HOLDS)}")
            if not (np.isfinite(settings.tissue_stiffness_length) and settings.tissue_stiffness_length > 0.0):
                raise self._error(prim, tokens.TISSUE_STIFFNESS_LENGTH,
                                  f"is {number(settings.tissue_stiffness_length)}; it must be > 0")
            if not (np.isfinite(settings.muscle_reach) and settings.muscle_reach >= 0.0):
                raise self._error(prim, tokens.MUSCLE_REACH, f"is {number(settings.muscle_reach)}; it must be >= 0")

        normals_attr = mesh.GetNormalsAttr()
        has_normals = bool(normals_attr and normals_attr.HasAuthoredValue())
        mesh_l2w = _np_matrix(xform_cache.GetLocalToWorldTransform(prim))
        skin = Skin(
            path=path,
            points=points,
            bind_points=bind_points,
            face_vertex_counts=counts,
            face_vertex_indices=indices,
            geom_bind=geom_bind,
            joint_order=skin_joints,
            joint_mapper=np.array(mapper, dtype=np.int64),
            settings=settings,
            muscle_ids=muscle_ids,
            has_normals=has_normals,
            normals_interpolation=str(mesh.GetNormalsInterpolation()) if has_normals else "",
            skel_to_local=skel_l2w @ np.linalg.inv(mesh_l2w),
        )
        skin.authored = self._read_binding(prim, skin)
        skin.eligibility = self._read_eligibility(prim, skin)
        skin.tissue_thickness = self._read_tissue_thickness(prim, skin)
        return skin

    def _read_eligibility(self, prim: Usd.Prim, skin: Skin) -> np.ndarray | None:
        pv = UsdGeom.PrimvarsAPI(prim).GetPrimvar(tokens.PV_MUSCLE_ELIGIBILITY)
        if skin.settings is None or not pv or not pv.HasAuthoredValue():
            return None
        values = np.array(pv.Get(), dtype=np.float64)
        count = len(skin.muscle_ids)
        if values.size != count * len(skin.points) or not np.all(np.isfinite(values)):
            raise self._error(prim, f"primvars:{tokens.PV_MUSCLE_ELIGIBILITY}",
                              f"needs {count} finite values per point ({count * len(skin.points)}), has {values.size}")
        return values.reshape(len(skin.points), count).T.copy()

    def _read_tissue_thickness(self, prim: Usd.Prim, skin: Skin) -> np.ndarray | None:
        """(n,) float64 primvars:arm:tissueThickness of an ArmSkinAPI skin, or None where unauthored."""
        pv = UsdGeom.PrimvarsAPI(prim).GetPrimvar(tokens.PV_TISSUE_THICKNESS)
        if skin.settings is None or not pv or not pv.HasAuthoredValue():
            return None
        name = f"primvars:{tokens.PV_TISSUE_THICKNESS}"
        values = np.array(pv.Get(), dtype=np.float64).reshape(-1)
        if values.size != len(skin.points):
            raise self._error(prim, name, f"has {values.size} values for {len(skin.points)} points")
        if not np.all(np.isfinite(values)):
            raise self._error(prim, name, f"holds a value that is not finite (point {int(np.flatnonzero(~np.isfinite(values))[0])})")
        if values.min() < 0:
            vertex = int(np.flatnonzero(values < 0)[0])
            raise self._error(prim, name, f"is {number(values[vertex])} at point {vertex}; a thickness must be >= 0")
        return values

    def _read_binding(self, prim: Usd.Prim, skin: Skin) -> SkinBinding | None:
        """The bindings the stage authors (None: no UsdSkel weights); usdarm.binding computes the rest."""
        n = len(skin.points)
        api = UsdSkel.BindingAPI(prim)
        indices_pv, weights_pv = api.GetJointIndicesPrimvar(), api.GetJointWeightsPrimvar()
        binding = None
        if indices_pv and indices_pv.HasAuthoredValue() and weights_pv and weights_pv.HasAuthoredValue():
            raw_i = np.array(indices_pv.Get(), dtype=np.int32)
            raw_w = np.array(weights_pv.Get(), dtype=np.float32)
            k = indices_pv.GetElementSize()
            if weights_pv.GetInterpolation() == UsdGeom.Tokens.constant:
                raise self._error(prim, "primvars:skel:jointWeights", "constant (rigid) influences are not supported; use vertex interpolation")
            if raw_i.size != n * k or raw_w.size != raw_i.size:
                raise self._error(
                    prim, "primvars:skel:jointWeights" if raw_i.size == n * k else "primvars:skel:jointIndices",
                    f"has {raw_w.size if raw_i.size == n * k else raw_i.size} values for {n} points x {k} influences",
                )
            if raw_i.min() < 0 or raw_i.max() >= len(skin.joint_order):
                raise self._error(prim, "primvars:skel:jointIndices", f"holds indices outside [0, {len(skin.joint_order)})")
            if not np.all(np.isfinite(raw_w)):
                raise self._error(prim, "primvars:skel:jointWeights", "holds a value that is not finite")
            if raw_w.min() < 0:
                vertex = int(np.flatnonzero(raw_w < 0)[0]) // k
                raise self._error(prim, "primvars:skel:jointWeights",
                                  f"holds a negative weight ({number(raw_w.min())}, point {vertex})")
            sums = raw_w.reshape(n, k).astype(np.float64).sum(axis=1)
            off = np.abs(sums - 1.0) > WEIGHT_SUM_TOLERANCE
            if np.any(off):
                vertex = int(np.flatnonzero(off)[0])
                raise self._error(prim, "primvars:skel:jointWeights",
                                  f"weights of point {vertex} sum to {number(sums[vertex])}; each point's weights "
                                  f"must sum to 1 within {WEIGHT_SUM_TOLERANCE:g}")
            binding = SkinBinding(joint_indices=raw_i.reshape(n, k), joint_weights=raw_w.reshape(n, k))
        if skin.settings is None:
            return binding
        pvapi = UsdGeom.PrimvarsAPI(prim)
        values = {}
        for name in tokens.SKIN_PRIMVARS:
            pv = pvapi.GetPrimvar(name)
            values[name] = pv.Get() if pv and pv.HasAuthoredValue() else None
        if all(v is not None for v in values.values()):
            if binding is None:
                raise self._error(prim, "primvars:skel:jointIndices", "is missing while the arm:* muscle binding is authored; run `usdarm bind --rebind`")
            arrays = {
                tokens.PV_MUSCLE_INDEX: np.array(values[tokens.PV_MUSCLE_INDEX], dtype=np.int32),
                tokens.PV_MUSCLE_ELEMENT: np.array(values[tokens.PV_MUSCLE_ELEMENT], dtype=np.int32),
                tokens.PV_MUSCLE_COORDS: np.array(values[tokens.PV_MUSCLE_COORDS], dtype=np.float32).reshape(-1, 3),
                tokens.PV_REST_FIELD: np.array(values[tokens.PV_REST_FIELD], dtype=np.float32),
                tokens.PV_LOCAL_WEIGHT: np.array(values[tokens.PV_LOCAL_WEIGHT], dtype=np.float32),
            }
            for name, array in arrays.items():
                if len(array) != n:
                    raise self._error(prim, f"primvars:{name}", f"has {len(array)} values for {n} points")
                if not np.all(np.isfinite(array)):
                    raise self._error(prim, f"primvars:{name}", "holds a value that is not finite")
            index = arrays[tokens.PV_MUSCLE_INDEX]
            if index.max(initial=-1) >= len(skin.muscle_ids) or index.min(initial=-1) < -1:
                raise self._error(prim, f"primvars:{tokens.PV_MUSCLE_INDEX}", f"holds indices outside [-1, {len(skin.muscle_ids)})")
            binding = SkinBinding(binding.joint_indices, binding.joint_weights, MuscleBinding(
                muscle_index=index,
                muscle_element=arrays[tokens.PV_MUSCLE_ELEMENT],
                muscle_coords=arrays[tokens.PV_MUSCLE_COORDS],
                rest_field=arrays[tokens.PV_REST_FIELD],
                local_weight=arrays[tokens.PV_LOCAL_WEIGHT],
            ))
        return binding


def open_stage(path: str | Path) -> Usd.Stage:
    """Open a layer for reading, turning every failure into one UsdArmError line."""
    path = Path(path)
    if not path.exists():
        raise UsdArmError("", "", "does not exist", file=str(path))
    if path.is_dir():
        raise UsdArmError("", "", "is a directory, not a USD layer", file=str(path))
    try:
        if Sdf.Layer.FindOrOpen(str(path)) is None:
            raise UsdArmError("", "", "cannot be read as a USD layer", file=str(path))
        stage = Usd.Stage.Open(str(path), Usd.Stage.LoadAll)
    except UsdArmError:
        raise
    except Exception as exc:  # pxr raises Tf.ErrorException with multi-line text
        text = str(exc).strip()
        # "Error in 'pxr::Function' at line N in file F : 'message'": keep the message, on one line.
        quoted = re.search(r" : '(.*)'\s*$", text, re.DOTALL)
        detail = " ".join((quoted.group(1) if quoted else text).split())
        raise UsdArmError("", "", f"cannot be read as a USD layer ({detail[:200]})", file=str(path)) from None
    if stage is None:
        raise UsdArmError("", "", "cannot be read as a USD layer", file=str(path))
    return stage


def layer_stack_paths(stage: Usd.Stage) -> list[Path]:
    """Every file of the stage's root layer stack and references (for refusing to overwrite an input)."""
    paths = []
    for layer in stage.GetUsedLayers():
        if layer.realPath:
            paths.append(Path(layer.realPath).resolve())
    return paths
