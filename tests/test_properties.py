"""Properties of the whole evaluator on random valid rigs and random anatomical poses (hypothesis).

Random muscles of each kind (ellipsoid, chain, sheet: random size, placement around the arm, field
function, threshold and attachment mode) are bound to the tube of small_rigs, and random poses
inside anatomical ranges are evaluated on them and on the built-in sample. Properties:

- finite: every skin point, preview point and field value is finite at every pose;
- bounded: no skin vertex leaves its global (linear blend) position by more than three muscle
  cross-sections, and a vertex bound to no muscle takes exactly the global position;
- volume: with trueVolume every muscle keeps its rest volume within 1 %, as the bake reports it
  and as measured independently on a fine grid;
- identity: at the rest pose the skin is the rest skin (1e-5 of its bounding-box diagonal) and
  every muscle preview is its rest mesh;
- rigid invariance: moving the whole skeleton rigidly moves skin and muscles rigidly (both
  arm:interpolation modes);
- no hidden state: a time evaluates to the same numbers whatever was evaluated before.

Deterministic: ``derandomize=True`` (the examples are a function of each test's source code, no
example database) and no shrinking (a failure reports the example as found). For a deeper search,
USDARM_PROPERTY_EXAMPLES=N runs N examples per test instead of the defaults (40 takes minutes).

Poses are authored as new time samples on a stage whose rig is already built: the rig's UsdSkel
queries remember where each value comes from (default or time samples), not the values, so the
animation's rotations and translations are time-sampled before the rig is built (_tube_stage).
"""

from __future__ import annotations

import os

import numpy as np
import pytest
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st
from pxr import Gf, Usd, UsdSkel, Vt

from usdarm import authoring, binding, tokens
from usdarm.kernels import rotations as krotations
from usdarm.sample_arm import skeleton as sample_skeleton
from usdarm.sample_arm import stage as sample_stage
from usdarm.evaluate import Evaluator
from usdarm.kernels import meshes as kmeshes
from usdarm.kernels import polygonize as kpolygonize
from usdarm.rig import Rig

from small_rigs import JOINTS, make_tube_rig

SKEL = "/Arm/Skel"
MUSCLE = "/Arm/Muscles/Random"


def _examples(default: int) -> int:
    return int(os.environ.get("USDARM_PROPERTY_EXAMPLES", default))


def _settings(examples: int):
    # No shrinking: a failure reports the example as found (shrinking one costs minutes of evaluations).
    return settings(max_examples=_examples(examples), derandomize=True, database=None, deadline=None,
                    phases=[Phase.explicit, Phase.generate],
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large], print_blob=False)


def _floats(lo, hi):
    return st.floats(lo, hi, allow_nan=False, allow_infinity=False)


# --------------------------------------------------------------------------- rotations


def _quat(m: np.ndarray) -> Gf.Quatf:
    w, x, y, z = krotations.matrix_to_quat(m)
    return Gf.Quatf(float(w), Gf.Vec3f(float(x), float(y), float(z)))


def _rotation_zyx(angles) -> np.ndarray:
    """A rotation from three angles (degrees) about z, y, x."""
    a, b, c = angles
    return krotations.axis_rotation(2, a) @ krotations.axis_rotation(1, b) @ krotations.axis_rotation(0, c)


# --------------------------------------------------------------------------- the tube


def _tube_stage(*, frames: int = 1):
    """make_tube_rig without muscles, its animation's translations time-sampled (module doc)."""
    stage = make_tube_rig(frames=frames, muscles=False)
    anim = UsdSkel.Animation(stage.GetPrimAtPath(f"{SKEL}/Anim"))
    anim.GetTranslationsAttr().Set(anim.GetTranslationsAttr().Get(), 0)
    stage.SetEndTimeCode(0)
    return stage


