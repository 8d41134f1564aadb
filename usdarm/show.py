"""What to show: a stage (baked or not) at a time -> render scenes; the `usdarm render` command.

render.py knows how to draw arrays; this module knows where the arrays come
from (scene_from_stage: the stage's meshes and skeletons as stored;
scene_from_frame: an evaluated frame of a bound rig). A baked stage is read as stored (its points are final). An unbaked rig
is bound and evaluated here (nothing is written), so `usdarm render` shows the
same picture before and after a bake.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from pxr import Sdf, Usd, UsdGeom, UsdSkel

from . import binding, tokens
from .errors import UsdArmError, number
from .evaluate import Evaluator, FrameResult, preview_topology
from .rig import Rig, open_stage

if TYPE_CHECKING:  # render imports pyvista: only when something is drawn
    from . import render

log = logging.getLogger("usdarm")

IMAGE_SUFFIXES = (".png",)
ANIMATION_SUFFIXES = (".gif", ".mp4")


def is_unbaked_rig(stage: Usd.Stage) -> bool:
    """True when a SkelRoot with an active Skeleton is there (a bake deactivates its Skeletons)."""
    return any(p.IsA(UsdSkel.Root) for p in stage.Traverse()) and any(p.IsA(UsdSkel.Skeleton) for p in stage.Traverse())


def _up_axis(stage: Usd.Stage) -> str:
    return "Z" if UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.z else "Y"


def _transform(points: np.ndarray, matrix: np.ndarray) -> np.ndarray:
    return points @ matrix[:3, :3] + matrix[3, :3]


def scene_from_frame(bound: binding.BoundRig, frame: FrameResult, *, title: str | None = None, skins=True):
    """A RenderScene from an evaluated frame of ``bound`` (skins in their own space, previews, bones)."""
    from . import render

    rig = bound.rig
    meshes = []
    if skins:
        xform_cache = UsdGeom.XformCache(Usd.TimeCode(frame.time))
        for skin, points in zip(rig.skins, frame.skin_points):
            to_world = np.array(xform_cache.GetLocalToWorldTransform(rig.stage.GetPrimAtPath(skin.path)))
            meshes.append(
                render.SceneMesh.from_usd(Path(skin.path).name, _transform(points, to_world),
                                          skin.face_vertex_counts, skin.face_vertex_indices, role="skin")
            )
    root_to_world = np.array(UsdGeom.XformCache(Usd.TimeCode(frame.time)).GetLocalToWorldTransform(rig.skel_root))
    for muscle, points in zip(bound.muscles, frame.muscle_points):
        counts, indices = preview_topology(muscle)
        meshes.append(render.SceneMesh.from_usd(muscle.spec.name, _transform(points, root_to_world), counts, indices,
                                                role="muscle"))
    skel_to_world = rig.skel_to_root @ root_to_world
    joints = _transform(rig.joint_skel_transforms(frame.time)[:, 3, :3], skel_to_world)
    bones = [(joints[p], joints[j]) for j, p in enumerate(rig.parents) if p >= 0]
    return render.RenderScene(meshes=meshes, bones=bones, joints=joints, up_axis=_up_axis(rig.stage), title=title)


def scene_from_stage(
    stage: Usd.Stage,
    time=Usd.TimeCode.Default(),
    *,
    skin_roles: Mapping[str, str] | None = None,
    include_skeletons: bool = True,
    title: str | None = None,
    skeleton_stage: Usd.Stage | None = None,
) -> render.RenderScene:
    """The RenderScene of a plain or baked stage at ``time``.

    Meshes: every visible UsdGeom.Mesh (computed visibility at ``time``, purpose
    not "guide"), points and topology read at ``time`` and moved to world space
    with UsdGeom.XformCache(time). Points are read as authored, so skinning is
    seen only on baked stages. A mesh with ArmMusclePreviewAPI is a "muscle"
    named after the muscle its ``arm:muscle`` relationship targets (else the prim
    name); any other mesh takes its role from ``skin_roles`` (keyed on prim path,
    then prim name: e.g. ``{"/Arm/Humerus": "bone"}``), default "skin", and is
    named by its prim name.

    Bones: for every UsdSkel.Skeleton (also under a baked stage's SkelRoot that
    was retyped to Xform), the joints' world positions at ``time`` and a segment
    from each joint to its parent. ``skeleton_stage`` (default ``stage``) is where
    the skeletons are read: a bake deactivates its Skeleton, and
    :func:`skeletons_of_bake` gives a view of the bake with them active again.
    """
    from . import render

    time = time if isinstance(time, Usd.TimeCode) else Usd.TimeCode(float(time))
    skin_roles = dict(skin_roles or {})
    for key, role in skin_roles.items():
        if role not in render.ROLES:
            raise UsdArmError(key, "", f"role must be one of {render.ROLES}, got {role!r}")
    xform_cache = UsdGeom.XformCache(time)
    skel_cache = UsdSkel.Cache()
    meshes: list[render.SceneMesh] = []
    bones: list[tuple[np.ndarray, np.ndarray]] = []
    joints: list[np.ndarray] = []
    for prim in stage.Traverse(Usd.TraverseInstanceProxies(Usd.PrimDefaultPredicate)):
        if prim.IsA(UsdGeom.Mesh):
            mesh = _scene_mesh(prim, time, xform_cache, skin_roles)
            if mesh is not None:
                meshes.append(mesh)
    skeleton_stage = stage if skeleton_stage is None else skeleton_stage
    bone_xforms = xform_cache if skeleton_stage is stage else UsdGeom.XformCache(time)
    for prim in skeleton_stage.Traverse(Usd.TraverseInstanceProxies(Usd.PrimDefaultPredicate)):
        if include_skeletons and prim.IsA(UsdSkel.Skeleton):
            skeleton_query = skel_cache.GetSkelQuery(UsdSkel.Skeleton(prim))
            if not skeleton_query:
                continue
            world = skeleton_query.ComputeJointWorldTransforms(bone_xforms)
            if not len(world):
                log.warning("%s: no joint transforms at time %s; skeleton not drawn", prim.GetPath(), time)
                continue
            positions = np.array([np.array(matrix)[3, :3] for matrix in world], dtype=np.float64)
            parents = list(skeleton_query.GetTopology().GetParentIndices())
            joints.append(positions)
            bones.extend((positions[parent], positions[child]) for child, parent in enumerate(parents) if parent >= 0)
    up_axis = str(UsdGeom.GetStageUpAxis(stage))
    return render.RenderScene(
        meshes=meshes,
        bones=bones,
        joints=np.concatenate(joints) if joints else np.zeros((0, 3)),
        up_axis=up_axis,
        title=title,
    )


def _scene_mesh(prim: Usd.Prim, time: Usd.TimeCode, xform_cache, skin_roles: Mapping[str, str]) -> render.SceneMesh | None:
    imageable = UsdGeom.Imageable(prim)
    if imageable.ComputeVisibility(time) == UsdGeom.Tokens.invisible:
        return None
    if imageable.ComputePurpose() == UsdGeom.Tokens.guide:
        return None
    usd_mesh = UsdGeom.Mesh(prim)
    points = usd_mesh.GetPointsAttr().Get(time)
    counts = usd_mesh.GetFaceVertexCountsAttr().Get(time)
    indices = usd_mesh.GetFaceVertexIndicesAttr().Get(time)
    path = str(prim.GetPath())
    if points is None or counts is None or indices is None or not len(points) or not len(counts):
        log.debug("%s: no points or faces at time %s; not drawn", path, time)
        return None
    points = np.array(points, dtype=np.float64).reshape(-1, 3)
    points = _transform(points, np.array(xform_cache.GetLocalToWorldTransform(prim), dtype=np.float64).reshape(4, 4))
    name = prim.GetName()
    if tokens.MUSCLE_PREVIEW_API in prim.GetAppliedSchemas():
        role = "muscle"
        relationship = prim.GetRelationship(tokens.PREVIEW_MUSCLE)
        targets = relationship.GetForwardedTargets() if relationship else []
        if targets:
            name = targets[0].name
    else:
        role = skin_roles.get(path, skin_roles.get(name, "skin"))
    from . import render

    try:
        faces = render.faces_from_usd(counts, indices)
        return render.SceneMesh(name=name, points=points, faces=faces, role=role)
    except UsdArmError as error:
        raise UsdArmError(path, error.attribute, error.message) from None


def skeletons_of_bake(stage: Usd.Stage) -> Usd.Stage:
    """The same layers with every Skeleton a bake deactivated active again, in a session layer.

    Nothing is written: the edit lives in an anonymous session layer of a second stage, which
    only scene_from_stage's bone drawing reads (its meshes still come from ``stage``).
    """
    view = Usd.Stage.Open(stage.GetRootLayer(), Sdf.Layer.CreateAnonymous("usdarm-bones"), Usd.Stage.LoadAll)
    with Usd.EditContext(view, view.GetSessionLayer()):
        for prim in view.TraverseAll():
            if not prim.IsActive() and any(spec.typeName == "Skeleton" for spec in prim.GetPrimStack()):
                prim.SetActive(True)
    return view


def _animation_bounds(stage: Usd.Stage, times: list[float]) -> np.ndarray | None:
    """(2, 3) world bounds of the stage's drawn geometry over ``times`` (authored extents), or None."""
    # per point-based prim: a baked SkelRoot's own bound is UsdSkel's, empty with its Skeleton off
    prims = [p for p in stage.Traverse() if p.IsA(UsdGeom.PointBased)]
    lows, highs = [], []
    for time in times:
        cache = UsdGeom.BBoxCache(Usd.TimeCode(time), [UsdGeom.Tokens.default_, UsdGeom.Tokens.render])
        for prim in prims:
            box = cache.ComputeWorldBound(prim).ComputeAlignedRange()
            if not box.IsEmpty():
                lows.append(np.array(box.GetMin()))
                highs.append(np.array(box.GetMax()))
    if not lows:
        return None
    return np.stack([np.min(lows, axis=0), np.max(highs, axis=0)])


