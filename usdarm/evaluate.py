"""One time -> skin points and muscle preview points. Writes nothing.

Per frame, in one direction:

    skeleton pose (skinning transforms)
    -> muscles: attachments follow their joints, the paper's volume rule,
       then (trueVolume) the radius scale that restores the rest volume
    -> skin: global = linear blend skinning with the UsdSkel weights, the upper
       arm's sunken skin brought back (arm:limbHold);
       local = each bound vertex rebuilt from its rest parameters on the
       deformed muscle and projected to its target field value;
       skin = global + local_weight * (local - global), the local displacement
       averaged in rest space (spread and damped by the fatty tissue layer,
       primvars:arm:tissueThickness, where authored)
       -> Delta-Mush (arm:relaxIterations), then skin sliding (arm:slideIterations)

The Evaluator takes a BoundRig (usdarm.binding.bind) and holds the
frame-independent part (prepared skinning, bound vertex subsets).
"""

from __future__ import annotations

import collections
from dataclasses import dataclass, field

import numpy as np

from .global_skinning import GlobalSkinning
from .kernels import contain as kcontain
from .kernels import elbow_contact as kcontact
from .kernels import limb_hold as klimb
from .kernels import meshes as kmeshes
from .kernels import surface_distance as kdistance
from .kernels import contraction as kcontraction
from .kernels import muscles as kmuscles
from .kernels import delta_mush as kdelta_mush
from .kernels import skin_slide as kslide
from .kernels import skinning as kskinning
from .kernels import preview as kpreview
from .kernels import tissue as ktissue
from .kernels import volume_hold as khold
from .kernels.parameterize import project_to_level, reconstruct, reconstruct_with_rest_sizes
from .kernels.tolerances import COINCIDENT_JOINTS_REL, VOLUME_RTOL
from .binding import BoundMuscle, BoundRig, BoundSkin
from .rig import Rig


@dataclass
class FrameResult:
    """Everything a bake writes for one time.

    skin_points: per rig skin, (n, 3) float64 in the mesh's local space.
    skin_normals: per skin, (n, 3) or None (only where the input authors normals).
    muscle_points: per rig muscle, (p, 3) preview points in the SkelRoot's space (none with
        Evaluator(previews="none"), and then no volumes either).
    muscle_volumes: (M,) true volume of each muscle (preview mesh volume).
    paper_volumes: (M,) the volume the paper's rule alone would give.
    muscle_scales: (M,) radius scale applied on top of the paper's rule (1: none).
    muscle_shapes: per rig muscle, its deformed kernel shape (skeleton space).
    """

    time: float
    skin_points: list[np.ndarray]
    skin_normals: list[np.ndarray | None]
    muscle_points: list[np.ndarray] = field(default_factory=list)
    muscle_volumes: np.ndarray = field(default_factory=lambda: np.zeros(0))
    paper_volumes: np.ndarray = field(default_factory=lambda: np.zeros(0))
    muscle_scales: np.ndarray = field(default_factory=lambda: np.zeros(0))
    muscle_shapes: list = field(default_factory=list)


def preview_topology(muscle: BoundMuscle) -> tuple[np.ndarray, np.ndarray]:
    """USD faceVertexCounts (t,) and faceVertexIndices (3t,) int32 of a muscle's preview mesh."""
    tris = np.asarray(muscle.preview_triangles, dtype=np.int32)
    return np.full(len(tris), 3, dtype=np.int32), np.ascontiguousarray(tris.reshape(-1))


def _transform(points: np.ndarray, matrix: np.ndarray) -> np.ndarray:
    if np.array_equal(matrix, np.eye(4)):
        return points
    return points @ matrix[:3, :3] + matrix[3, :3]


class _LocalSubset:
    """The vertices of one skin bound to one muscle, with their rest parameters."""

    def __init__(self, rows, element, coords, target, weight):
        self.rows = rows
        self.element = element
        self.coords = coords
        self.target = target
        self.weight = weight[:, None]