def _tube_local(pose: dict, root: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(rotations (3, 3, 3), translations (3, 3)) joint-local, row-vector, for a tube pose.

    Elbow flexion folds the forearm towards +Z; the shoulder abducts about Z, flexes about X and
    twists about the arm's own axis; ``root`` (4, 4) moves the whole skeleton on top.
    """
    shoulder = (krotations.axis_rotation(1, pose["shoulder_twist"]) @ krotations.axis_rotation(0, -pose["shoulder_flexion"])
                @ krotations.axis_rotation(2, pose["shoulder_abduction"]))
    elbow = krotations.axis_rotation(0, -pose["elbow_flexion"])
    wrist = krotations.axis_rotation(0, -pose["wrist_flexion"]) @ krotations.axis_rotation(2, pose["wrist_deviation"])
    rotations = np.stack([shoulder, elbow, wrist])
    translations = np.array([[0.0, 0.0, 0.0], [0.0, -25.0, 0.0], [0.0, -25.0, 0.0]])
    if root is not None:
        rotations[0] = rotations[0] @ root[:3, :3]
        translations[0] = root[3, :3]
    return rotations, translations


def _author_pose(stage, anim_path: str, time: float, rotations: np.ndarray, translations: np.ndarray) -> None:
    anim = UsdSkel.Animation(stage.GetPrimAtPath(anim_path))
    anim.GetRotationsAttr().Set(Vt.QuatfArray([_quat(r) for r in rotations]), time)
    anim.GetTranslationsAttr().Set(Vt.Vec3fArray.FromNumpy(np.asarray(translations, dtype=np.float32)), time)


@st.composite
def tube_poses(draw):
    """Anatomical ranges: elbow 0-140, shoulder abduction 0-120, flexion -30-90, twist +-45, wrist."""
    return dict(
        elbow_flexion=draw(_floats(0.0, 140.0)),
        shoulder_abduction=draw(_floats(0.0, 120.0)),
        shoulder_flexion=draw(_floats(-30.0, 90.0)),
        shoulder_twist=draw(_floats(-45.0, 45.0)),
        wrist_flexion=draw(_floats(-60.0, 60.0)),
        wrist_deviation=draw(_floats(-20.0, 20.0)),
    )


def _around(angle_deg: float, radius: float, y: float) -> np.ndarray:
    a = np.radians(angle_deg)
    return np.array([radius * np.cos(a), y, radius * np.sin(a)])


@st.composite
def muscle_options(draw):
    return dict(
        field_function=draw(st.sampled_from(tokens.FIELD_FUNCTIONS)),
        threshold=draw(_floats(0.35, 0.65)),
        interpolation=draw(st.sampled_from(tokens.INTERPOLATIONS)),
        volume_mode="trueVolume",
    )


@st.composite
def ellipsoid_muscles(draw):
    """An S^P muscle from the upper arm across the elbow, somewhere around the arm."""
    angle = draw(_floats(0.0, 360.0))
    origin = _around(angle, draw(_floats(1.0, 2.5)), draw(_floats(-8.0, -2.0)))
    insertion = _around(angle + draw(_floats(-20.0, 20.0)), draw(_floats(1.0, 2.5)), draw(_floats(-34.0, -18.0)))
    length = float(np.linalg.norm(insertion - origin))
    b = draw(_floats(0.8, 1.8))
    axes = (length * draw(_floats(0.3, 0.5)), b, b * draw(_floats(0.5, 1.0)))
    tangent = _around(angle + 90.0, 1.0, 0.0) + draw(_floats(-0.5, 0.5)) * _around(angle, 1.0, 0.0)
    return dict(kind="point", origin_joint=JOINTS[0], origin_point=origin, insertion_joint=JOINTS[1],
                insertion_point=insertion, axes=axes, b_direction=tangent,
                center_fraction=draw(_floats(0.3, 0.7)), **draw(muscle_options()))


@st.composite
def chain_muscles(draw):
    """An S^L chain: one segment along the upper arm (a straight segment across the elbow is
    in SEGMENTS_FAR_FROM_REST), or 2 to 4 across it."""
    n = draw(st.integers(2, 5))
    angle = draw(_floats(0.0, 360.0))
    end = draw(_floats(-24.0, -16.0)) if n == 2 else draw(_floats(-45.0, -30.0))
    ys = np.linspace(draw(_floats(-20.0, -8.0)) if n > 2 else draw(_floats(-12.0, -4.0)), end, n)
    points = [_around(angle + draw(_floats(-10.0, 10.0)), draw(_floats(1.2, 2.6)), y) for y in ys]
    radii = [draw(_floats(0.8, 1.6)) for _ in range(n - 1)]
    return dict(kind="segment", origin_joint=JOINTS[0], origin_point=points[0], insertion_joint=JOINTS[1],
                insertion_point=points[-1], points=points, radii=radii, **draw(muscle_options()))


@st.composite
def sheet_muscles(draw):
    """An S^T sheet: a 2x2 to 3x3 grid of points on a cylinder inside the skin, two triangles a cell."""
    cols, rows = draw(st.integers(2, 3)), draw(st.integers(2, 3))
    angle = draw(_floats(0.0, 360.0))
    width = draw(_floats(30.0, 80.0))  # degrees around the arm
    radius = draw(_floats(2.6, 3.4))
    ys = np.linspace(draw(_floats(-4.0, -1.0)), draw(_floats(-34.0, -14.0)), rows)
    grid = np.array([[_around(angle + width * (c / (cols - 1) - 0.5), radius, y) for c in range(cols)] for y in ys])
    index = np.arange(rows * cols).reshape(rows, cols)
    triangles = []
    for r in range(rows - 1):
        for c in range(cols - 1):
            a, b, d, e = index[r, c], index[r, c + 1], index[r + 1, c], index[r + 1, c + 1]
            triangles += [(a, d, b), (b, d, e)]
    radii = [draw(_floats(0.6, 1.1)) for _ in triangles]
    return dict(kind="triangle", origin_joint=JOINTS[0], origin_point=grid[0].mean(axis=0),
                insertion_joint=JOINTS[1], insertion_point=grid[-1].mean(axis=0), points=grid.reshape(-1, 3),
                triangles=triangles, radii=radii, **draw(muscle_options()))


def any_muscle():
    return st.one_of(ellipsoid_muscles(), chain_muscles(), sheet_muscles())


def _define(stage, muscle: dict) -> None:
    options = dict(muscle)
    authoring.define_muscle(stage, MUSCLE, authoring.MuscleSpec(skeleton=SKEL, **options))


def _tube_rig(muscle: dict) -> Rig:
    stage = _tube_stage()
    _define(stage, muscle)
    authoring.apply_skin_settings(stage.GetPrimAtPath("/Arm/Skin"), muscles=[MUSCLE], alpha=0.15, blend_band=0.1,
                                  weight_smoothing=8)
    return binding.bind(Rig(stage))


def _diagonal(points: np.ndarray) -> float:
    return float(np.linalg.norm(points.max(axis=0) - points.min(axis=0)))


# --------------------------------------------------------------------------- properties on the tube


def _check_frame(rig: Rig, frame, glob: np.ndarray) -> None:
    """Finite, constant-topology, bounded, volume-holding: what every frame of any rig must be."""
    skin = frame.skin_points[0]
    assert np.all(np.isfinite(skin)), "skin points must be finite"
    for m, points in enumerate(frame.muscle_points):
        assert np.all(np.isfinite(points)), f"preview of {rig.muscles[m].spec.name} must be finite"
        assert len(points) == len(rig.muscles[m].preview_rest_points), "constant preview topology"
    for shape in frame.muscle_shapes:
        assert np.all(np.isfinite(shape.field(skin))), "fields must be finite at the skin"
    rest = np.array([m.rest_volume for m in rig.muscles])
    drift = frame.muscle_volumes / rest - 1.0
    assert np.all(np.abs(drift) <= 0.01), dict(zip([m.spec.name for m in rig.muscles], drift))
    # local deformation is a bulge within a muscle's reach, never a jump
    moved = np.linalg.norm(skin - glob, axis=1)
    reach = 3.0 * max(_largest_section([m.shape for m in rig.muscles]), _largest_section(frame.muscle_shapes))
    assert moved.max() <= reach, (moved.max(), reach)


def _largest_section(shapes) -> float:
    """The largest cross-section size (ellipsoid b or c, chain or sheet radius) of any shape."""
    sizes = [np.max(s.axes[1:]) if hasattr(s, "axes") else np.max(s.radii) for s in shapes]
    return float(max(sizes, default=0.0))


def _assert_rest_identity(rig: Rig, frame, *, float_inputs: bool = True) -> None:
    """float_inputs: the bind pose comes through float32 quaternions (the sample), so it is the rest
    pose to float precision only; the tube's bind pose is exact."""
    preview_tolerance = 1e-6 if float_inputs else 1e-9
    for skin, points in zip(rig.rig.skins, frame.skin_points):
        assert np.abs(points - skin.points).max() <= 1e-5 * _diagonal(skin.points), "rest pose moves the skin"
    for m, muscle in enumerate(rig.muscles):
        size = _diagonal(muscle.preview_rest_points)
        expected = muscle.preview_rest_points @ rig.rig.skel_to_root[:3, :3] + rig.rig.skel_to_root[3, :3]
        error = np.abs(frame.muscle_points[m] - expected).max()
        assert error <= preview_tolerance * size, f"{muscle.spec.name} preview at rest: {error}"
        assert frame.muscle_volumes[m] == pytest.approx(muscle.rest_volume, rel=preview_tolerance)


@pytest.mark.parametrize("kind", ["point", "segment", "triangle"])
def test_random_muscles_in_random_poses_are_finite_bounded_and_keep_their_volume(kind):
    strategy = {"point": ellipsoid_muscles(), "segment": chain_muscles(), "triangle": sheet_muscles()}[kind]

    @_settings(10)
    @given(muscle=strategy, poses=st.lists(tube_poses(), min_size=2, max_size=2))
    def check(muscle, poses):
        rig = _tube_rig(muscle)
        for i, pose in enumerate(poses, start=1):
            _author_pose(rig.rig.stage, f"{SKEL}/Anim", float(i), *_tube_local(pose))
        evaluator, lbs = Evaluator(rig), Evaluator(rig, muscles=False)
        _assert_rest_identity(rig, evaluator.evaluate(0.0), float_inputs=False)
        # (the tube's skin has no arm:relaxIterations: a relaxation pass would move every vertex)
        # Unbound vertices farther than the local smoothing radius from every bound vertex are
        # skinning's exactly (nearer ones share their bound neighbours' displacement).
        unbound = rig.skins[0].muscles.local_weight == 0
        smoothing = evaluator.skins[0].smoothing
        if smoothing is not None:
            unbound[smoothing[0]] = False
        for i in range(1, len(poses) + 1):
            frame, glob = evaluator.evaluate(float(i)), lbs.evaluate(float(i)).skin_points[0]
            _check_frame(rig, frame, glob)
            assert np.array_equal(frame.skin_points[0][unbound], glob[unbound]), "vertices away from every bound one are global only"

    check()


def _fine_volume(shape) -> float:
    """True volume on a grid of 16 cells across the muscle's thickest cross-section, independent of
    the preview's grid that the bake's own measure uses (this one is within about 0.2 % of the
    converged value in ratios of volumes)."""
    size = float(np.min(shape.axes)) if hasattr(shape, "axes") else float(np.max(shape.radii))
    return kmeshes.closed_mesh_volume(*kpolygonize.polygonize(shape, spacing=2.0 * size / 16.0))


@pytest.mark.parametrize("kind", ["point", "segment", "triangle"])
def test_true_volume_measured_independently_stays_within_one_percent(kind):
    strategy = {"point": ellipsoid_muscles(), "segment": chain_muscles(), "triangle": sheet_muscles()}[kind]

    @_settings(6)
    @given(muscle=strategy, pose=tube_poses())
    def check(muscle, pose):
        rig = _tube_rig(muscle)
        _author_pose(rig.rig.stage, f"{SKEL}/Anim", 1.0, *_tube_local(pose))
        shape = Evaluator(rig).evaluate(1.0).muscle_shapes[0]
        drift = _fine_volume(shape) / _fine_volume(rig.muscles[0].shape) - 1.0
        assert abs(drift) <= 0.01, drift

    check()


#: Found by the property above (some only with USDARM_PROPERTY_EXAMPLES=80): one straight segment
#: compressed or stretched far. The bake reports the volume held (within 0.01 %); the true volume,
#: converged on ever finer grids, is off by more than 1 %.
SEGMENTS_FAR_FROM_REST = {
    # mid upper arm to mid forearm, 25 cm -> 7 cm at 133 degrees: true volume -1.36 %
    "compressed-3.5x": (
        [(0.51079205, -13.69114488, 1.83005232), (0.60174249, -38.7418958, 1.77777161)], 1.1, "nishimura",
        0.641633975421559, "rigidBlend",
        dict(elbow_flexion=132.95837385479177, shoulder_abduction=10.2, shoulder_flexion=49.53049431001749,
             shoulder_twist=34.116118551624695, wrist_flexion=-55.2331902581932, wrist_deviation=18.764418399881237)),
    # on the upper arm, inserted on the elbow joint 9 cm above it, 7 cm -> 13 cm: true volume +0.58 %
    # with its state computed in its origin's frame (+1.21 % measured in place on the world
    # lattice), within the bound; the limit is a lattice 2.5 to 5 cells across, whose error depends
    # on how the muscle lies in it
    "stretched-1.9x": (
        [(-1.46447296, -8.99124985, -1.92749525e-03), (-1.22185070, -16.0, 9.05466237e-03)], 0.8, "nishimura",
        0.5786083741361336, "translate",
        dict(elbow_flexion=55.291045054178625, shoulder_abduction=61.22652419016274, shoulder_flexion=0.0,
             shoulder_twist=0.0, wrist_flexion=11.220415307189526, wrist_deviation=0.0)),
}


_LATTICE_LIMIT = pytest.mark.xfail(
    strict=True, reason="the volume hold measures on the preview's grid (2.5 to 5 cells across these chains), "
    "whose error changes as a segment's length and radius change far from rest")


@pytest.mark.parametrize("case", [pytest.param("compressed-3.5x", marks=_LATTICE_LIMIT), "stretched-1.9x"])
def test_a_segment_far_from_its_rest_length_keeps_its_true_volume(case):
    points, radius, function, threshold, interpolation, pose = SEGMENTS_FAR_FROM_REST[case]
    muscle = dict(kind="segment", origin_joint=JOINTS[0], origin_point=points[0], insertion_joint=JOINTS[1],
                  insertion_point=points[1], points=points, radii=[radius], field_function=function,
                  threshold=threshold, interpolation=interpolation, volume_mode="trueVolume")
    rig = _tube_rig(muscle)
    _author_pose(rig.rig.stage, f"{SKEL}/Anim", 1.0, *_tube_local(pose))
    shape = Evaluator(rig).evaluate(1.0).muscle_shapes[0]
    drift = _fine_volume(shape) / _fine_volume(rig.muscles[0].shape) - 1.0
    assert abs(drift) <= 0.01, drift


def _rigid(angles, translation) -> np.ndarray:
    m = np.eye(4)
    m[:3, :3] = _rotation_zyx(angles)
    m[3, :3] = translation
    return m


def _rigid_motion_errors(muscle: dict, pose: dict, motion: np.ndarray, volume_mode: str) -> tuple[float, float]:
    """Largest (skin, muscle preview) distance, over the skin's bounding-box diagonal, between a
    pose with the whole skeleton moved by ``motion`` (4, 4) and the unmoved pose moved after."""
    rig = _tube_rig(muscle)
    _author_pose(rig.rig.stage, f"{SKEL}/Anim", 1.0, *_tube_local(pose))
    _author_pose(rig.rig.stage, f"{SKEL}/Anim", 2.0, *_tube_local(pose, root=motion))
    evaluator = Evaluator(rig, volume_mode=volume_mode)
    here, there = evaluator.evaluate(1.0), evaluator.evaluate(2.0)
    scale = _diagonal(rig.skins[0].skin.points)
    move = lambda p: p @ motion[:3, :3] + motion[3, :3]  # noqa: E731
    skin = np.abs(there.skin_points[0] - move(here.skin_points[0])).max() / scale
    previews = max(np.abs(b - move(a)).max() for a, b in zip(here.muscle_points, there.muscle_points)) / scale
    return skin, previews


rigid_motions = st.builds(
    _rigid, st.tuples(_floats(-180.0, 180.0), _floats(-90.0, 90.0), _floats(-180.0, 180.0)),
    st.tuples(*[_floats(-30.0, 30.0)] * 3))


@pytest.mark.parametrize("volume_mode, tolerance", [("paperRule", 1e-6), ("trueVolume", 2e-3)])
def test_a_rigid_motion_of_the_whole_skeleton_moves_skin_and_muscles_rigidly(volume_mode, tolerance):
    """tolerance: of the skin's bounding-box diagonal. Measured: 2e-7 with the paper's rule. Holding
    the true volume, the measure on the world lattice gives a moved muscle a radius scale up to
    0.1 % different from the unmoved one's, and a skin vertex deep in a muscle's field (rest value
    0.77 for T = 0.48), where the gradient is small, moves up to 1.5e-3 of the diagonal (0.85 mm)
    for it. Both attachment modes (translate works in the origin joint's frame)."""

    @_settings(10)
    @given(muscle=any_muscle(), pose=tube_poses(), motion=rigid_motions)
    def check(muscle, pose, motion):
        skin, previews = _rigid_motion_errors(muscle, pose, motion, volume_mode)
        assert skin <= tolerance and previews <= tolerance, (skin, previews)

    check()


def test_translate_attachments_move_a_sheet_rigidly_with_the_whole_skeleton():
    """translate works in the origin joint's frame, so turning the whole skeleton turns the muscle
    (a skeleton-space formula would slide it: a sheet's width would not turn with the limb)."""
    sheet = dict(kind="triangle", origin_joint=JOINTS[0], origin_point=(0.0, -2.0, 3.0), insertion_joint=JOINTS[1],
                 insertion_point=(0.0, -20.0, 3.0),
                 points=[(-2.0, -2.0, 3.0), (2.0, -2.0, 3.0), (-2.0, -20.0, 3.0), (2.0, -20.0, 3.0)],
                 triangles=[(0, 2, 1), (1, 2, 3)], radii=[0.9, 0.9], interpolation="translate")
    rest_pose = dict.fromkeys(["elbow_flexion", "shoulder_abduction", "shoulder_flexion", "shoulder_twist",
                               "wrist_flexion", "wrist_deviation"], 0.0)
    skin, previews = _rigid_motion_errors(sheet, rest_pose, _rigid((90.0, 0.0, 0.0), (0.0, 0.0, 0.0)), "paperRule")
    assert skin <= 1e-6 and previews <= 1e-6, (skin, previews)


def test_a_time_evaluates_the_same_whatever_came_before():
    rig = binding.bind(Rig(make_tube_rig(frames=4, flex_deg=130)))
    fresh = [Evaluator(rig).evaluate(t) for t in (1.0, 3.0)]
    evaluator = Evaluator(rig)
    for time, expected in zip((3.0, 1.0, 3.0, 2.0, 1.0), (fresh[1], fresh[0], fresh[1], None, fresh[0])):
        frame = evaluator.evaluate(time)
        if expected is None:
            continue
        assert np.array_equal(frame.skin_points[0], expected.skin_points[0]), time
        for a, b in zip(frame.muscle_points, expected.muscle_points):
            assert np.array_equal(a, b), time
        assert np.array_equal(frame.muscle_volumes, expected.muscle_volumes), time


# --------------------------------------------------------------------------- the built-in sample

_ROLE = {role: i for i, role in enumerate(sample_skeleton.JOINT_ROLES)}


@st.composite
def sample_poses(draw):
    """Anatomical ranges of the sample's joints; abduction split 2:1 between the humerus and the
    shoulder girdle (scapulohumeral rhythm), as the sample's own motion does."""
    return dict(
        abduction=draw(_floats(0.0, 120.0)),
        shoulder_flexion=draw(_floats(-20.0, 60.0)),
        elbow_flexion=draw(_floats(0.0, 140.0)),
        pronation=draw(_floats(-10.0, 80.0)),
        wrist_flexion=draw(_floats(-40.0, 40.0)),
    )


def _sample_local(pose: dict) -> tuple[np.ndarray, np.ndarray]:
    rest = sample_skeleton.rest_local_transforms()
    delta = np.stack([np.eye(3)] * len(rest))
    delta[_ROLE["SC"]] = krotations.axis_rotation(2, pose["abduction"] / 12.0)
    delta[_ROLE["ST"]] = krotations.axis_rotation(2, pose["abduction"] / 4.0)
    delta[_ROLE["GH"]] = krotations.axis_rotation(2, pose["abduction"] * 2.0 / 3.0) @ krotations.axis_rotation(0, pose["shoulder_flexion"])
    delta[_ROLE["UH"]] = krotations.axis_rotation(0, pose["elbow_flexion"])
    delta[_ROLE["UR"]] = krotations.axis_rotation(1, pose["pronation"])
    delta[_ROLE["RA"]] = krotations.axis_rotation(0, pose["wrist_flexion"])
    return delta @ rest[:, :3, :3], rest[:, 3, :3]


@pytest.fixture(scope="module")
def sample_rig():
    stage = Usd.Stage.CreateInMemory()
    sample_stage.build_sample(stage)
    anim = UsdSkel.Animation(stage.GetPrimAtPath(sample_stage.ANIMATION))
    anim.GetTranslationsAttr().Set(anim.GetTranslationsAttr().Get(), 0)  # time-sampled: see _tube_stage
    return binding.bind(Rig(stage))


def test_sample_at_rest_is_its_rest_skin_and_rest_muscles(sample_rig):
    _assert_rest_identity(sample_rig, Evaluator(sample_rig).evaluate(0.0))


def test_sample_in_random_anatomical_poses(sample_rig):
    evaluator, lbs = Evaluator(sample_rig), Evaluator(sample_rig, muscles=False)
    times = iter(np.arange(1000.0, 2000.0))

    @_settings(8)
    @given(pose=sample_poses())
    def check(pose):
        time = next(times)
        _author_pose(sample_rig.rig.stage, sample_stage.ANIMATION, time, *_sample_local(pose))
        frame = evaluator.evaluate(time)
        _check_frame(sample_rig, frame, lbs.evaluate(time).skin_points[0])

    check()
