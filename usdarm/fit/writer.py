"""``usdarm rig``: fit the template to a body and write a layer over it.

The output layer holds ArmSkeletonAPI roles and binding offsets, the seven muscles, ArmSkinAPI on
the skin that carries the chosen arm, that skin's bindings, its muscle eligibility and its fatty
tissue layer (primvars:arm:tissueThickness, measured on the fitted muscles). The skin's
UsdSkel weights stay (``rebind`` replaces them by the paper's binding).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
from pxr import Sdf, Usd, UsdGeom, Vt

from .. import authoring, tokens
from ..sample_arm import muscles as sample_muscles
from ..sample_arm import skeleton as sample_skeleton
from ..sample_arm import stage as sample_stage
from ..sample_arm.stage import muscle_prim_name
from ..errors import UsdArmError
from ..kernels import meshes as kmeshes
from ..kernels import tissue as ktissue
from .eligibility import eligibility, muscle_binding
from .muscles import FittedMuscle, fat_depth, fit_inside, lay_under_skin, transfer_muscles
from .roles import ROLES, resolve_roles
from .target import build_target
from .template import TemplateMap, sample_frames

MUSCLE_SCOPE = "Muscles"
ELIGIBILITY = tokens.PV_MUSCLE_ELIGIBILITY
TISSUE_THICKNESS = tokens.PV_TISSUE_THICKNESS


def tissue_stiffness_length(muscles: list[FittedMuscle]) -> float:
    """arm:tissueStiffnessLength of a rigged body, its stage units: the thickness of fat that
    passes half of the fitted biceps's bulge (kernels/tissue.py). The belly pushes the layer up
    over about half a wave along the arm and half a wave across it, between its iso-surface's
    ends (2 a) and its sides (2 b, the b axis lying across the arm): wavenumber
    k = (pi / 2) sqrt(1 / a^2 + 1 / b^2), and l = HALF_PASS / k (2.8 cm on the rigged MakeHuman base
    body, 3.4 cm on its average-weight young male build, 3.5 cm for the sample's biceps)."""
    biceps = next(fm for fm in muscles if fm.name == "bicepsBrachii")
    a, b = float(biceps.spec.axes[0]), float(biceps.spec.axes[1])
    return ktissue.HALF_PASS / (0.5 * np.pi * np.hypot(1.0 / a, 1.0 / b))


def build_fat_depth(muscles: list[FittedMuscle], template_map) -> float:
    """Stage units: the subcutaneous fat of a rigged body, the build's fat over its fitted biceps
    (muscles.fat_depth); the measured tissue layer is capped at it (kernels.tissue.rest_thickness)."""
    return fat_depth(next(fm for fm in muscles if fm.name == "bicepsBrachii"), template_map)


#: arm:muscleReach of a rigged body, humerus lengths: skin binds through the fat to the muscle
#: beneath it up to this far (an upper arm's radius is about 0.25-0.35 humerus lengths, so this
#: reaches over every muscle of it, under any build's fat, and not across the arm).
MUSCLE_REACH_HUMERUS = 0.25

#: Skin sliding for a rigged body whose median edge is at most this fraction of its humerus.
SLIDE_MAX_EDGE = 0.05
#: ... and how many iterations.
SLIDE_ITERATIONS = 60
#: Weight smoothing for the paper's binding (--rebind, or a skin without weights): passes spread a
#: joint's transition over about sqrt(passes) edges, and the sample's 40 passes over 0.55 cm edges
#: spread it over ~12 % of its humerus; so passes = (SMOOTHING_SPREAD humerus / edge)^2, clipped.
SMOOTHING_SPREAD = 0.116
SMOOTHING_PASSES = (4, 200)
#: Keeps a zero median edge (stage units) from dividing by zero.
EDGE_FLOOR = 1e-12


def slide_iterations_for(median_edge: float, target) -> int:
    """arm:slideIterations for a body: sliding spreads the crease's stretch over a fine mesh
    (MakeHuman, edges 0.025 humerus lengths: worst arm stretch at full flexion 3.0x without
    sliding, 1.3x / 1.6x with it (default / Mixamo rig), plain skinning 2.1x / 2.3x), but on a
    coarse one a vertex slides off the surface along facets a third of the arm's radius long (the
    test humanoid, 0.09-0.10: 2.0x -> 3.4x), so those keep 0."""
    return SLIDE_ITERATIONS if median_edge <= SLIDE_MAX_EDGE * target.frames.humerus else 0


def crease_settings(slide_iterations: int) -> dict:
    """The sample's elbow contact and sliding's fold limits and release, for a body that slides:
    the contact compresses the forearm's skin into a thin layer whose stretch only sliding spreads
    (the test humanoid, too coarse to slide: worst arm stretch 2.64x with the contact, LBS 1.98x),
    so a body that does not slide gets none of them."""
    if slide_iterations <= 0:
        return {}
    return dict(elbow_contact=sample_stage.ELBOW_CONTACT, slide_fold_limit=sample_stage.SLIDE_FOLD_LIMIT,
                elbow_contact_fold_limit=sample_stage.ELBOW_CONTACT_FOLD_LIMIT,
                slide_fold_release=sample_stage.SLIDE_FOLD_RELEASE)


@dataclass
class RigReport:
    roles: dict[str, str]
    side: str
    skin: str
    muscles: list[FittedMuscle]
    bound_vertices: int
    guessed: bool
    notes: list[str] = field(default_factory=list)
    tissue_thickness: np.ndarray | None = None  # (n,) the skin's measured tissue layer, stage units

    def lines(self) -> list[str]:
        out = [f"{'guessed' if self.guessed else 'mapped'} roles (side {self.side}):"]
        out += [f"  {role:6s} {self.roles[role]}" for role in ROLES]
        out += [f"  note: {n}" for n in self.notes]
        return out + self.muscle_lines()

    def muscle_lines(self) -> list[str]:
        out = []
        out.append(f"skin {self.skin}: {self.bound_vertices} vertices bound to muscles")
        t = self.tissue_thickness
        if t is not None and np.any(t > 0):
            out.append(f"  tissue layer over the muscles: median {np.median(t[t > 0]):.3g}, "
                       f"largest {t.max():.3g} thick (primvars:{TISSUE_THICKNESS})")
        for fm in self.muscles:
            shrunk = "" if fm.shrink >= 0.999 else f", shrunk x{fm.shrink:.2f}"
            out.append(f"  {fm.name}: {fm.spec.kind}, {fm.spec.origin_joint.rsplit('/', 1)[-1]} -> "
                       f"{fm.spec.insertion_joint.rsplit('/', 1)[-1]}, {fm.clearance:.3g} inside the skin{shrunk}")
        return out



def rig_stage(stage: Usd.Stage, layer: Sdf.Layer, *, roles: dict[str, str], side: str, rebind: bool = False,
              file: str | None = None, guessed: bool = False, notes=()) -> RigReport:
    """Fit the template to ``stage`` and author it into ``layer`` (the root of a stage over the input)."""
    from .. import binding as kbinding
    from ..bake import write_binding
    from ..rig import Rig

    rig0 = Rig(stage, file=file)
    for role, joint in roles.items():
        if joint not in rig0.joints:
            raise UsdArmError(str(rig0.skeleton.GetPath()), tokens.ROLE_ATTRIBUTES[role],
                              f"names {joint!r}, which is not in skel:joints", file=file)
    target = build_target(rig0, roles, side)
    tmap = TemplateMap(sample_frames(), target.frames)
    muscles = transfer_muscles(target, tmap)
    lay_under_skin(target, muscles, tmap)
    fit_inside(target, muscles)

    over = Usd.Stage.Open(layer)
    over.SetEditTarget(over.GetRootLayer())
    skel_path = str(rig0.skeleton.GetPath())
    skeleton = over.GetPrimAtPath(skel_path)
    offsets = np.zeros(len(rig0.joints))
    offsets[target.roles["thorax"]] = sample_skeleton.BINDING_OFFSETS["thorax"] * tmap.k_width
    authoring.apply_skeleton_settings(skeleton, roles=roles, binding_offsets=offsets)
    scope = f"{rig0.skel_root.GetPath()}/{MUSCLE_SCOPE}{side}"
    UsdGeom.Scope.Define(over, scope)
    paths = []
    for fm in muscles:
        path = f"{scope}/{muscle_prim_name(fm.name)}"
        prim = authoring.define_muscle(over, path, replace(fm.spec, skeleton=skel_path))
        bounds = np.asarray(fm.shape().bounds(fm.spec.threshold), dtype=np.float32)
        prim.GetAttribute("extent").Set(Vt.Vec3fArray.FromNumpy(bounds))
        prim.SetDocumentation(f"usdarm rig: the sample's {fm.name} transferred to this body")
        paths.append(path)
    skin0 = rig0.skins[target.skin_index]
    edges = kmeshes.unique_edges(skin0.face_vertex_counts, skin0.face_vertex_indices)
    edge = float(np.median(np.linalg.norm(skin0.bind_points[edges[:, 0]] - skin0.bind_points[edges[:, 1]], axis=1)))
    smoothing = int(np.clip(round((SMOOTHING_SPREAD * target.frames.humerus / max(edge, EDGE_FLOOR)) ** 2), *SMOOTHING_PASSES))
    slide_iterations = slide_iterations_for(edge, target)
    authoring.apply_skin_settings(over.GetPrimAtPath(skin0.path), muscles=paths, alpha=sample_muscles.ALPHA,
                                  blend_band=sample_muscles.BLEND_BAND, projection_target="restValue",
                                  weight_smoothing=smoothing, slide_iterations=slide_iterations,
                                  **crease_settings(slide_iterations),
                                  tissue_stiffness_length=tissue_stiffness_length(muscles),
                                  muscle_reach=MUSCLE_REACH_HUMERUS * target.frames.humerus)

    # bindings: read the composed result back as a rig, keep (or replace) the joint weights
    rig = Rig(over, file=file)
    bound_muscles = tuple(kbinding.bind_muscle(m) for m in rig.muscles)
    # the muscle binding of the rigged skin is weighed by eligibility; other skins' are not ours to write
    skins = [kbinding.bind_skin(rig, s, bound_muscles, rebind=rebind, bind_muscles=False) for s in rig.skins]
    recomputed = [s.path for s in skins if s.joints_computed]
    index = next(i for i, s in enumerate(skins) if s.path == skin0.path)
    eligible = eligibility(target, skins[index], muscles)
    values = muscle_binding(skins[index].skin, bound_muscles, eligible)
    skins[index] = replace(skins[index], muscles=values, muscles_computed=True)
    skin = skins[index]
    # the fatty tissue layer: each bound vertex's distance to the nearest rest muscle iso-surface
    thickness = ktissue.rest_thickness(
        skin.skin.bind_points, values.local_weight > 0,
        [(bound_muscles[m].preview.rest_points, bound_muscles[m].preview.faces) for m in skin.skin.muscle_ids],
        fat=build_fat_depth(muscles, tmap))
    bound = kbinding.BoundRig(rig=rig, skins=tuple(skins), muscles=bound_muscles)
    with Sdf.ChangeBlock():
        write_binding(layer, bound)
        for path in recomputed:  # the new weights index the skeleton's joint order
            spec = Sdf.CreatePrimInLayer(layer, Sdf.Path(path))
            joints_attr = spec.attributes.get("skel:joints") or Sdf.AttributeSpec(
                spec, "skel:joints", Sdf.ValueTypeNames.TokenArray, Sdf.VariabilityUniform)
            joints_attr.default = Vt.TokenArray(list(rig.joints))
        spec = Sdf.CreatePrimInLayer(layer, Sdf.Path(skin.path))
        name = f"primvars:{ELIGIBILITY}"
        attr = spec.attributes.get(name) or Sdf.AttributeSpec(spec, name, Sdf.ValueTypeNames.FloatArray)
        attr.SetInfo("interpolation", "vertex")
        attr.SetInfo("elementSize", len(muscles))
        attr.default = Vt.FloatArray.FromNumpy(np.ascontiguousarray(eligible.T.reshape(-1)))
        name = f"primvars:{TISSUE_THICKNESS}"
        attr = spec.attributes.get(name) or Sdf.AttributeSpec(spec, name, Sdf.ValueTypeNames.FloatArray)
        attr.SetInfo("interpolation", "vertex")
        attr.default = Vt.FloatArray.FromNumpy(thickness.astype(np.float32))
    return RigReport(roles=roles, side=side, skin=skin.path, muscles=muscles,
                     bound_vertices=int((values.local_weight > 0).sum()), guessed=guessed, notes=list(notes),
                     tissue_thickness=thickness)


def rig_file(input_path: Path, output_path: Path, *, joint_map: Path | None = None, side: str | None = None,
             rebind: bool = False, print_guess=None) -> RigReport:
    """``usdarm rig``: a layer over the input with the fitted muscles, roles and bindings."""
    from ..files import atomic_output, check_output, new_layer_over
    from ..rig import Rig, layer_stack_paths, open_stage

    if side is not None and side.upper() not in ("L", "R"):
        raise UsdArmError("", "", f"--side must be L or R, got {side!r}")
    stage = open_stage(input_path)
    inputs = layer_stack_paths(stage)
    check_output(output_path, inputs)
    from ..check import refuse_errors

    refuse_errors(stage, file=str(input_path))  # the verdict `usdarm check` gives
    rig0 = Rig(stage, file=str(input_path))
    roles, side, guessed, notes = resolve_roles(rig0.joints, joint_map, side, file=str(input_path))
    if guessed and print_guess is not None:
        print_guess(roles, side, notes)
    with atomic_output(output_path, inputs=inputs) as tmp:
        layer = new_layer_over(stage, tmp, final_path=output_path, comment="usdarm rig: muscles fitted to this body")
        report = rig_stage(stage, layer, roles=roles, side=side, rebind=rebind, file=str(input_path),
                           guessed=guessed, notes=notes)
        layer.Save()
    return report