class _SkinEvaluator:
    def __init__(self, rig: Rig, bound: BoundSkin, *, muscles: bool):
        skin = bound.skin
        binding = bound.muscles
        self.skin = skin
        self.prepared = kskinning.prepare_lbs(skin.points, bound.joint_indices, bound.joint_weights, skin.geom_bind)
        # blend shapes and dual quaternions where the prim asks for them (None: plain LBS)
        self.global_skinning = GlobalSkinning.for_skin(rig, bound)
        self.mapper = bound.joint_mapper
        self.identity_mapper = np.array_equal(self.mapper, np.arange(len(rig.joints)))
        self.triangles = kmeshes.triangulate_faces(skin.face_vertex_counts, skin.face_vertex_indices)[0]
        self.subsets: dict[int, _LocalSubset] = {}
        # per muscle, (shape_now, skinned vertices, result) of its subset's last frame (points)
        self._last_local: dict[int, tuple] = {}
        self.mush = None
        self.slide = None
        self.smoothing = self.tissue = None
        self.hold = self.hold_smoothing = None
        self.contact = None
        # arm:muscleContainment "skin": the Evaluator keeps the muscles' previews inside this skin
        self.contains_muscles = bool(muscles and skin.settings is not None
                                     and skin.settings.muscle_containment == "skin")
        if not muscles or skin.settings is None or binding is None:
            return
        edges = kmeshes.unique_edges(skin.face_vertex_counts, skin.face_vertex_indices)
        if skin.settings.limb_hold == "upperArm":
            self.hold, self.hold_joint = self._upper_arm_hold(rig, skin)
            if self.hold is not None:
                # averaged among the held rows only: the forearm and the shoulder beyond the
                # hold's fades stay exactly skinning's (a crease edge there is LBS's worst)
                region, rows, weights = kskinning.displacement_smoothing(
                    skin.bind_points, edges, self.hold.rows, self.HOLD_SMOOTHING_EDGES)
                inside = np.isin(region, rows)
                self.hold_smoothing = (region[inside], rows, weights[inside])
        if skin.settings.elbow_contact != "none":
            self.contact, self.contact_joint = self._elbow_contact(rig, skin, edges)
        # the triangles around each vertex, for sliding's and Delta-Mush's normals: built once
        vertex_faces = (kmeshes.vertex_triangles(self.triangles, len(skin.points))
                        if skin.settings.slide_iterations > 0 or skin.settings.relax_iterations > 0 else None)
        if skin.settings.slide_iterations > 0:
            self.slide = kslide.SkinSlide(skin.bind_points, edges, self.triangles, skin.settings.slide_iterations,
                                          vertex_faces=vertex_faces, fold_limit=self._fold_limit(rig, skin, edges),
                                          fold_release=skin.settings.slide_fold_release)
        use_alpha = skin.settings.projection_target == "alpha"
        self.bulge = skin.settings.local_deformation == "bulge"
        for slot, m in enumerate(skin.muscle_ids):
            rows = np.flatnonzero((binding.muscle_index == slot) & (binding.local_weight > 0))
            if rows.size == 0:
                continue
            target = (np.full(rows.size, skin.settings.alpha) if use_alpha
                      else binding.rest_field[rows].astype(np.float64))
            self.subsets[m] = _LocalSubset(
                rows,
                binding.muscle_element[rows].astype(np.int64),
                binding.muscle_coords[rows].astype(np.float64),
                target,
                binding.local_weight[rows].astype(np.float64),
            )
        self.smoothing = self._local_smoothing(skin, edges) if self.subsets else None
        if skin.settings.relax_iterations > 0:
            # Delta-Mush leaves alone the vertices whose whole neighbourhood one joint moves
            # rigidly (when that joint's transform is rigid this frame): every vertex that
            # blends joints, is bound to a muscle, shares a muscle's displacement or may be
            # moved by the upper arm's hold is not rigid.
            rigid = kskinning.rigid_influence(self.prepared.joint_indices, self.prepared.joint_weights)
            rigid[binding.local_weight > 0] = -1
            for moved in (self.smoothing, self.hold_smoothing):
                if moved is not None:
                    rigid[moved[0]] = -1
            self.mush = kdelta_mush.DeltaMush(skin.bind_points, self.triangles, skin.settings.relax_iterations,
                                         rigid_joint=rigid, vertex_faces=vertex_faces)

    #: arm:slideFoldRegion "elbow": the skin within this many humerus lengths of the elbow (UH)
    #: at rest. It takes in the whole crease of the sample's and MakeHuman's weights (crossing
    #: faces at full flexion as with the limit everywhere: the sample's 46, MakeHuman's mean
    #: build 34, where the blend band alone leaves 109 and 74), and not the armpit, about one
    #: humerus length away.
    FOLD_ELBOW_REACH = 0.5
    #: arm:slideFoldRegion "contact": the elbow contact's rows and this many edge rings around
    #: them. The contact's rows alone leave sliding to fold the edge of the layer they are
    #: compressed into (the sample at full flexion with a limit of 90: 148 crossing faces with
    #: three rings; LBS 238, no limit 743).
    FOLD_CONTACT_RINGS = 3

    def _fold_limit(self, rig: Rig, skin, edges: np.ndarray):
        """The fold limit for SkinSlide: one angle, or per vertex (180 where none). arm:slideFoldLimit
        holds where arm:slideFoldRegion says; on the elbow contact's region (after the contact is
        built) arm:elbowContactFoldLimit holds where it is the smaller."""
        settings = skin.settings
        contact_limit = settings.elbow_contact_fold_limit
        wanted = contact_limit < 180.0 or (settings.slide_fold_region == "contact" and settings.slide_fold_limit < 180.0)
        near = self._contact_region(skin, edges) if wanted and self.contact is not None else None
        limit = self._slide_fold_limit(rig, skin, near)
        if contact_limit >= 180.0 or near is None:
            return limit
        per_vertex = np.broadcast_to(np.asarray(limit, dtype=np.float64), (len(skin.points),)).copy()
        per_vertex[near] = np.minimum(per_vertex[near], contact_limit)
        return per_vertex

    def _contact_region(self, skin, edges: np.ndarray) -> np.ndarray:
        """(n,) bool: the rows the elbow's contact may move and FOLD_CONTACT_RINGS edge rings around them."""
        near = np.zeros(len(skin.points), dtype=bool)
        near[self.contact.rows] = True
        for _ in range(self.FOLD_CONTACT_RINGS):
            near[edges[near[edges[:, 0]] | near[edges[:, 1]]].ravel()] = True
        return near

    def _slide_fold_limit(self, rig: Rig, skin, contact_region: np.ndarray | None):
        """arm:slideFoldLimit on arm:slideFoldRegion: one angle, or per vertex (180 outside the
        region); contact_region: _contact_region's mask, None without a contact."""
        limit = skin.settings.slide_fold_limit
        region = skin.settings.slide_fold_region
        if limit >= 180.0 or region == "skin":
            return limit
        if region == "contact":
            return 180.0 if contact_region is None else np.where(contact_region, limit, 180.0)
        roles = rig.skeleton_settings.roles
        gh, uh = roles.get("GH", ""), roles.get("UH", "")
        if gh not in rig.joints or uh not in rig.joints:
            return 180.0
        bind = rig.bind_transforms[:, 3, :3]
        elbow = bind[rig.joints.index(uh)]
        humerus = float(np.linalg.norm(elbow - bind[rig.joints.index(gh)]))
        near = np.linalg.norm(skin.bind_points - elbow, axis=1) < self.FOLD_ELBOW_REACH * humerus
        return np.where(near, limit, 180.0)

    def _weight_below(self, rig: Rig, joint: str) -> np.ndarray:
        """(n,) each vertex's skinning weight on ``joint`` and every joint below it (for GH the
        limb: twist helpers, elbow, wrist, hand), which UsdSkel's joint paths name as the joint's
        path and the paths under it."""
        below = np.array([j == joint or j.startswith(joint + "/") for j in rig.joints])
        weights = self.prepared.joint_weights.astype(np.float64, copy=False)  # (summed in float64)
        return (weights * below[self.mapper[self.prepared.joint_indices]]).sum(axis=1)

    def _upper_arm_hold(self, rig: Rig, skin):
        """(LimbHold of the upper arm, the humerus's joint index), or (None, -1) without GH and UH roles."""
        roles = rig.skeleton_settings.roles
        gh, uh = roles.get("GH", ""), roles.get("UH", "")
        if gh not in rig.joints or uh not in rig.joints:
            return None, -1
        g, u = rig.joints.index(gh), rig.joints.index(uh)
        bind = rig.bind_transforms[:, 3, :3]
        if not np.linalg.norm(bind[u] - bind[g]) > COINCIDENT_JOINTS_REL * max(1.0, float(np.abs(bind).max())):
            return None, -1  # one joint for both roles: no humerus to hold the skin about
        hold = klimb.LimbHold(skin.bind_points, self.triangles, bind[g], bind[u], self._weight_below(rig, gh))
        return (hold, g) if hold.rows.size else (None, -1)

    def _elbow_contact(self, rig: Rig, skin, edges: np.ndarray):
        """(ElbowContact of this skin, the humerus's joint index), or (None, -1) without GH, UH and RA roles."""
        roles = rig.skeleton_settings.roles
        gh, uh, ra = roles.get("GH", ""), roles.get("UH", ""), roles.get("RA", "")
        if gh not in rig.joints or uh not in rig.joints or ra not in rig.joints:
            return None, -1
        g, u, r = rig.joints.index(gh), rig.joints.index(uh), rig.joints.index(ra)
        bind = rig.bind_transforms[:, 3, :3]
        size = COINCIDENT_JOINTS_REL * max(1.0, float(np.abs(bind).max()))
        if not (np.linalg.norm(bind[u] - bind[g]) > size and np.linalg.norm(bind[r] - bind[u]) > size):
            return None, -1
        self.contact_wrist, self.contact_wrist_bind, self.contact_elbow = r, bind[r], u
        contact = kcontact.ElbowContact(skin.bind_points, edges, bind[g], bind[u], bind[r],
                                        self._weight_below(rig, uh), self._weight_below(rig, gh))
        return (contact, g) if contact.rows.size else (None, -1)

    #: The upper arm's hold (arm:limbHold) is averaged over this many median skin edge lengths.
    HOLD_SMOOTHING_EDGES = 2.5
    #: The local (muscle) displacement is averaged over this many median skin edge lengths
    #: around each vertex, in the rest pose (see points()).
    LOCAL_SMOOTHING_EDGES = 2.5

    def _local_smoothing(self, skin, edges: np.ndarray):
        """(rows, bound rows, weights) of kskinning.displacement_smoothing over this skin's bound vertices
        (the tissue layer's, ktissue.TissueLayer, where the skin authors a tissue thickness)."""
        bound = np.unique(np.concatenate([subset.rows for subset in self.subsets.values()]))
        if skin.tissue_thickness is not None and skin.tissue_thickness.any():
            # the fatty tissue layer (primvars:arm:tissueThickness): a kernel wider where it is
            # thicker, and its damping (kernels/tissue.py); without it, plain smoothing
            self.tissue = ktissue.TissueLayer(skin.bind_points, edges, bound, self.LOCAL_SMOOTHING_EDGES,
                                              skin.tissue_thickness, skin.settings.tissue_stiffness_length,
                                              movable=None if skin.eligibility is None else skin.eligibility.max(axis=0) > 0)
            return self.tissue.smoothing
        return kskinning.displacement_smoothing(skin.bind_points, edges, bound, self.LOCAL_SMOOTHING_EDGES)

    def points(self, skinning: np.ndarray, shapes: list, time: float = 0.0) -> np.ndarray:
        """(n, 3) skeleton-space points: global skinning blended with the muscles' local motion."""
        xforms = skinning if self.identity_mapper else skinning[self.mapper]
        if self.global_skinning is None:
            points = kskinning.skin_prepared_lbs(self.prepared, xforms)
        else:
            points = self.global_skinning.points(xforms, time)
        if self.hold is not None:
            # Before the muscles: they add their bulge to the upper arm's held shape. The hold's
            # move is averaged over a rest-space neighbourhood like the muscles' (below): each
            # vertex's weight follows its own depth, and two ends of a short edge sunk to
            # different depths would otherwise be held by very different amounts (on a coarse
            # humanoid, a 4.3x edge stretch where LBS has 2.0x).
            held = self.hold.apply(points, skinning[self.hold_joint])
            if held is not points:  # (points is skinning's fresh array: changed in place here and below)
                region, rows, weights = self.hold_smoothing
                move = held[rows] - points[rows]
                del held  # a whole skin's copy, not to be carried through the passes below
                points[region] += weights @ move
        if self.smoothing is not None:
            # (fancy indexing copies: these stay skinning's while points changes below)
            global_region = points[self.smoothing[0]]
            global_bound = points[self.smoothing[1]]
        for m, subset in self.subsets.items():
            rest_shape, shape_now = shapes[m]
            glob = points[subset.rows]
            last = self._last_local.get(m)
            if last is not None and last[0] is shape_now and np.array_equal(last[1], glob):
                # the same muscle shape object (Evaluator.muscle_state: a joint holding still)
                # and the same skinned vertices as this subset's last frame: the same result
                points[subset.rows] = last[2]
                continue
            if self.bulge:
                # Joint motion from skinning, shape change from the muscle (see ArmSkinAPI):
                # the vertex rebuilt on the muscle minus rebuilt on it with its rest sizes
                # (kmuscles.with_sizes_of). The projection only pushes out: skin that skinning
                # drove into the muscle comes back to its rest field value, but where muscle
                # and skin move apart (a muscle spanning two joints against skin weighted to
                # one) the skin is not dragged after the muscle.
                local, moved = reconstruct_with_rest_sizes(rest_shape, shape_now, subset.element, subset.coords)
                local = glob + (local - moved)
                inside = np.flatnonzero(shape_now.field(local) > subset.target)
                if inside.size:
                    local[inside] = project_to_level(shape_now, local[inside], subset.target[inside])
            else:
                local = project_to_level(shape_now, reconstruct(rest_shape, shape_now, subset.element, subset.coords),
                                         subset.target)
            blended = glob + subset.weight * (local - glob)
            points[subset.rows] = blended
            # whole, as one entry (threads evaluating frames at once read a consistent one)
            self._last_local[m] = (shape_now, glob, blended)
        if self.smoothing is not None:
            # The local displacement (skin minus skinning) averaged over a small rest-space
            # neighbourhood (unbound vertices there count with 0): where skinning folds the skin
            # into a muscle (a deep elbow crease), neighbouring vertices are pushed out by very
            # different amounts, and the edge between them stretches more than plain skinning
            # stretches it. A kernel in space, not over mesh neighbours, so that the short edges
            # of an irregular mesh get nearly equal displacements at both ends. Zero displacement
            # stays zero: exact at rest, and the skin away from the muscles is skinning's. A tissue
            # layer spreads and damps it (kernels/tissue.py).
            region, bound, weights = self.smoothing
            move = weights @ (points[bound] - global_bound)
            points[region] = global_region + (move if self.tissue is None else self.tissue.damp(move))
        # (points is this frame's own array from skinning on: Delta-Mush and sliding write
        # their results into it rather than into copies)
        if self.mush is not None:
            points = self.mush.apply(points, xforms, overwrite=True)
        if self.contact is not None:
            # After Delta-Mush (which would smooth the forearm's skin back into the upper arm)
            # and before sliding (which spreads the layer's squash): the sample at full
            # flexion crosses 46 faces this way, 154 before Delta-Mush, 93 after sliding.
            wrist = skinning[self.contact_wrist]
            points = self.contact.apply(points, skinning[self.contact_joint], skinning[self.contact_elbow],
                                        self.contact_wrist_bind @ wrist[:3, :3] + wrist[3, :3])
        if self.slide is not None:
            points = self.slide.apply(points, overwrite=True)
        return points


