"""Binding: a Rig in, a BoundRig out; the step between reading a stage and evaluating it.

``bind(rig)`` runs once per rig, before any frame is evaluated (usdSkel's
"bind" role), and returns new data; the Rig itself is never changed. Its
results are kept in exactly the dtypes they are authored with (float32 /
int32), so that baking a stage bound in memory gives the same bytes as
``usdarm bind`` followed by ``usdarm bake``.

- every muscle's rest state (BoundMuscle): kernel shape, attachment
  fractions of its control points, the rest preview mesh and its volume;
- every skin's joint binding: the stage's UsdSkel weights as authored, or
  the paper's face-to-joint binding (section 3.2) where none is authored or
  ``rebind`` is asked;
- every ArmSkinAPI skin's muscle binding (paper section 4.3, docs/DESIGN.md
  section 4, one change): the paper binds a vertex to the muscle whose field
  exceeds alpha, the strongest winning. Two seams follow from that rule: where
  a muscle's field crosses alpha (bound next to unbound) and where two
  muscles' fields cross (bound to one next to bound to the other). The local
  weight here is a smooth step of ``f_best - f_second`` across the band
  [alpha - blendBand, alpha]: with no competing muscle (f_second = 0) it is
  exactly the design's band below alpha, and where two muscles tie it fades
  to the global motion, so the skin is continuous across both kinds of seam.
  With arm:muscleReach > 0 (bulge skins), a vertex also binds through the
  fatty tissue layer to its nearest muscle iso-surface within that reach, at
  the closest point there (through_tissue_binding), wherever that weight is
  larger than the field rule's: skin over a muscle that its field does not
  reach moves with the muscle beneath it.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from .kernels import muscles as kmuscles
from .kernels import joint_weights as kjoint_weights
from .kernels import meshes as kmeshes
from .kernels import preview as kpreview
from .kernels import surface_distance as ksurface
from .kernels.fields import smooth_step
from .kernels.parameterize import parameterize
from .muscle_spec import control_fractions, shape_of
from .rig import Muscle, MuscleBinding, Rig, Skin

log = logging.getLogger("usdarm")

#: Marching-cubes resolution of the muscle preview meshes (cells along the longest side).
PREVIEW_RESOLUTION = kpreview.PREVIEW_RESOLUTION
#: Influences per vertex written by the paper's binding.
MAX_INFLUENCES = 4
#: Weight smoothing passes for a skin without ArmSkinAPI settings: arm:weightSmoothing's default.
DEFAULT_WEIGHT_SMOOTHING = 12
#: Binding through the tissue (arm:muscleReach): a muscle's closest point within this angle of a
#: skin vertex's inward normal lies fully beneath it, beyond BENEATH_NONE not at all (degrees):
#: skin past a muscle's edge finds that edge sideways, not under it.
BENEATH_FULL = 20.0
BENEATH_NONE = 45.0


#: Finest preview grid (cells along the muscle's longest side), to bound bind and hold time.
PREVIEW_MAX_RESOLUTION = 160
#: Grid cells across the thinnest part of a muscle: fewer and a thin tendon end breaks up.
PREVIEW_CELLS_ACROSS = 2.5
#: The same for a sheet (ArmTriangleMuscle), whose thin part is its whole area: at 1.6 cells
#: across its iso radius the sample's sheets have 4,200-5,500 preview vertices, within 0.7 % of
#: the true volume at rest and 0.3 % of rest over the animation (2.5 gives a rigged MakeHuman
#: pectoralis 4x that body's skin in vertices).
PREVIEW_SHEET_CELLS_ACROSS = 1.6


def preview_resolution_for(shape) -> int:
    """Grid resolution that resolves a muscle's thinnest part (a 0.4 cm tendon end on a 36 cm chain)."""
    sizes = shape.axes if isinstance(shape, kmuscles.EllipsoidShape) else shape.radii
    across = PREVIEW_SHEET_CELLS_ACROSS if isinstance(shape, kmuscles.TriangleMeshShape) else PREVIEW_CELLS_ACROSS
    box = shape.bounds(shape.threshold)
    longest = float(np.max(box[1] - box[0]))
    wanted = longest / (float(np.min(sizes)) / across)
    return int(np.clip(np.ceil(wanted), PREVIEW_RESOLUTION, PREVIEW_MAX_RESOLUTION))


# --------------------------------------------------------------------------- bound data


