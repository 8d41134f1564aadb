"""One time -> skin points and muscle preview points. Writes nothing.

Per frame, in one direction:

    skeleton pose (skinning transforms)
    -> muscles: attachments follow their joints, the paper's volume rule,
       then (trueVolume) the radius scale that restores the rest volume
    -> skin: global = linear blend skinning with the UsdSkel weights, the upper
       arm's sunken skin brought back (arm:limbHold);
       local = each bound vertex rebuilt from its rest parameters on the
       deformed muscle and projected to its target field value;
       skin = global + local_weight * (local - global)
       -> Delta-Mush (arm:relaxIterations), then skin sliding (arm:slideIterations)

The Evaluator holds the frame-independent part (prepared skinning, bound
vertex subsets) and a rig that is already bound (usdarm.binding.bind_rig).
"""

from __future__ import annotations

import collections
from dataclasses import dataclass, field

import numpy as np

from .kernels import limb_hold as klimb
from .kernels import meshes as kmeshes
from .kernels import muscles as kmuscles
from .kernels import relax as krelax
from .kernels import skin_slide as kslide
from .kernels import skinning as kskinning
from .kernels import volume as kvolume
from .kernels.parameterize import project_to_level, reconstruct
from .rig import Muscle, Rig, Skin


@dataclass
class FrameResult:
    """Everything a bake writes for one time.

    skin_points: per rig skin, (n, 3) float64 in the mesh's local space.
    skin_normals: per skin, (n, 3) or None (only where the input authors normals).
    muscle_points: per rig muscle, (p, 3) preview points in the SkelRoot's space.
    muscle_volumes: (M,) true volume of each muscle (preview mesh volume).
    paper_volumes: (M,) the volume the paper's rule alone would give.
    muscle_scales: (M,) radius scale applied on top of the paper's rule (1: none).
    """

    time: float
    skin_points: list[np.ndarray]
    skin_normals: list[np.ndarray | None]
    muscle_points: list[np.ndarray] = field(default_factory=list)
    muscle_volumes: np.ndarray = field(default_factory=lambda: np.zeros(0))
    paper_volumes: np.ndarray = field(default_factory=lambda: np.zeros(0))
    muscle_scales: np.ndarray = field(default_factory=lambda: np.zeros(0))
    muscle_shapes: list = field(default_factory=list)