def exact_muscle_state(muscle: BoundMuscle, m_origin: np.ndarray, m_insertion: np.ndarray,
                       volume_mode: str | None = None, activation: float = 0.0, *, with_points: bool = True,
                       rtol: float = VOLUME_RTOL):
    """(shape_now, preview points (p, 3), volume, paper volume, scale) of a BoundMuscle for its
    origin and insertion skinning transforms (4, 4): the paper's rule, the contraction at
    ``activation`` in [0, 1], then (trueVolume) the hold, to ``rtol`` of the rest volume;
    volume_mode overrides arm:volumeMode. with_points=False: the held state without its preview
    where the hold does not move it (points None; the paper rule's volume is the preview's, so
    it keeps it)."""
    spec = muscle.spec
    paper = kmuscles.deform_muscle(
        muscle.shape, spec.origin_point, spec.insertion_point, m_origin, m_insertion,
        mode=spec.interpolation, fractions=muscle.fractions,
    )
    shortening = activation * spec.max_shortening
    if shortening > 0.0:
        # the belly shortens between attachments the joints hold (kernels/contraction.py)
        paper = kcontraction.contract(
            paper, spec.origin_point @ m_origin[:3, :3] + m_origin[3, :3],
            spec.insertion_point @ m_insertion[:3, :3] + m_insertion[3, :3], shortening)
    mode = volume_mode or spec.volume_mode
    if mode == "trueVolume" and shortening > 0.0 and not isinstance(paper, kmuscles.EllipsoidShape):
        # a contracted chain or sheet is far from the radii the lattice's volume ratios are
        # accurate for (0.93 to 1.07 of rest; volume_hold.py): the true volume at the
        # preview's spacing holds it (0.2 % at full activation where the lattice leaves 0.4 %)
        held = khold.hold_volume(muscle.preview, muscle.shape, paper, method="polygonize",
                                 with_points=with_points, rtol=rtol)
        return held.shape, held.points, held.volume, held.paper_volume, held.scale
    if mode == "trueVolume":
        held = khold.hold_volume(muscle.preview, muscle.shape, paper, with_points=with_points, rtol=rtol)
        return held.shape, held.points, held.volume, held.paper_volume, held.scale
    points, volume = kpreview.preview_volume(muscle.preview, muscle.shape, paper)
    return paper, points, volume, volume, 1.0


