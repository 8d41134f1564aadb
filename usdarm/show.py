"""What to show: a stage (baked or not) at a time -> render scenes; the `usdarm render` command.

render.py knows how to draw arrays; this module knows where the arrays come
from. A baked stage is read as stored (its points are final). An unbaked rig
is bound and evaluated here (nothing is written), so `usdarm render` shows the
same picture before and after a bake.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from pxr import Usd, UsdGeom, UsdSkel

from . import binding
from .errors import UsdArmError
from .evaluate import Evaluator, FrameResult, preview_topology
from .rig import Rig, open_stage

IMAGE_SUFFIXES = (".png",)
ANIMATION_SUFFIXES = (".gif", ".mp4")


def is_unbaked_rig(stage: Usd.Stage) -> bool:
    """True when a SkelRoot with a Skeleton is still there (a bake retypes it to Xform)."""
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


def _times(stage: Usd.Stage, rig: Rig | None) -> list[float]:
    if rig is not None:
        return rig.time_codes()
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

    def scene_at(time: float):
        title = f"{Path(input_path).name}  t={time:g}"
        if evaluator is not None:
            return scene_from_frame(evaluator.bound, evaluator.evaluate(time), title=title)
        return render.scene_from_stage(stage, Usd.TimeCode(time), title=title)

    window = (int(size), int(size))
    if suffix in IMAGE_SUFFIXES:
        time = frame if frame is not None else _times(stage, rig)[0]
        return render.render_png(scene_at(time), output_path, view=view, window_size=window)
    times = _times(stage, rig)
    scenes = []
    with ProgressBar(len(times), label="render", enabled=progress) as bar:
        for time in times:
            scenes.append(scene_at(time))
            bar.advance()
    return render.render_animation(scenes, output_path, view=view, window_size=window)