def preview_topology(muscle: Muscle) -> tuple[np.ndarray, np.ndarray]:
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
    def __init__(self, rig: Rig, skin: Skin, *, muscles: bool):
        binding = skin.binding
        self.skin = skin
        self.prepared = kskinning.prepare_lbs(skin.points, binding.joint_indices, binding.joint_weights, skin.geom_bind)
        self.mapper = skin.joint_mapper
        self.identity_mapper = np.array_equal(self.mapper, np.arange(len(rig.joints)))
        self.triangles = kmeshes.triangulate_faces(skin.face_vertex_counts, skin.face_vertex_indices)[0]
        self.subsets: dict[int, _LocalSubset] = {}
        self.mush = None
        self.slide = None
        self.smoothing = None
        self.hold = self.hold_smoothing = None
        # kernels.contact_skin.ContactSkin or None: applied last (not authored; off by default)
        self.contact = None
        if not muscles or skin.settings is None or binding.muscle_index is None:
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
        # the triangles around each vertex, for sliding's and Delta-Mush's normals: built once
        vertex_faces = (kmeshes.vertex_triangles(self.triangles, len(skin.points))
                        if skin.settings.slide_iterations > 0 or skin.settings.relax_iterations > 0 else None)
        if skin.settings.slide_iterations > 0:
            self.slide = kslide.SkinSlide(skin.bind_points, edges, self.triangles, skin.settings.slide_iterations,
                                          vertex_faces=vertex_faces)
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
            self.mush = krelax.DeltaMush(skin.bind_points, self.triangles, skin.settings.relax_iterations,
                                         rigid_joint=rigid, vertex_faces=vertex_faces)

    def _upper_arm_hold(self, rig: Rig, skin: Skin):
        """(LimbHold of the upper arm, the humerus's joint index), or (None, -1) without GH and UH roles."""
        roles = rig.skeleton_settings.roles
        gh, uh = roles.get("GH", ""), roles.get("UH", "")
        if gh not in rig.joints or uh not in rig.joints:
            return None, -1
        g, u = rig.joints.index(gh), rig.joints.index(uh)
        bind = rig.bind_transforms[:, 3, :3]
        if not np.linalg.norm(bind[u] - bind[g]) > 1e-9 * max(1.0, float(np.abs(bind).max())):
            return None, -1  # one joint for both roles: no humerus to hold the skin about
        # The limb's joints: GH and every joint below it (twist helpers, elbow, wrist, hand), which
        # UsdSkel's joint paths name as GH's path and the paths under it.
        below = np.array([j == gh or j.startswith(gh + "/") for j in rig.joints])
        joints = self.mapper[self.prepared.joint_indices]
        limb_weight = (self.prepared.joint_weights * below[joints]).sum(axis=1)
        hold = klimb.LimbHold(skin.bind_points, self.triangles, bind[g], bind[u], limb_weight)
        return (hold, g) if hold.rows.size else (None, -1)

    #: The upper arm's hold (arm:limbHold) is averaged over this many median skin edge lengths.
    HOLD_SMOOTHING_EDGES = 2.5
    #: The local (muscle) displacement is averaged over this many median skin edge lengths
    #: around each vertex, in the rest pose (see points()).
    LOCAL_SMOOTHING_EDGES = 2.5

    def _local_smoothing(self, skin: Skin, edges: np.ndarray):
        """(rows, bound rows, weights) of kskinning.displacement_smoothing over this skin's bound vertices."""
        bound = np.unique(np.concatenate([subset.rows for subset in self.subsets.values()]))
        return kskinning.displacement_smoothing(skin.bind_points, edges, bound, self.LOCAL_SMOOTHING_EDGES)

    def points(self, skinning: np.ndarray, shapes: list) -> np.ndarray:
        """(n, 3) skeleton-space points: global skinning blended with the muscles' local motion."""
        xforms = skinning if self.identity_mapper else skinning[self.mapper]
        points = kskinning.skin_prepared_lbs(self.prepared, xforms)
        if self.hold is not None:
            # Before the muscles: they add their bulge to the upper arm's held shape. The hold's
            # move is averaged over a rest-space neighbourhood like the muscles' (below): each
            # vertex's weight follows its own depth, and two ends of a short edge sunk to
            # different depths would otherwise be held by very different amounts (the coarse
            # humanoid: 4.3x stretch where LBS has 2.0x; averaged 2.03x).
            held = self.hold.apply(points, skinning[self.hold_joint])
            if held is not points:  # (points is skinning's fresh array: changed in place here and below)
                region, rows, weights = self.hold_smoothing
                move = held[rows] - points[rows]
                del held  # a whole skin's copy, not to be carried through the passes below
                points[region] += weights @ move
        if self.smoothing is not None:
            global_region = points[self.smoothing[0]].copy()
            global_bound = points[self.smoothing[1]].copy()
        for m, subset in self.subsets.items():
            rest_shape, shape_now = shapes[m]
            glob = points[subset.rows]
            local = reconstruct(rest_shape, shape_now, subset.element, subset.coords)
            if self.bulge:
                # Joint motion from skinning, shape change from the muscle (see ArmSkinAPI).
                # The projection only pushes out: skin that skinning drove into the muscle
                # comes back to its rest field value, but where muscle and skin move apart
                # (a muscle spanning two joints against skin weighted to one) the skin is
                # not dragged after the muscle.
                moved = reconstruct(rest_shape, kmuscles.with_sizes_of(shape_now, rest_shape), subset.element,
                                    subset.coords)
                local = glob + (local - moved)
                inside = np.flatnonzero(shape_now.field(local) > subset.target)
                if inside.size:
                    local[inside] = project_to_level(shape_now, local[inside], subset.target[inside])
            else:
                local = project_to_level(shape_now, local, subset.target)
            points[subset.rows] = glob + subset.weight * (local - glob)
        if self.smoothing is not None:
            # The local displacement (skin minus skinning) averaged over a small rest-space
            # neighbourhood (unbound vertices there count with 0): where skinning folds the skin
            # into a muscle (a deep elbow crease), neighbouring vertices are pushed out by very
            # different amounts, and the edge between them stretches more than plain skinning
            # stretches it. A kernel in space, not over mesh neighbours, so that the short edges
            # of an irregular mesh get nearly equal displacements at both ends. Zero displacement
            # stays zero: exact at rest, and the skin away from the muscles is skinning's.
            region, bound, weights = self.smoothing
            points[region] = global_region + weights @ (points[bound] - global_bound)
        if self.mush is not None:
            points = self.mush.apply(points, xforms)
        if self.slide is not None:
            points = self.slide.apply(points)
        if self.contact is not None:
            points = self.contact.apply(points, xforms)
        return points