#: Evaluator(previews=...): what a frame gives of the muscles' preview meshes.
PREVIEW_MODES = ("animated", "rest", "none")


class Evaluator:
    """Evaluates a bound rig at any time; ``evaluate(time)`` writes nothing.

    muscles=False gives the global deformation only (plain linear blend
    skinning with the rig's weights), for comparisons and benchmarks.
    volume_mode overrides every muscle's arm:volumeMode when given.
    previews (PREVIEW_MODES): "animated" moves every muscle's preview mesh with its
    held shape; "rest" carries the rest preview rigidly with the muscle's origin
    joint (no projection, no fold relaxation); "none" gives no previews
    (FrameResult.muscle_points and the volumes empty: the bake writes none). The
    skin follows the held muscles in every mode.
    """

    def __init__(self, bound: BoundRig, *, muscles: bool = True, volume_mode: str | None = None,
                 previews: str = "animated"):
        if not isinstance(bound, BoundRig):
            raise TypeError(f"Evaluator takes a BoundRig (usdarm.binding.bind(rig)), not {type(bound).__name__}")
        if previews not in PREVIEW_MODES:
            raise ValueError(f"unknown previews {previews!r}; expected one of {PREVIEW_MODES}")
        self.bound = bound
        self.rig = rig = bound.rig
        self.muscles = bound.muscles
        self.use_muscles = muscles
        self.volume_mode = volume_mode
        self.previews = previews
        self.skins = [_SkinEvaluator(rig, skin, muscles=muscles) for skin in bound.skins]
        self.skel_to_root = rig.skel_to_root
        # muscle states in their origin joint's frame, by quantized relative transform (see
        # muscle_state); a few per muscle, least recently used dropped
        self._relative_states: dict[int, collections.OrderedDict] = {
            id(m): collections.OrderedDict() for m in bound.muscles}
        self._sizes = {id(m): max(1.0, float(np.abs(m.preview.rest_points).max(initial=0.0))) for m in bound.muscles}
        # per muscle, (state, origin transform's bytes, moved shape) of its last rigid-origin
        # call (muscle_state); each entry replaced whole, so threads read a consistent one
        self._last_moved: dict[int, tuple] = {}
        # per muscle, its preview's vertex adjacency (arm:muscleContainment), built when first needed
        self._preview_neighbours: dict[int, tuple] = {}

    #: A float-authored origin transform's projective corner (0, 0, 0, 1) is taken as exact
    #: within this (MakeHuman's upper arm: 1 - 2e-16); the state is moved by the rotation and
    #: translation alone, as deform_muscle reads them.
    PROJECTIVE_TOLERANCE = 1e-12
    #: Muscle states kept per muscle (the same relative pose recurs while a joint holds still).
    RELATIVE_STATES_KEPT = 8
    #: Relative transforms are rounded to this (translations: times the muscle's size) before a
    #: state is computed from them: 2^-40, about 1e-12.
    RELATIVE_QUANTUM = 2.0**-40
    def muscle_state(self, muscle: BoundMuscle, skinning: np.ndarray, activation: float = 0.0):
        """(shape_now, preview points (p, 3) skel space, volume, paper volume, scale) of one muscle.

        activation: the muscle's arm:activation in [0, 1] at this time (0: shaped by the joints
        alone); a state is kept per activation as well as per relative pose.

        With a rigid origin transform M_o, a muscle's deformation is a function of its
        insertion's transform relative to its origin, D = M_i M_o^-1, alone, carried by M_o:
        every control point is ((1 - t) p + t p D) M_o (rigidBlend) or (p + t (i D - i)) M_o
        (translate), and the paper's rule,
        the volume hold and the preview depend on lengths, areas and field values that M_o
        keeps. So the state is computed in the origin's frame (origin transform identity,
        insertion D rounded to RELATIVE_QUANTUM) and moved by M_o; it is a function of the
        rounded D only, whatever frame asks first, and is reused while D recurs (the shoulder's
        muscles while only the elbow moves, the elbow's while it holds its angle). A state of a
        muscle at zero activation that its pose table holds (BoundMuscle.table, muscle_tables)
        is interpolated there instead of held. Other muscles are evaluated in place.
        """
        spec = muscle.spec
        m_origin, m_insertion = skinning[muscle.origin_joint], skinning[muscle.insertion_joint]
        rotation = m_origin[:3, :3]
        # rigid as Delta-Mush's restriction takes it (kdelta_mush.rigid_transforms: orthonormal to
        # 1e-6, which joint transforms authored in float, ~1e-7, pass; moving a state by such a
        # transform changes a 30 cm muscle's lengths by 3e-5 cm, below the float32 points
        # written), with the projective column (0, 0, 0) exactly and its corner 1 within
        # PROJECTIVE_TOLERANCE: the state is moved by the rotation and translation alone
        rigid_origin = (
            spec.interpolation in ("rigidBlend", "translate")
            and np.array_equal(m_origin[:3, 3], [0.0, 0.0, 0.0])
            and abs(m_origin[3, 3] - 1.0) <= self.PROJECTIVE_TOLERANCE
            and bool(kdelta_mush.rigid_transforms(m_origin)[0])
        )
        if not rigid_origin:
            return self._muscle_state_at(muscle, m_origin, m_insertion, activation)
        inverse = np.eye(4)
        inverse[:3, :3] = rotation.T
        inverse[3, :3] = -m_origin[3, :3] @ rotation.T
        relative = m_insertion @ inverse
        size = self._sizes[id(muscle)]
        quantum = np.array([[1.0] * 4] * 3 + [[size, size, size, 1.0]]) * self.RELATIVE_QUANTUM
        key = np.round(relative / quantum).astype(np.int64)
        name = key.tobytes() if activation == 0.0 else key.tobytes() + np.float64(activation).tobytes()
        states = self._relative_states[id(muscle)]
        state = states.get(name)
        if state is None:
            state = None
            if activation == 0.0:
                state = self._tabulated_state(muscle, key * quantum)
            if state is None:
                state = self._muscle_state_at(muscle, np.eye(4), key * quantum, activation)
            states[name] = state
            while len(states) > self.RELATIVE_STATES_KEPT:
                states.popitem(last=False)
        else:
            states.move_to_end(name)
        shape, points, volume, paper_volume, scale = state
        # the same state under the same origin transform as this muscle's last call (a joint
        # holding still): the same moved shape object, whose kept packings (the sheets'
        # shells) and the skin's rebuilt vertices (_SkinEvaluator.points) are then reused
        origin = m_origin.tobytes()
        last = self._last_moved.get(id(muscle))
        if last is not None and last[0] is state and last[1] == origin:
            moved = last[2]
        else:
            moved = kmuscles.moved_shape(shape, m_origin)
            self._last_moved[id(muscle)] = (state, origin, moved)
        return moved, None if points is None else points @ rotation + m_origin[3, :3], volume, paper_volume, scale

    def _tabulated_state(self, muscle: BoundMuscle, relative: np.ndarray):
        """The state interpolated in the muscle's pose table (BoundMuscle.table), or None: no
        table, one held with another volume mode, or a pose outside it."""
        table = muscle.table
        if table is None or table.volume_mode != (self.volume_mode or muscle.spec.volume_mode):
            return None
        return table.state(muscle, relative, with_points=self.previews == "animated")

    def _muscle_state_at(self, muscle: BoundMuscle, m_origin: np.ndarray, m_insertion: np.ndarray,
                         activation: float = 0.0):
        """muscle_state for given origin and insertion skinning transforms."""
        return exact_muscle_state(muscle, m_origin, m_insertion, self.volume_mode, activation,
                                  with_points=self.previews == "animated")

    #: arm:muscleContainment "skin": a preview vertex outside the skin is pushed this many of its
    #: preview's grid cells inside it (kcontain.contain's margin): clear of the skin by more than
    #: the offset that restores the preview's volume after the push (0.001-0.002 cells on the
    #: sample and MakeHuman's mean build at full flexion).
    CONTAIN_MARGIN_CELLS = 0.25

    def _contain(self, muscle_points: list, skin_points: np.ndarray, triangles: np.ndarray) -> list:
        """Skeleton-space preview points kept inside one skin's skeleton-space points
        (arm:muscleContainment "skin", kernels/contain.py), each preview's mesh volume as given."""
        surface = kdistance.prepare_surface(skin_points, triangles)  # once per frame, for every muscle
        # one query for every preview's vertices; only the previews with one outside are contained
        outside = kdistance.closest_points(None, None, np.concatenate(muscle_points), surface=surface)[1] > 0.0
        ends = np.cumsum([len(points) for points in muscle_points])
        out = []
        for muscle, points, end in zip(self.muscles, muscle_points, ends):
            if outside[end - len(points):end].any():
                neighbours = self._preview_neighbours.get(id(muscle))
                if neighbours is None:  # the preview's topology is constant: built once
                    neighbours = kcontain.adjacency(muscle.preview_triangles, len(points))
                    self._preview_neighbours[id(muscle)] = neighbours
                points = kcontain.contain(points, muscle.preview_triangles, skin_points, triangles,
                                          margin=self.CONTAIN_MARGIN_CELLS * muscle.preview.spacing,
                                          surface=surface, neighbours=neighbours)
            out.append(points)
        return out

    def evaluate(self, time: float) -> FrameResult:
        """The skin and muscle preview points at ``time`` (a time code); nothing is written."""
        rig = self.rig
        skinning = rig.skinning_transforms(time)
        activations = rig.muscle_activations(time)
        shapes, muscle_points, volumes, paper_volumes, scales = [], [], [], [], []
        for m, muscle in enumerate(self.muscles if self.use_muscles else ()):  # muscles=False: global only
            shape_now, points, volume, paper_volume, scale = self.muscle_state(muscle, skinning, float(activations[m]))
            shapes.append((muscle.shape, shape_now))
            scales.append(scale)
            if self.previews == "none":
                continue
            if self.previews == "rest":
                origin = skinning[muscle.origin_joint]
                points = muscle.preview.rest_points @ origin[:3, :3] + origin[3, :3]
            muscle_points.append(points)  # skeleton space until the skins below have contained them
            volumes.append(volume)
            paper_volumes.append(paper_volume)
        skin_points, skin_normals = [], []
        for evaluator in self.skins:
            skel_points = evaluator.points(skinning, shapes, time)
            if muscle_points and evaluator.contains_muscles:
                muscle_points = self._contain(muscle_points, skel_points, evaluator.triangles)
            local = _transform(skel_points, evaluator.skin.skel_to_local)
            skin_points.append(local)
            if evaluator.skin.has_normals:
                normals = kmeshes.vertex_normals(local, evaluator.triangles)
                if evaluator.skin.normals_interpolation == "faceVarying":
                    normals = normals[evaluator.skin.face_vertex_indices]
                skin_normals.append(normals)
            else:
                skin_normals.append(None)
        return FrameResult(
            time=float(time),
            skin_points=skin_points,
            skin_normals=skin_normals,
            muscle_points=[_transform(points, self.skel_to_root) for points in muscle_points],
            muscle_volumes=np.array(volumes, dtype=np.float64),
            paper_volumes=np.array(paper_volumes, dtype=np.float64),
            muscle_scales=np.array(scales, dtype=np.float64),
            muscle_shapes=[s for _, s in shapes],
        )
