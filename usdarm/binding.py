"""Bind-time computation: muscle rest shapes and previews, skin-to-joint and skin-to-muscle bindings.

Runs once per rig, before any frame is evaluated (usdSkel's "bind" role). The
results are stored on the rig in exactly the dtypes they are authored with
(float32 / int32), so that baking a stage bound on the fly gives the same
bytes as ``usdarm bind`` followed by ``usdarm bake``.

Skin-to-muscle binding (paper section 4.3, DESIGN.md section 4, one change):
the paper binds a vertex to the muscle whose field exceeds alpha, the
strongest winning. Two seams follow from that rule: where a muscle's field
crosses alpha (bound next to unbound) and where two muscles' fields cross
(bound to one next to bound to the other). The local weight here is a smooth
step of ``f_best - f_second`` across the band [alpha - blendBand, alpha]:
with no competing muscle (f_second = 0) it is exactly the design's band below
alpha, and where two muscles tie it fades to the global motion, so the skin
is continuous across both kinds of seam.
"""

from __future__ import annotations

import logging

import numpy as np

from .kernels import muscles as kmuscles
from .kernels import skinning as kskinning
from .kernels import volume as kvolume
from .kernels.parameterize import parameterize
from .muscle_spec import control_fractions, shape_of
from .rig import Muscle, Rig, Skin, SkinBinding

log = logging.getLogger("usdarm")

#: Marching-cubes resolution of the muscle preview meshes (cells along the longest side).
PREVIEW_RESOLUTION = kvolume.PREVIEW_RESOLUTION
#: Influences per vertex written by the paper's binding.
MAX_INFLUENCES = 4


#: Finest preview grid (cells along the muscle's longest side), to bound bind and hold time.
PREVIEW_MAX_RESOLUTION = 160
#: Grid cells across the thinnest part of a muscle: fewer and a thin tendon end breaks up.
PREVIEW_CELLS_ACROSS = 2.5
#: The same for a sheet (ArmTriangleMuscle), whose thin part is its whole area: at 2.5 cells
#: across its iso radius the sample's deltoid preview had 13,566 vertices and a rigged MakeHuman
#: pectoralis 50,538 (4x that body's skin). At 1.6 the sample's sheets have 4,200-5,500, their
#: rest previews are within 0.7 % of the true volume (0.3 % at 2.5), their moved previews keep
#: within 0.3 % of rest over the animation, and the sample's full bake is 24 % faster (MakeHuman 39 %).
PREVIEW_SHEET_CELLS_ACROSS = 1.6


def preview_resolution_for(shape) -> int:
    """Grid resolution that resolves a muscle's thinnest part (a 0.4 cm tendon end on a 36 cm chain)."""
    sizes = shape.axes if isinstance(shape, kmuscles.EllipsoidShape) else shape.radii
    across = PREVIEW_SHEET_CELLS_ACROSS if isinstance(shape, kmuscles.TriangleMeshShape) else PREVIEW_CELLS_ACROSS
    box = shape.bounds(shape.threshold)
    longest = float(np.max(box[1] - box[0]))
    wanted = longest / (float(np.min(sizes)) / across)
    return int(np.clip(np.ceil(wanted), PREVIEW_RESOLUTION, PREVIEW_MAX_RESOLUTION))


class MuscleRest:
    """Rest state of one muscle for the evaluator: shape, control fractions, preview mesh."""

    def __init__(self, muscle: Muscle, *, preview_resolution: int | None = None):
        self.shape = shape_of(muscle.spec)
        self.fractions = control_fractions(muscle.spec, self.shape)
        resolution = preview_resolution or preview_resolution_for(self.shape)
        self.preview = kvolume.make_preview(self.shape, resolution)


def prepare_muscles(rig: Rig, *, preview_resolution: int | None = None) -> None:
    """Rest shapes, previews and rest volumes of every muscle of the rig (once)."""
    for muscle in rig.muscles:
        if muscle.rest is not None:
            continue
        rest = MuscleRest(muscle, preview_resolution=preview_resolution)
        muscle.rest = rest
        muscle.preview_rest_points = rest.preview.rest_points
        muscle.preview_triangles = rest.preview.faces
        muscle.rest_volume = float(rest.preview.rest_volume)