@dataclass(frozen=True, eq=False)
class BoundMuscle:
    """One muscle ready to deform: the rig's muscle and its rest state, in skeleton bind space.

    muscle: the Rig's Muscle (spec, origin and insertion joint indices).
    shape: the kernel's rest shape (kmuscles.EllipsoidShape, ChainShape or TriangleMeshShape).
    fractions: (c,) float64 attachment fraction t of each control point (0 origin, 1 insertion);
        None for an ellipsoid.
    preview: kpreview.PreviewMesh, the rest preview mesh (faces (t, 3), rest_points (p, 3),
        rest_volume in stage units cubed).
    table: muscle_tables.MuscleTable, the muscle's states over a range of motion
        (muscle_tables.tabulate), or None: every state computed exactly.
    preview_computed: whether bind built the preview (False: the one the stage stores,
        Muscle.stored_preview; a layer written from this binding stores the built ones only).
    """

    muscle: Muscle
    shape: object
    fractions: np.ndarray | None
    preview: object
    table: object = None
    preview_computed: bool = True

    @property
    def spec(self):
        return self.muscle.spec

    @property
    def origin_joint(self) -> int:
        return self.muscle.origin_joint

    @property
    def insertion_joint(self) -> int:
        return self.muscle.insertion_joint

    @property
    def preview_rest_points(self) -> np.ndarray:
        """(p, 3) float64 preview points at rest, skeleton bind space."""
        return self.preview.rest_points

    @property
    def preview_triangles(self) -> np.ndarray:
        """(t, 3) int64 preview triangles."""
        return self.preview.faces

    @property
    def rest_volume(self) -> float:
        """Volume of the rest preview mesh, stage units cubed."""
        return float(self.preview.rest_volume)


@dataclass(frozen=True, eq=False)
class BoundSkin:
    """One skin's bindings, as they are (or will be) authored on the stage.

    skin: the Rig's Skin (rest points, topology, settings).
    joint_indices, joint_weights: (n, k) int32 / float32 UsdSkel influences, indices into
        joint_order.
    joint_order: the joints the indices name (the skin's skel:joints, or the skeleton's when
        the weights were computed); joint_mapper (len(joint_order),) int64 the index of each in
        the skeleton's joint order.
    muscles: the skin-to-muscle binding; None for a skin without ArmSkinAPI.
    joints_computed, muscles_computed: whether bind computed that part (a layer written from
        this binding authors those parts only; the others are on the stage already).
    """

    skin: Skin
    joint_indices: np.ndarray
    joint_weights: np.ndarray
    joint_order: tuple[str, ...]
    joint_mapper: np.ndarray
    muscles: MuscleBinding | None
    joints_computed: bool
    muscles_computed: bool

    @property
    def path(self) -> str:
        return self.skin.path


@dataclass(frozen=True, eq=False)
class BoundRig:
    """A Rig with every muscle's rest state and every skin's bindings: what the Evaluator needs.

    rig: the read-only view of the stage (joints, time queries, prim paths).
    skins: one BoundSkin per rig.skins, in the same order.
    muscles: one BoundMuscle per rig.muscles, in the same order (indexed as the rig's).
    """

    rig: Rig
    skins: tuple[BoundSkin, ...]
    muscles: tuple[BoundMuscle, ...]


# --------------------------------------------------------------------------- binding


def bind_muscle(muscle: Muscle, *, preview_resolution: int | None = None) -> BoundMuscle:
    """The rest state of one muscle: shape, control fractions, preview mesh (resolution by default
    preview_resolution_for the shape). The preview the stage stores (Muscle.stored_preview,
    written by `usdarm bind`) is used where it was built for this shape and resolution
    (kpreview.preview_key): the same arrays make_preview gives, without polygonizing again."""
    shape = shape_of(muscle.spec)
    fractions = control_fractions(muscle.spec, shape)
    resolution = preview_resolution or preview_resolution_for(shape)
    stored = muscle.stored_preview
    if stored is not None:
        if stored.key == kpreview.preview_key(shape, resolution):
            preview = kpreview.restore_preview(
                stored.faces, stored.rest_points, stored.element, stored.coords, stored.spacing, stored.volume,
                stored.lattice_spacing, stored.lattice_volume, stored.volume_exponent)
            return BoundMuscle(muscle=muscle, shape=shape, fractions=fractions, preview=preview,
                               preview_computed=False)
        log.warning("%s: its stored rest preview was built for another shape or resolution; rebuilt "
                    "(run `usdarm bind` again to store this one)", muscle.spec.path)
    return BoundMuscle(muscle=muscle, shape=shape, fractions=fractions,
                       preview=kpreview.make_preview(shape, resolution))