def _rig_animation_bounds(bound, times: list[float]) -> np.ndarray | None:
    """(2, 3) world bounds of a bound rig's skins and bones over ``times`` by their global
    skinning, grown by RIG_BOUNDS_MARGIN of their diagonal for the muscles' bulge; or None."""
    lbs = Evaluator(bound, muscles=False)
    boxes = [b for b in (scene_from_frame(bound, lbs.evaluate(t)).bounds() for t in times) if b is not None]
    if not boxes:
        return None
    low, high = np.min([b[0] for b in boxes], axis=0), np.max([b[1] for b in boxes], axis=0)
    pad = RIG_BOUNDS_MARGIN * float(np.linalg.norm(high - low))
    return np.stack([low - pad, high + pad])


#: How far (a fraction of the skinned bounds' diagonal) muscles may push the skin past plain
#: skinning's bounds: a bulge of a few per cent of the arm's radius is far less.
RIG_BOUNDS_MARGIN = 0.03


def _times(stage: Usd.Stage, rig: Rig | None) -> list[float]:
    """The times to draw: the rig's time codes, a bake's sampled times, else the stage's whole frames."""
    if rig is not None:
        return rig.time_codes()
    sampled = set()
    for prim in stage.Traverse():
        if prim.IsA(UsdGeom.Mesh):
            sampled.update(UsdGeom.Mesh(prim).GetPointsAttr().GetTimeSamples())
    if sampled:
        return sorted(float(t) for t in sampled)
    if stage.HasAuthoredTimeCodeRange():
        start, end = stage.GetStartTimeCode(), stage.GetEndTimeCode()
        return [float(t) for t in np.arange(np.ceil(start), np.floor(end) + 1)]
    return [0.0]