class Evaluator:
    """Evaluates a bound rig at any time; ``evaluate(time)`` writes nothing.

    muscles=False gives the global deformation only (plain linear blend
    skinning with the rig's weights), for comparisons and benchmarks.
    volume_mode overrides every muscle's arm:volumeMode when given.
    """

    def __init__(self, rig: Rig, *, muscles: bool = True, volume_mode: str | None = None):
        self.rig = rig
        self.use_muscles = muscles
        self.volume_mode = volume_mode
        for m in rig.muscles:
            if m.rest is None:
                raise ValueError("the rig is not bound: call usdarm.binding.bind_rig(rig) first")
        self.skins = [_SkinEvaluator(rig, skin, muscles=muscles) for skin in rig.skins]
        self.skel_to_root = rig.skel_to_root
        # muscle states in their origin joint's frame, by quantized relative transform (see
        # muscle_state); a few per muscle, least recently used dropped
        self._relative_states: dict[int, collections.OrderedDict] = {id(m): collections.OrderedDict() for m in rig.muscles}
        self._sizes = {id(m): max(1.0, float(np.abs(m.rest.preview.rest_points).max(initial=0.0))) for m in rig.muscles}

    #: Muscle states kept per muscle (the same relative pose recurs while a joint holds still).
    RELATIVE_STATES_KEPT = 8
    #: Relative transforms are rounded to this (translations: times the muscle's size) before a
    #: state is computed from them: 2^-40, about 1e-12.
    RELATIVE_QUANTUM = 2.0**-40
    def muscle_state(self, muscle: Muscle, skinning: np.ndarray):
        """(shape_now, preview points (p, 3) skel space, volume, paper volume, scale) of one muscle.

        With a rigid origin transform M_o, a muscle's deformation is a function of its
        insertion's transform relative to its origin, D = M_i M_o^-1, alone, carried by M_o:
        every control point is ((1 - t) p + t p D) M_o (rigidBlend) or (p + t (i D - i)) M_o
        (translate), and the paper's rule,
        the volume hold and the preview depend on lengths, areas and field values that M_o
        keeps. So the state is computed in the origin's frame (origin transform identity,
        insertion D rounded to RELATIVE_QUANTUM) and moved by M_o; it is a function of the
        rounded D only, whatever frame asks first, and is reused while D recurs (the shoulder's
        muscles while only the elbow moves, the elbow's while it holds its angle). Other
        muscles are evaluated in place.
        """
        rest = muscle.rest
        spec = muscle.spec
        m_origin, m_insertion = skinning[muscle.origin_joint], skinning[muscle.insertion_joint]
        rotation = m_origin[:3, :3]
        # rigid as Delta-Mush's restriction takes it (krelax.RIGID_TOLERANCE, 1e-6: joint
        # transforms authored in float, every third-party asset's, are orthonormal to ~1e-7, and
        # with 1e-12 no state of MakeHuman's rig was ever reused; moving a state by such a
        # transform changes its lengths by 3e-5 cm on a 30 cm muscle, below the float32 points
        # written), with the projective column exactly (0, 0, 0, 1): the state is moved by the
        # rotation and translation alone
        rigid_origin = (
            spec.interpolation in ("rigidBlend", "translate")
            and np.array_equal(m_origin[:3, 3], [0.0, 0.0, 0.0]) and m_origin[3, 3] == 1.0
            and bool(krelax.rigid_transforms(m_origin)[0])
        )
        if not rigid_origin:
            return self._muscle_state_at(muscle, m_origin, m_insertion)
        inverse = np.eye(4)
        inverse[:3, :3] = rotation.T
        inverse[3, :3] = -m_origin[3, :3] @ rotation.T
        relative = m_insertion @ inverse
        size = self._sizes[id(muscle)]
        quantum = np.array([[1.0] * 4] * 3 + [[size, size, size, 1.0]]) * self.RELATIVE_QUANTUM
        key = np.round(relative / quantum).astype(np.int64)
        states = self._relative_states[id(muscle)]
        state = states.get(key.tobytes())
        if state is None:
            state = self._muscle_state_at(muscle, np.eye(4), key * quantum)
            states[key.tobytes()] = state
            while len(states) > self.RELATIVE_STATES_KEPT:
                states.popitem(last=False)
        else:
            states.move_to_end(key.tobytes())
        shape, points, volume, paper_volume, scale = state
        return (
            kvolume.moved_shape(shape, m_origin), points @ rotation + m_origin[3, :3],
            volume, paper_volume, scale,
        )

    def _muscle_state_at(self, muscle: Muscle, m_origin: np.ndarray, m_insertion: np.ndarray):
        """muscle_state for given origin and insertion skinning transforms."""
        rest = muscle.rest
        spec = muscle.spec
        paper = kmuscles.deform_muscle(
            rest.shape, spec.origin_point, spec.insertion_point, m_origin, m_insertion,
            mode=spec.interpolation, fractions=rest.fractions,
        )
        mode = self.volume_mode or spec.volume_mode
        if mode == "trueVolume":
            held = kvolume.hold_volume(rest.preview, rest.shape, paper)
            return held.shape, held.points, held.volume, held.paper_volume, held.scale
        points, volume = kvolume.preview_volume(rest.preview, rest.shape, paper)
        return paper, points, volume, volume, 1.0

    def evaluate(self, time: float) -> FrameResult:
        rig = self.rig
        skinning = rig.skinning_transforms(time)
        shapes, muscle_points, volumes, paper_volumes, scales = [], [], [], [], []
        for muscle in rig.muscles if self.use_muscles else ():  # muscles=False: global only
            shape_now, points, volume, paper_volume, scale = self.muscle_state(muscle, skinning)
            shapes.append((muscle.rest.shape, shape_now))
            muscle_points.append(_transform(points, self.skel_to_root))
            volumes.append(volume)
            paper_volumes.append(paper_volume)
            scales.append(scale)
        skin_points, skin_normals = [], []
        for evaluator in self.skins:
            skel_points = evaluator.points(skinning, shapes)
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
            muscle_points=muscle_points,
            muscle_volumes=np.array(volumes, dtype=np.float64),
            paper_volumes=np.array(paper_volumes, dtype=np.float64),
            muscle_scales=np.array(scales, dtype=np.float64),
            muscle_shapes=[s for _, s in shapes],
        )