def joint_weights_for(rig: Rig, skin: Skin) -> tuple[np.ndarray, np.ndarray]:
    """The paper's face-to-joint binding (section 3.2) as UsdSkel influences, skeleton joint order."""
    joint_positions = rig.bind_transforms[:, 3, :3]
    face_joint = kjoint_weights.bind_faces_to_joints(
        skin.bind_points, skin.face_vertex_counts, skin.face_vertex_indices, joint_positions,
        rig.parents, rig.skeleton_settings.binding_offsets,
    )
    smoothing = skin.settings.weight_smoothing if skin.settings is not None else DEFAULT_WEIGHT_SMOOTHING
    indices, weights = kjoint_weights.vertex_weights_from_faces(
        len(skin.points), skin.face_vertex_counts, skin.face_vertex_indices, face_joint, len(rig.joints),
        max_influences=MAX_INFLUENCES, smoothing_iterations=smoothing,
    )
    return indices.astype(np.int32), weights.astype(np.float32)


def muscle_binding_for(skin: Skin, muscles, eligible: np.ndarray | None = None) -> MuscleBinding:
    """Per-vertex muscle binding of a skin at rest (arrays in their authored dtypes).

    muscles: the rig's BoundMuscles, indexed as rig.muscles (skin.muscle_ids picks the skin's).
    eligible: optional (M, n) weights in [0, 1] per arm:muscles target and vertex
    (primvars:arm:muscleEligibility, e.g. only the rigged arm's side of a full body,
    written by `usdarm rig`; default skin.eligibility); the strongest *weighed* field picks
    the muscle, the rest field is the muscle's own field, so the skin is exact at rest.
    """
    if eligible is None:
        eligible = skin.eligibility
    n = len(skin.points)
    settings = skin.settings
    out = MuscleBinding(
        muscle_index=np.full(n, -1, dtype=np.int32),
        muscle_element=np.zeros(n, dtype=np.int32),
        muscle_coords=np.zeros((n, 3), dtype=np.float32),
        rest_field=np.zeros(n, dtype=np.float32),
        local_weight=np.zeros(n, dtype=np.float32),
    )
    if not skin.muscle_ids:
        return out
    x = skin.bind_points
    raw = np.stack([muscles[m].shape.field(x) for m in skin.muscle_ids])  # (M, n)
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
        _parameterize_rows(out, np.flatnonzero(bound & (best == slot)), slot, muscles[m].shape, x)
    raw_best = np.take_along_axis(raw, best[None], axis=0)[0]
    out.rest_field[bound] = raw_best[bound]
    out.local_weight[bound] = weight[bound]
    if settings.muscle_reach > 0.0 and settings.local_deformation == "bulge":
        triangles = kmeshes.triangulate_faces(skin.face_vertex_counts, skin.face_vertex_indices)[0]
        slot_near, foot, weight_near = through_tissue_binding(
            x, kmeshes.vertex_normals(x, triangles), [muscles[m] for m in skin.muscle_ids], eligible,
            settings.muscle_reach)
        take = weight_near > np.where(bound, weight, 0.0)
        for slot, m in enumerate(skin.muscle_ids):
            rows = np.flatnonzero(take & (slot_near == slot))
            if _parameterize_rows(out, rows, slot, muscles[m].shape, foot):
                out.rest_field[rows] = muscles[m].shape.field(foot[rows])
                out.local_weight[rows] = weight_near[rows]
    return out


def _parameterize_rows(out: MuscleBinding, rows: np.ndarray, slot: int, shape, at: np.ndarray) -> bool:
    """Binds skin vertices ``rows`` to muscle ``slot`` at the points ``at[rows]`` (their
    parameters on its rest shape into out's index, element and coords); False where rows is empty."""
    if rows.size == 0:
        return False
    element, coords = parameterize(shape, at[rows])
    out.muscle_index[rows] = slot
    out.muscle_element[rows] = element
    out.muscle_coords[rows] = coords
    return True