def render_file(input_path: Path, output_path: Path, *, frame: float | None = None, view: str = "front",
                size: int = 800, progress: bool = True) -> Path:
    """`usdarm render`: a .png of one time, or a .gif / .mp4 over the stage's range."""
    from . import render
    from .progress import ProgressBar

    suffix = Path(output_path).suffix.lower()
    if suffix not in IMAGE_SUFFIXES + ANIMATION_SUFFIXES:
        raise UsdArmError("", "", f"has extension {suffix or '(none)'!r}; use .png, .gif or .mp4", file=str(output_path))
    if not Path(output_path).resolve().parent.is_dir():
        raise UsdArmError("", "", "cannot be written: its folder does not exist", file=str(output_path))
    stage = open_stage(input_path)
    rig = evaluator = None
    if is_unbaked_rig(stage):
        rig = Rig(stage, file=str(input_path))
        evaluator = Evaluator(binding.bind(rig))

    bones = skeletons_of_bake(stage) if rig is None else None

    def scene_at(time: float):
        title = f"{Path(input_path).name}  t={time:g}"
        if evaluator is not None:
            return scene_from_frame(evaluator.bound, evaluator.evaluate(time), title=title)
        return scene_from_stage(stage, Usd.TimeCode(time), title=title, skeleton_stage=bones)

    window = (int(size), int(size))
    if suffix in IMAGE_SUFFIXES:
        times = _times(stage, rig)
        if frame is not None and not (times[0] <= frame <= times[-1]):
            log.warning("%s: --frame %s lies outside the animation (%s-%s): it shows the pose %s", input_path,
                        number(frame), number(times[0]), number(times[-1]),
                        f"at {number(times[-1] if frame > times[-1] else times[0])}")
        time = frame if frame is not None else times[0]
        scene = scene_at(time)
        # one camera for every frame of the file, framing the whole animation: a bake's authored
        # extents, or an unbaked rig's skin skinned at every time (its muscles bulge it by a few
        # per cent at most, inside the camera's margin)
        camera = None
        if rig is None:
            bounds, own = _animation_bounds(stage, times), scene.bounds()
            if bounds is not None and own is not None:  # the bones too, which have no extent
                bounds = np.stack([np.minimum(bounds[0], own[0]), np.maximum(bounds[1], own[1])])
        else:
            bounds = _rig_animation_bounds(evaluator.bound, times)
        if bounds is not None:
            camera = render.camera_for_bounds(bounds, view=view, up_axis=scene.up_axis)
        return render.render_png(scene, output_path, view=view, window_size=window, camera=camera)
    times = _times(stage, rig)
    scenes = []
    with ProgressBar(len(times), label="render", enabled=progress) as bar:
        for time in times:
            scenes.append(scene_at(time))
            bar.advance()
    return render.render_animation(scenes, output_path, view=view, window_size=window)
