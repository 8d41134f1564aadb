"""The built-in sample arm as a USD stage: skin, skeleton, animation, seven muscles.

The data (geometry, anatomy, motion) lives in the other modules of this package as plain numpy;
this module only authors it, through the authoring API, so the sample is
exactly what a rigger would get by calling that API themselves. The same bytes
come out on every run.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
from pxr import Gf, Sdf, Usd, UsdGeom, UsdSkel, Vt

from .. import authoring
from ..muscle_spec import shape_of
from . import motion, muscles, skeleton, skin

ROOT = "/Arm"
SKELETON = f"{ROOT}/Skeleton"
ANIMATION = f"{ROOT}/Skeleton/Motion"
SKIN = f"{ROOT}/Skin"
MUSCLES = f"{ROOT}/Muscles"
#: Neighbour-averaging passes over the paper's per-face joint binding: the sample's skin has
#: ~0.55 cm edges, so this spreads each joint's transition over a few centimetres.
WEIGHT_SMOOTHING = 40
#: Skin-to-muscle binding of the sample: the schema's alpha and band. muscles.ALPHA (0.05)
#: binds more skin to the thin sheets, but also skin far past the ellipsoids' tips, whose
#: rebuilt positions then swing with the muscle axis (measured: 45x edge stretch at the elbow).
ALPHA = 0.15
BLEND_BAND = 0.1
#: Delta-Mush passes over the deformed skin (elbow: worst edge stretch 6.8x -> 2.2x at 130 deg).
RELAX_ITERATIONS = 20
#: Skin-sliding iterations after it (worst edge squash over the animation 38x -> 1.7x, stretch
#: 7.9x -> 2.4x). The upper arm's hold (arm:limbHold) keeps the crease's upper side in place, so
#: the crease starts squashed 14x; 60 iterations leave the armpit at 2.6x stretch, 80 at 2.39x.
SLIDE_ITERATIONS = 80
#: The flexed elbow's contact (the forearm's skin compressed into a layer outside the upper arm's)
#: and sliding's fold limits: 60 degrees on the contact's layer, which free sliding folds through
#: itself, 90 on the rest of the skin, both released at a vertex while one of its edges is more
#: than 2x off its rest length (a limit alone leaves a few edges of the layer 4-42x squashed).
#: Every 4th frame on the sample and eight MakeHuman bodies and builds: the crease at full
#: flexion crosses 0.2-1.2x LBS's faces where free sliding crosses 1.6-2.5x, every edge stays
#: within 2.07x of its rest length on the sample (DESIGN 4.8). `usdarm rig` authors the same on a
#: body that slides.
ELBOW_CONTACT = "forearmYields"
SLIDE_FOLD_LIMIT = 90.0
ELBOW_CONTACT_FOLD_LIMIT = 60.0
SLIDE_FOLD_RELEASE = 2.0


def muscle_prim_name(name: str) -> str:
    """'bicepsBrachii' -> 'BicepsBrachii': prim names say what each thing is."""
    return name[:1].upper() + name[1:]


def _matrices(values: np.ndarray) -> Vt.Matrix4dArray:
    return Vt.Matrix4dArray([Gf.Matrix4d(*[float(v) for v in m.reshape(-1)]) for m in values])


def _quats(values: np.ndarray) -> Vt.QuatfArray:
    return Vt.QuatfArray([Gf.Quatf(float(q[0]), Gf.Vec3f(float(q[1]), float(q[2]), float(q[3]))) for q in values])


def build_sample(stage: Usd.Stage) -> Usd.Stage:
    """Author the sample into an empty stage (its root layer) and return it."""
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    UsdGeom.SetStageMetersPerUnit(stage, skeleton.METERS_PER_UNIT)
    stage.SetTimeCodesPerSecond(motion.FPS)
    stage.SetFramesPerSecond(motion.FPS)
    stage.SetStartTimeCode(motion.FIRST_FRAME)
    stage.SetEndTimeCode(motion.LAST_FRAME)
    stage.GetRootLayer().comment = "usdarm built-in sample: left arm, shoulder and upper torso (Min et al. 2000)"

    root = UsdSkel.Root.Define(stage, ROOT)
    stage.SetDefaultPrim(root.GetPrim())
    Usd.ModelAPI(root).SetKind("component")

    # skeleton: the paper's joints under a thorax root, bind = rest = frame 0
    skel = UsdSkel.Skeleton.Define(stage, SKELETON)
    skel.GetJointsAttr().Set(Vt.TokenArray(skeleton.JOINT_PATHS))
    skel.GetJointNamesAttr().Set(Vt.TokenArray([p.split("/")[-1] for p in skeleton.JOINT_PATHS]))
    skel.GetBindTransformsAttr().Set(_matrices(skeleton.bind_transforms()))
    skel.GetRestTransformsAttr().Set(_matrices(skeleton.rest_local_transforms()))
    roles = {role: path for path, role in skeleton.JOINTS}
    authoring.apply_skeleton_settings(
        skel.GetPrim(), roles=roles, binding_offsets=skeleton.binding_offsets()
    )

    # animation: every whole frame, local rotations; translations and scales constant
    times, rotations, translations = motion.animation()
    anim = UsdSkel.Animation.Define(stage, ANIMATION)
    anim.GetJointsAttr().Set(Vt.TokenArray(skeleton.JOINT_PATHS))
    anim.GetTranslationsAttr().Set(Vt.Vec3fArray.FromNumpy(translations[0].astype(np.float32)))
    anim.GetScalesAttr().Set(Vt.Vec3hArray([Gf.Vec3h(1, 1, 1)] * len(skeleton.JOINT_PATHS)))
    rotations_attr = anim.GetRotationsAttr()
    for time, frame_rotations in zip(times, rotations):
        rotations_attr.Set(_quats(frame_rotations), Usd.TimeCode(float(time)))
    UsdSkel.BindingAPI.Apply(skel.GetPrim()).CreateAnimationSourceRel().SetTargets([anim.GetPath()])

    # muscles
    UsdGeom.Scope.Define(stage, MUSCLES)
    muscle_paths = []
    for muscle in muscles.MUSCLES:
        path = f"{MUSCLES}/{muscle_prim_name(muscle.name)}"
        prim = authoring.define_muscle(stage, path, replace(muscle.spec, skeleton=SKELETON))
        note = muscle.note
        if note:
            prim.SetDocumentation(str(note))
        muscle_paths.append(path)
    _author_muscle_extents(stage, muscle_paths)

    # skin: a closed 2-manifold standing in for a scan, bound to the skeleton (weights come from `usdarm bind`)
    points, counts, indices = skin.skin_mesh()
    mesh = UsdGeom.Mesh.Define(stage, SKIN)
    mesh.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(np.asarray(points, dtype=np.float32)))
    mesh.GetFaceVertexCountsAttr().Set(Vt.IntArray.FromNumpy(np.asarray(counts, dtype=np.int32)))
    mesh.GetFaceVertexIndicesAttr().Set(Vt.IntArray.FromNumpy(np.asarray(indices, dtype=np.int32)))
    mesh.GetSubdivisionSchemeAttr().Set(UsdGeom.Tokens.none)
    mesh.GetOrientationAttr().Set(UsdGeom.Tokens.rightHanded)
    p32 = np.asarray(points, dtype=np.float32)
    mesh.GetExtentAttr().Set(Vt.Vec3fArray.FromNumpy(np.stack([p32.min(axis=0), p32.max(axis=0)])))
    UsdGeom.PrimvarsAPI(mesh).CreatePrimvar("displayColor", Sdf.ValueTypeNames.Color3fArray,
                                            UsdGeom.Tokens.constant).Set(Vt.Vec3fArray([Gf.Vec3f(0.87, 0.69, 0.6)]))
    binding = UsdSkel.BindingAPI.Apply(mesh.GetPrim())
    binding.CreateSkeletonRel().SetTargets([skel.GetPath()])
    authoring.apply_skin_settings(
        mesh.GetPrim(), muscles=muscle_paths, alpha=ALPHA, blend_band=BLEND_BAND,
        projection_target="restValue", weight_smoothing=WEIGHT_SMOOTHING, local_deformation="bulge",
        relax_iterations=RELAX_ITERATIONS, slide_iterations=SLIDE_ITERATIONS, slide_fold_limit=SLIDE_FOLD_LIMIT,
        slide_fold_release=SLIDE_FOLD_RELEASE, elbow_contact=ELBOW_CONTACT,
        elbow_contact_fold_limit=ELBOW_CONTACT_FOLD_LIMIT,
    )
    return stage


def _author_muscle_extents(stage: Usd.Stage, paths: list[str]) -> None:
    """A codeless Boundable has no extent plugin: author each muscle's rest bounds (of f > T),
    of the spec as stored (float32), so the extent is the one the stage's own muscle has."""
    for path in paths:
        spec = authoring.read_muscle(stage.GetPrimAtPath(path))
        bounds = np.asarray(shape_of(spec).bounds(spec.threshold), dtype=np.float32)
        stage.GetPrimAtPath(path).GetAttribute("extent").Set(Vt.Vec3fArray.FromNumpy(bounds))


def write_sample(path: Path) -> Path:
    """Write the sample to ``path`` (.usda or .usdc)."""
    layer = Sdf.Layer.CreateNew(str(path))
    stage = Usd.Stage.Open(layer)
    build_sample(stage)
    layer.Save()
    return Path(path)