def through_tissue_binding(x: np.ndarray, normals: np.ndarray, muscles, eligible: np.ndarray | None,
                           reach: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Each vertex's nearest muscle iso-surface beneath it within ``reach``: (slot (n,) int64, -1
    for none; closest point there (n, 3); weight (n,) float64 in [0, 1]).

    x: (n, 3) rest points; normals: (n, 3) unit skin normals (either winding); muscles: the skin's
    BoundMuscles (slot order); eligible: (M, n) or None; reach > 0, stage units. The surface is
    the muscle's rest preview mesh; a muscle counts for a vertex only where that vertex is
    eligible for it (> 0). The weight is the eligibility times 1 up to reach / 2 outside the
    surface, easing (smooth_step) to 0 at the reach, times how squarely the closest point lies
    beneath the vertex (1 within BENEATH_FULL of the inward normal, easing to 0 at BENEATH_NONE):
    the push passes through the tissue whole (the tissue layer damps it) and fades where no
    muscle lies beneath (past a muscle's edge, across the body's midline). A vertex inside a
    surface reads distance 0 and counts as beneath.
    """
    n = len(x)
    best = np.full(n, np.inf)
    slot_near = np.full(n, -1, dtype=np.int64)
    foot = np.zeros((n, 3))
    for slot, muscle in enumerate(muscles):
        points, triangles = muscle.preview.rest_points, muscle.preview.faces
        if len(triangles) == 0:
            continue
        near_box = np.all((x >= points.min(axis=0) - reach) & (x <= points.max(axis=0) + reach), axis=1)
        if eligible is not None:
            near_box &= eligible[slot] > 0
        rows = np.flatnonzero(near_box)
        if rows.size == 0:
            continue
        closest, signed = ksurface.closest_points(points, triangles, x[rows])
        distance = np.maximum(signed, 0.0)
        nearer = (distance < best[rows]) & (distance < reach)
        rows, closest, distance = rows[nearer], closest[nearer], distance[nearer]
        best[rows] = distance
        slot_near[rows] = slot
        foot[rows] = closest
    weight = np.zeros(n)
    has = np.flatnonzero(slot_near >= 0)
    if has.size == 0:
        return slot_near, foot, weight
    half = 0.5 * reach
    weight[has] = 1.0 - smooth_step((best[has] - half) / half)
    # beneath: the angle between the skin's outward normal and foot -> vertex; the winding may face
    # either way, so the normals are taken outward where most feet lie behind them
    out = x[has] - foot[has]
    length = np.linalg.norm(out, axis=1)
    cosine = np.einsum("ij,ij->i", out, normals[has]) / np.where(length > 0, length, 1.0)
    if np.count_nonzero(cosine < 0) > np.count_nonzero(cosine > 0):
        cosine = -cosine
    cosine = np.where(length > 0, cosine, 1.0)
    full, none = np.cos(np.radians(BENEATH_FULL)), np.cos(np.radians(BENEATH_NONE))
    weight[has] *= smooth_step((cosine - none) / (full - none))
    if eligible is not None:
        weight[has] *= np.asarray(eligible, dtype=np.float64)[slot_near[has], has]
    return slot_near, foot, weight


def bind_skin(rig: Rig, skin: Skin, muscles, *, rebind: bool = False, bind_muscles: bool = True) -> BoundSkin:
    """One skin's bindings: what the stage authors is kept unless ``rebind``; the rest is computed.

    muscles: the rig's BoundMuscles (indexed as rig.muscles). bind_muscles=False keeps the
    skin's muscle binding as authored (None where none is), for a caller that computes it
    itself (``usdarm rig``'s eligibility-weighed binding).
    """
    authored = skin.authored
    if authored is None or rebind:
        indices, weights = joint_weights_for(rig, skin)
        joints = dict(joint_indices=indices, joint_weights=weights, joint_order=tuple(rig.joints),
                      joint_mapper=np.arange(len(rig.joints)), joints_computed=True)
        authored_muscles = None
    else:
        joints = dict(joint_indices=authored.joint_indices, joint_weights=authored.joint_weights,
                      joint_order=tuple(skin.joint_order), joint_mapper=skin.joint_mapper, joints_computed=False)
        authored_muscles = authored.muscles
    muscle_binding, computed = authored_muscles, False
    if skin.settings is not None and bind_muscles and (rebind or authored_muscles is None):
        muscle_binding, computed = muscle_binding_for(skin, muscles), True
    if skin.settings is not None and muscle_binding is not None:
        log.debug("%s: %d of %d vertices bound to muscles", skin.path,
                  int(np.count_nonzero(muscle_binding.muscle_index >= 0)), len(skin.points))
    return BoundSkin(skin=skin, muscles=muscle_binding if skin.settings is not None else None,
                     muscles_computed=computed, **joints)


def bind(rig: Rig, *, rebind: bool = False, preview_resolution: int | None = None) -> BoundRig:
    """Bind every muscle and skin of ``rig`` (see the module docstring); ``rig`` is left as it is.

    rebind: replace the stage's UsdSkel weights and muscle binding with computed ones.
    preview_resolution: one preview grid resolution for every muscle (default: per muscle).
    """
    muscles = tuple(bind_muscle(m, preview_resolution=preview_resolution) for m in rig.muscles)
    skins = tuple(bind_skin(rig, skin, muscles, rebind=rebind) for skin in rig.skins)
    return BoundRig(rig=rig, skins=skins, muscles=muscles)