def joint_weights_for(rig: Rig, skin: Skin) -> tuple[np.ndarray, np.ndarray]:
    """The paper's face-to-joint binding (section 3.2) as UsdSkel influences, skeleton joint order."""
    joint_positions = rig.bind_transforms[:, 3, :3]
    face_joint = kskinning.bind_faces_to_joints(
        skin.bind_points, skin.face_vertex_counts, skin.face_vertex_indices, joint_positions,
        rig.parents, rig.skeleton_settings.binding_offsets,
    )
    smoothing = skin.settings.weight_smoothing if skin.settings is not None else 12
    indices, weights = kskinning.vertex_weights_from_faces(
        len(skin.points), skin.face_vertex_counts, skin.face_vertex_indices, face_joint, len(rig.joints),
        max_influences=MAX_INFLUENCES, smoothing_iterations=smoothing,
    )
    return indices.astype(np.int32), weights.astype(np.float32)


def smooth_step(x: np.ndarray) -> np.ndarray:
    """C1 ramp 0 -> 1 over x in [0, 1]: 3x^2 - 2x^3."""
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def muscle_binding_for(rig: Rig, skin: Skin, eligible: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """Per-vertex muscle binding of a skin at rest (arrays in their authored dtypes).

    eligible: optional (M, n) weights in [0, 1] per arm:muscles target and vertex
    (primvars:arm:muscleEligibility, e.g. only the rigged arm's side of a full body,
    written by `usdarm rig`); the strongest *weighed* field picks the muscle, the
    rest field is the muscle's own field, so the skin is exact at rest.
    """
    if eligible is None:
        eligible = skin.eligibility
    n = len(skin.points)
    settings = skin.settings
    out = dict(
        muscle_index=np.full(n, -1, dtype=np.int32),
        muscle_element=np.zeros(n, dtype=np.int32),
        muscle_coords=np.zeros((n, 3), dtype=np.float32),
        rest_field=np.zeros(n, dtype=np.float32),
        local_weight=np.zeros(n, dtype=np.float32),
    )
    if not skin.muscle_ids:
        return out
    x = skin.bind_points
    raw = np.stack([rig.muscles[m].rest.shape.field(x) for m in skin.muscle_ids])  # (M, n)
    fields = raw if eligible is None else raw * eligible
    order = np.argsort(-fields, axis=0, kind="stable")
    best = order[0]
    f_best = np.take_along_axis(fields, order[:1], axis=0)[0]
    f_second = np.take_along_axis(fields, order[1:2], axis=0)[0] if len(skin.muscle_ids) > 1 else np.zeros(n)
    low = settings.alpha - settings.blend_band
    score = f_best - f_second
    if settings.blend_band > 0:
        weight = smooth_step((score - low) / settings.blend_band)
    else:
        weight = (score > settings.alpha).astype(np.float64)
    bound = (f_best > max(low, 0.0)) & (weight > 0.0)
    for slot, m in enumerate(skin.muscle_ids):
        rows = np.flatnonzero(bound & (best == slot))
        if rows.size == 0:
            continue
        element, coords = parameterize(rig.muscles[m].rest.shape, x[rows])
        out["muscle_index"][rows] = slot
        out["muscle_element"][rows] = element
        out["muscle_coords"][rows] = coords
    raw_best = np.take_along_axis(raw, best[None], axis=0)[0]
    out["rest_field"][bound] = raw_best[bound]
    out["local_weight"][bound] = weight[bound]
    return out


def bind_rig(rig: Rig, *, rebind: bool = False) -> Rig:
    """Complete every skin's binding: keep what the stage authors unless ``rebind``; compute the rest.

    Also prepares the muscles (rest shapes, previews, rest volumes).
    """
    prepare_muscles(rig)
    for skin in rig.skins:
        binding = skin.binding
        if binding is None or rebind or not binding.joints_authored:
            indices, weights = joint_weights_for(rig, skin)
            binding = SkinBinding(joint_indices=indices, joint_weights=weights)
            skin.joint_order = list(rig.joints)
            skin.joint_mapper = np.arange(len(rig.joints))
            skin.binding = binding
        if skin.settings is not None and (rebind or not binding.muscles_authored):
            values = muscle_binding_for(rig, skin)
            binding.muscle_index = values["muscle_index"]
            binding.muscle_element = values["muscle_element"]
            binding.muscle_coords = values["muscle_coords"]
            binding.rest_field = values["rest_field"]
            binding.local_weight = values["local_weight"]
            binding.muscles_authored = False
        if skin.settings is not None:
            bound = binding.muscle_index >= 0
            log.debug("%s: %d of %d vertices bound to muscles", skin.path, int(bound.sum()), len(bound))
    return rig
