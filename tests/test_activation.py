"""Muscle activation (arm:activation, arm:maxShortening): a flex at a held elbow.

The tube rig (small_rigs) holds its elbow at 90 degrees (its last frame) while its muscles
activate; its biceps lies on the +Z side of the upper arm, which does not move.
"""

import numpy as np
import pytest
from pxr import Gf, Sdf, Usd, UsdGeom, UsdSkel, Vt

from usdarm import activation, authoring, binding, check, flex, tokens
from usdarm.evaluate import Evaluator
from usdarm.kernels import contraction, muscles as kmuscles
from usdarm.kernels.polygonize import true_volume
from usdarm.muscle_spec import DEFAULT_MAX_SHORTENING, MuscleSpec, shape_of
from usdarm.rig import Rig

from small_rigs import make_tube_rig

MUSCLES = ["/Arm/Muscles/Biceps", "/Arm/Muscles/Chain", "/Arm/Muscles/Sheet"]
LEVELS = [0.0, 0.25, 0.5, 0.75, 1.0]


def _held_tube(levels=LEVELS, muscles=MUSCLES):
    """The tube rig held at 90 degrees, the given muscles' activation levels[f] at frame f."""
    stage = make_tube_rig(frames=len(levels))
    rig = Rig(stage)
    flex.hold_pose(stage, rig, float(len(levels) - 1))
    for path in muscles:
        activation.author_activation(stage.GetPrimAtPath(path), {float(f): a for f, a in enumerate(levels)})
    return stage


@pytest.fixture(scope="module")
def held():
    stage = _held_tube()
    bound = binding.bind(Rig(stage))
    evaluator = Evaluator(bound)
    return bound, [evaluator.evaluate(float(f)) for f in range(len(LEVELS))]


def test_contract_keeps_the_ellipsoid_volume_and_shortens_only_its_belly():
    rest = kmuscles.EllipsoidShape(center=(0, -15, 2), frame=np.eye(3)[[1, 0, 2]], axes=(10.0, 2.0, 1.5))
    short = contraction.contract(rest, (0, 0, 2), (0, -30, 2), 0.3)
    assert short.axes[0] == pytest.approx(7.0)
    assert np.prod(short.axes) == pytest.approx(np.prod(rest.axes), rel=1e-12)
    np.testing.assert_array_equal(short.center, rest.center)
    assert contraction.contract(rest, (0, 0, 2), (0, -30, 2), 0.0) is rest
    with pytest.raises(ValueError):
        contraction.contract(rest, (0, 0, 2), (0, -30, 2), 1.0)


def test_contract_pulls_a_chain_toward_its_centre_along_the_line_of_action_and_thickens_it():
    rest = kmuscles.ChainShape(points=[(0, 0, 0), (0.3, -10, 0), (0, -20, 0)], radii=[1.0, 1.2])
    short = contraction.contract(rest, (0, 0, 0), (0, -20, 0), 0.25)
    centre = rest.points.mean(axis=0)
    np.testing.assert_allclose(short.points[:, 1] - centre[1], 0.75 * (rest.points[:, 1] - centre[1]), atol=1e-12)
    np.testing.assert_array_equal(short.points[:, [0, 2]], rest.points[:, [0, 2]])  # across the line: unmoved
    assert np.all(short.radii > rest.radii)


@pytest.mark.parametrize("kind", ["point", "segment", "triangle"])
def test_contract_commutes_with_rigid_motion(kind):
    stage = make_tube_rig()
    spec = authoring.read_muscle(stage.GetPrimAtPath(MUSCLES[["point", "segment", "triangle"].index(kind)]))
    rest = shape_of(spec)
    angle = np.radians(37.0)
    motion = np.eye(4)
    motion[:3, :3] = [[np.cos(angle), np.sin(angle), 0], [-np.sin(angle), np.cos(angle), 0], [0, 0, 1]]
    motion[3, :3] = (3.0, -4.0, 5.0)
    move = lambda p: np.asarray(p) @ motion[:3, :3] + motion[3, :3]  # noqa: E731
    moved_then = contraction.contract(kmuscles.moved_shape(rest, motion), move(spec.origin_point),
                                      move(spec.insertion_point), 0.2)
    then_moved = kmuscles.moved_shape(contraction.contract(rest, spec.origin_point, spec.insertion_point, 0.2), motion)
    x = move(rest.bounds(0.0).mean(axis=0)) + np.random.default_rng(1).normal(scale=3.0, size=(200, 3))
    np.testing.assert_allclose(moved_then.field(x), then_moved.field(x), atol=1e-12)


def test_activation_zero_authored_is_bit_for_bit_no_activation():
    plain = make_tube_rig()
    zero = make_tube_rig()
    for path in MUSCLES:
        activation.author_activation(zero.GetPrimAtPath(path), {0.0: 0.0, 4.0: 0.0})
    a, b = Evaluator(binding.bind(Rig(plain))), Evaluator(binding.bind(Rig(zero)))
    for t in (0.0, 2.0, 4.0):
        fa, fb = a.evaluate(t), b.evaluate(t)
        np.testing.assert_array_equal(fa.skin_points[0], fb.skin_points[0])
        for pa, pb in zip(fa.muscle_points, fb.muscle_points):
            np.testing.assert_array_equal(pa, pb)
        np.testing.assert_array_equal(fa.muscle_volumes, fb.muscle_volumes)


def test_rising_activation_at_a_held_elbow_raises_the_biceps_side_monotonically(held):
    bound, frames = held
    skin = bound.rig.skins[0]
    x = skin.bind_points
    rows = np.flatnonzero((x[:, 2] > 2.0) & (x[:, 1] < -8.0) & (x[:, 1] > -22.0))
    assert rows.size > 20
    # the shoulder joint does not move: the humerus axis is the Y axis at every frame
    distance = [np.linalg.norm(f.skin_points[0][rows][:, [0, 2]], axis=1).mean() for f in frames]
    assert np.all(np.diff(distance) > 0.0), distance
    assert distance[-1] / distance[0] - 1.0 > 0.03, distance
    assert all(np.all(np.isfinite(f.skin_points[0])) for f in frames)


def test_every_muscle_keeps_its_true_volume_while_it_contracts(held):
    """Active: within 0.3 % of rest, measured at 160 cells (the hold itself keeps 0.01 % at the
    preview's spacing; relaxed at this pose the lattice hold leaves the chain 0.35 % off, which
    activation 0 keeps bit for bit)."""
    bound, frames = held
    for m, muscle in enumerate(bound.muscles):
        # an ellipsoid's iso-surface is the ellipsoid: its volume is exact; the others polygonized
        measure = ((lambda shape: np.prod(shape.axes)) if isinstance(muscle.shape, kmuscles.EllipsoidShape)
                   else (lambda shape: true_volume(shape, resolution=160)))
        rest = measure(muscle.shape)
        for f in frames[1:]:
            assert measure(f.muscle_shapes[m]) == pytest.approx(rest, rel=3e-3), muscle.spec.path


def test_the_belly_shortens_while_the_attachments_stay(held):
    bound, frames = held
    biceps = next(m for m, b in enumerate(bound.muscles) if b.spec.path == MUSCLES[0])
    a = [f.muscle_shapes[biceps].axes[0] for f in frames]
    spec = bound.muscles[biceps].spec
    assert a[-1] / a[0] == pytest.approx(1.0 - spec.max_shortening, rel=1e-9)
    assert np.all(np.diff(a) < 0)


def test_activation_read_at_the_time_and_cached_per_activation():
    stage = _held_tube(levels=[0.0, 1.0, 0.0], muscles=MUSCLES[:1])
    rig = Rig(stage)
    np.testing.assert_array_equal(rig.muscle_activations(0.5), [0.5, 0.0, 0.0])
    evaluator = Evaluator(binding.bind(rig))
    first, active, last = (evaluator.evaluate(t) for t in (0.0, 1.0, 2.0))
    np.testing.assert_array_equal(first.skin_points[0], last.skin_points[0])
    assert not np.array_equal(first.skin_points[0], active.skin_points[0])


def test_max_shortening_round_trips_and_its_fallback_stays_unauthored():
    stage = make_tube_rig()
    prim = stage.GetPrimAtPath(MUSCLES[0])
    assert not prim.GetAttribute(tokens.MAX_SHORTENING).HasAuthoredValue()
    spec = authoring.read_muscle(prim)
    assert spec.max_shortening == pytest.approx(DEFAULT_MAX_SHORTENING, rel=1e-7)
    authoring.define_muscle(stage, "/Arm/Muscles/Same", spec)
    assert not stage.GetPrimAtPath("/Arm/Muscles/Same").GetAttribute(tokens.MAX_SHORTENING).HasAuthoredValue()
    spec.max_shortening = 0.15
    authoring.define_muscle(stage, "/Arm/Muscles/Other", spec)
    assert authoring.read_muscle(stage.GetPrimAtPath("/Arm/Muscles/Other")).max_shortening == pytest.approx(0.15)


@pytest.mark.parametrize("value", [1.5, -0.1, float("nan")])
def test_check_and_rig_refuse_an_activation_outside_0_1(value):
    stage = make_tube_rig()
    prim = stage.GetPrimAtPath(MUSCLES[1])
    prim.GetAttribute(tokens.ACTIVATION).Set(0.5, 0.0)
    prim.GetAttribute(tokens.ACTIVATION).Set(value, 3.0)
    findings = [f for f in check.check_stage(stage) if f.attribute == tokens.ACTIVATION]
    assert len(findings) == 1 and findings[0].prim == MUSCLES[1] and "time 3" in findings[0].message
    with pytest.raises(Exception) as error:
        Rig(stage)
    assert tokens.ACTIVATION in str(error.value)
    with pytest.raises(ValueError):
        activation.author_activation(prim, {1.0: value})


def test_check_refuses_a_max_shortening_of_1():
    stage = make_tube_rig()
    stage.GetPrimAtPath(MUSCLES[0]).GetAttribute(tokens.MAX_SHORTENING).Set(1.0)
    assert any(f.attribute == tokens.MAX_SHORTENING for f in check.check_stage(stage))


def test_flex_curve_rises_and_falls():
    values = flex.flex_curve(np.arange(0.0, 49.0))
    assert values[0] == 0.0 and values[int(flex.RISE[1])] == 1.0 and values[48] == 0.0
    assert np.all(np.diff(values[: int(flex.RISE[1]) + 1]) >= 0)
    assert np.all(np.diff(values[int(flex.RISE[1]):]) <= 0)


def _tube_with_roles(**kw):
    stage = make_tube_rig(**kw)
    authoring.apply_skeleton_settings(stage.GetPrimAtPath("/Arm/Skel"), roles={
        "GH": "Shoulder", "UH": "Shoulder/Elbow", "RA": "Shoulder/Elbow/Wrist"})
    if kw.get("path"):
        stage.Save()
    return stage


@pytest.mark.parametrize("degrees", [90.0, -90.0])
def test_activate_a_held_level_forearm_needs_its_weight_times_its_lever(degrees):
    """Held level (no acceleration), the elbow's muscles carry the forearm's weight times the
    lever of its centre of mass: the flexors when the forearm folds toward the biceps (+Z), the
    extensors (none on the tube) when it folds the other way."""
    from pxr import Gf, UsdSkel, Vt

    from usdarm import activate

    stage = _tube_with_roles()
    rig = Rig(stage)
    flex.hold_pose(stage, rig, 0.0)
    rotations = UsdSkel.Animation(stage.GetPrimAtPath("/Arm/Skel/Anim")).GetRotationsAttr()
    q = Gf.Rotation(Gf.Vec3d(1, 0, 0), degrees).GetQuat()
    rotations.Set(Vt.QuatfArray([Gf.Quatf(1, 0, 0, 0), Gf.Quatf(q), Gf.Quatf(1, 0, 0, 0)]), 0.0)
    rig = Rig(stage)
    forearm = rig.joint_skel_transforms(0.0)[:, 3, :3]
    assert forearm[2, 1] == pytest.approx(forearm[1, 1], abs=1e-4)  # level (Y up)
    result = activate.activation_curves(rig, body_mass=80.0)
    weight_moment = 0.022 * 80.0 * 9.81 * 0.682 * 0.25  # 25 cm at metersPerUnit 0.01
    folds_to_biceps = forearm[2, 2] > 0
    np.testing.assert_allclose(result.torque, weight_moment if folds_to_biceps else -weight_moment, rtol=1e-5)
    expected = weight_moment / activate.FLEXION_STRENGTH if folds_to_biceps else 0.0
    np.testing.assert_allclose(result.curves["/Arm/Muscles/Biceps"], expected, rtol=1e-5, atol=1e-12)


def test_activate_cli_writes_a_layer_over_the_input(tmp_path):
    from usdarm import cli

    source = tmp_path / "tube.usda"
    _tube_with_roles(path=source)
    before = source.read_bytes()
    out = tmp_path / "active.usda"
    assert cli.main(["activate", str(source), "-o", str(out), "--hand-load", "4"]) == 0
    assert source.read_bytes() == before
    stage = Usd.Stage.Open(str(out))
    attr = stage.GetPrimAtPath("/Arm/Muscles/Biceps").GetAttribute(tokens.ACTIVATION)
    values = [attr.Get(t) for t in attr.GetTimeSamples()]
    assert len(values) == 5 and all(0.0 <= v <= 1.0 for v in values) and max(values) > 0.0
    assert not check.check_stage(stage) or all(f.attribute != tokens.ACTIVATION for f in check.check_stage(stage))
    assert cli.main(["activate", str(source), "-o", str(out), "--body-mass", "-1"]) == 2


# --------------------------------------------------------------------------- the fatty tissue layer


def _author_tissue(stage, thickness_of_bound: float, length: float = 1.0) -> None:
    """primvars:arm:tissueThickness = ``thickness_of_bound`` (cm) on the tube's muscle-bound vertices."""
    bound = binding.bind(Rig(stage)).skins[0]
    t = np.where(bound.muscles.local_weight > 0, thickness_of_bound, 0.0).astype(np.float32)
    prim = stage.GetPrimAtPath(bound.path)
    UsdGeom.PrimvarsAPI(prim).CreatePrimvar(tokens.PV_TISSUE_THICKNESS, Sdf.ValueTypeNames.FloatArray,
                                            UsdGeom.Tokens.vertex).Set(Vt.FloatArray.FromNumpy(t))
    prim.GetAttribute(tokens.TISSUE_STIFFNESS_LENGTH).Set(length)


def _flex_frames(thickness=None, levels=(0.0, 1.0)):
    stage = _held_tube(levels=list(levels), muscles=MUSCLES[:1])
    if thickness is not None:
        _author_tissue(stage, thickness)
    bound = binding.bind(Rig(stage))
    evaluator = Evaluator(bound)
    return bound, [evaluator.evaluate(float(f)) for f in range(len(levels))]


def _bulge(frames):
    """(peak move, vertices moved over half of it) from the first frame to the last."""
    move = np.linalg.norm(frames[-1].skin_points[0] - frames[0].skin_points[0], axis=1)
    return move.max(), int(np.count_nonzero(move > 0.5 * move.max()))


def test_a_thicker_tissue_layer_gives_a_smaller_and_wider_bulge_for_the_same_muscle_change():
    results = [_flex_frames(t) for t in (0.2, 1.0, 3.0)]
    bulges = [_bulge(frames) for _, frames in results]
    peaks, widths = zip(*bulges)
    assert peaks[0] > peaks[1] > peaks[2] > 0.0, bulges
    assert widths[0] < widths[1] < widths[2], bulges
    # the same muscle change under each layer: the biceps's shape does not see the tissue
    for (_, frames) in results[1:]:
        np.testing.assert_array_equal(frames[-1].muscle_points[0], results[0][1][-1].muscle_points[0])


def test_zero_tissue_thickness_is_no_tissue_layer_exactly():
    _, plain = _flex_frames(None, levels=LEVELS)
    _, zero = _flex_frames(0.0, levels=LEVELS)
    for a, b in zip(plain, zero):
        np.testing.assert_array_equal(a.skin_points[0], b.skin_points[0])


def test_tissue_keeps_rest_and_rigid_motion_exact():
    # at rest the layer adds nothing to what the skin is without it (the tube's own rest is its
    # rest points to 1.4e-6 cm: float32 bind transforms)
    plain = binding.bind(Rig(make_tube_rig()))
    stage = make_tube_rig()
    _author_tissue(stage, 1.5)
    bound = binding.bind(Rig(stage))
    assert Evaluator(bound).skins[0].tissue is not None and Evaluator(plain).skins[0].tissue is None
    np.testing.assert_allclose(Evaluator(bound).evaluate(0.0).skin_points[0], Evaluator(plain).evaluate(0.0).skin_points[0],
                               atol=1e-8)
    # the whole skeleton turned and moved rigidly: the skin follows it, as it does without tissue
    points = []
    for thickness in (None, 1.5):
        rigid = make_tube_rig(flex_deg=0.0)
        if thickness is not None:
            _author_tissue(rigid, thickness)
        anim = UsdSkel.Animation(rigid.GetPrimAtPath("/Arm/Skel/Anim"))
        turn = Gf.Quatf(Gf.Rotation(Gf.Vec3d(0.3, 1, 0.2), 40.0).GetQuat())
        rotations = anim.GetRotationsAttr().Get(2.0)
        rotations[0] = turn
        anim.GetRotationsAttr().Set(rotations, 2.0)
        translations = anim.GetTranslationsAttr().Get()
        translations[0] = Gf.Vec3f(3, -4, 5)
        anim.GetTranslationsAttr().Set(translations)
        bound = binding.bind(Rig(rigid))
        points.append(Evaluator(bound).evaluate(2.0).skin_points[0])
    matrix = np.array(Gf.Matrix4d(Gf.Rotation(turn), Gf.Vec3d(3, -4, 5)))
    expected = bound.skins[0].skin.points @ matrix[:3, :3] + matrix[3, :3]
    np.testing.assert_allclose(points[1], expected, atol=1e-5)  # float32 joint rotations
    np.testing.assert_allclose(points[1], points[0], atol=1e-6)  # the same float32 noise, damped


def test_rising_activation_under_tissue_raises_the_biceps_side_monotonically_and_crosses_no_more_faces():
    from usdarm.kernels import self_intersect

    bound, frames = _flex_frames(1.0, levels=LEVELS)
    skin = bound.rig.skins[0]
    x = skin.bind_points
    rows = np.flatnonzero((x[:, 2] > 2.0) & (x[:, 1] < -8.0) & (x[:, 1] > -22.0))
    distance = [np.linalg.norm(f.skin_points[0][rows][:, [0, 2]], axis=1).mean() for f in frames]
    assert np.all(np.diff(distance) > 0.0), distance
    triangles = Evaluator(bound).skins[0].triangles
    rest = self_intersect.crossing_faces(skin.points, triangles)
    crossings = [self_intersect.crossing_count_beyond(skin.points, f.skin_points[0], triangles, rest) for f in frames]
    assert max(crossings) <= crossings[0] + 4, crossings


@pytest.mark.parametrize("values, message", [
    ("negative", "must be >= 0"), ("nan", "not finite"), ("short", "values for"),
])
def test_check_refuses_a_bad_tissue_thickness_in_one_line(values, message):
    stage = make_tube_rig()
    n = len(Rig(stage).skins[0].points)
    t = np.full(n - 1 if values == "short" else n, 0.5, dtype=np.float32)
    t[3] = {"negative": -0.25, "nan": np.nan}.get(values, 0.5)
    prim = stage.GetPrimAtPath(Rig(stage).skins[0].path)
    UsdGeom.PrimvarsAPI(prim).CreatePrimvar(tokens.PV_TISSUE_THICKNESS, Sdf.ValueTypeNames.FloatArray,
                                            UsdGeom.Tokens.vertex).Set(Vt.FloatArray.FromNumpy(t))
    name = f"primvars:{tokens.PV_TISSUE_THICKNESS}"
    findings = [f for f in check.check_stage(stage) if f.attribute == name]
    assert findings and message in findings[0].message and "\n" not in str(findings[0])


def test_check_refuses_a_tissue_stiffness_length_of_0():
    stage = make_tube_rig()
    stage.GetPrimAtPath(Rig(stage).skins[0].path).GetAttribute(tokens.TISSUE_STIFFNESS_LENGTH).Set(0.0)
    assert any(f.attribute == tokens.TISSUE_STIFFNESS_LENGTH for f in check.check_stage(stage))


# --------------------------------------------------------------------------- binding through the tissue


def _deep_biceps_tube(depth_z: float, reach: float | None, *, measured_tissue: bool = False):
    """(bound, skin points at activation 0, at 1): the tube held at 90 degrees with its biceps
    laid at ``depth_z`` (its surface 4.5 - depth_z - 1.4 cm under the skin), arm:muscleReach
    ``reach`` (None: unauthored), and, if asked, the tissue thickness measured as `usdarm rig`
    measures it (kernels.tissue.rest_thickness over the bound vertices)."""
    from usdarm.kernels import tissue as ktissue

    stage = make_tube_rig(frames=2)
    biceps = stage.GetPrimAtPath(MUSCLES[0])
    biceps.GetAttribute(tokens.ORIGIN_POINT).Set(Gf.Vec3f(0, -2, depth_z))
    biceps.GetAttribute(tokens.INSERTION_POINT).Set(Gf.Vec3f(0, -29, depth_z))
    flex.hold_pose(stage, Rig(stage), 1.0)
    activation.author_activation(biceps, {0.0: 0.0, 1.0: 1.0})
    skin = stage.GetPrimAtPath(Rig(stage).skins[0].path)
    if reach is not None:
        skin.GetAttribute(tokens.MUSCLE_REACH).Set(reach)
    bound = binding.bind(Rig(stage))
    if measured_tissue:
        b = bound.skins[0]
        t = ktissue.rest_thickness(b.skin.bind_points, b.muscles.local_weight > 0,
                                   [(bound.muscles[m].preview.rest_points, bound.muscles[m].preview.faces)
                                    for m in b.skin.muscle_ids])
        UsdGeom.PrimvarsAPI(skin).CreatePrimvar(tokens.PV_TISSUE_THICKNESS, Sdf.ValueTypeNames.FloatArray,
                                                UsdGeom.Tokens.vertex).Set(Vt.FloatArray.FromNumpy(t.astype(np.float32)))
        bound = binding.bind(Rig(stage))
    evaluator = Evaluator(bound)
    return bound, evaluator.evaluate(0.0).skin_points[0], evaluator.evaluate(1.0).skin_points[0]


def _biceps_side(x):
    return np.flatnonzero((x[:, 2] > 2.0) & (x[:, 1] < -8.0) & (x[:, 1] > -22.0))


def test_skin_beyond_the_muscles_field_but_within_reach_binds_to_it_and_moves_with_it():
    # a biceps laid 1.6 cm under the skin: its field reaches none of the skin over it
    bound, relaxed, active = _deep_biceps_tube(1.5, None)
    rows = _biceps_side(bound.skins[0].skin.bind_points)
    assert np.all(bound.skins[0].muscles.local_weight[rows] == 0)
    np.testing.assert_array_equal(active[rows], relaxed[rows])
    # within arm:muscleReach, the skin over it binds to it and bulges out with its activation
    bound, relaxed, active = _deep_biceps_tube(1.5, 3.0)
    muscles = bound.skins[0].muscles
    assert np.count_nonzero((muscles.muscle_index[rows] == 0) & (muscles.local_weight[rows] > 0.5)) > 0.8 * rows.size
    distance = [np.linalg.norm(p[rows][:, [0, 2]], axis=1).mean() for p in (relaxed, active)]
    assert distance[1] / distance[0] - 1.0 > 0.02, distance
    # at rest the binding changes nothing, and skin no muscle lies under stays unbound
    np.testing.assert_allclose(Evaluator(bound).evaluate(0.0).skin_points[0][rows], relaxed[rows])
    x = bound.skins[0].skin.bind_points
    assert np.all(muscles.local_weight[x[:, 1] < -60.0] == 0)


def test_a_reach_of_0_is_the_field_rule_exactly():
    plain, _, a = _deep_biceps_tube(2.7, None)
    zero, _, b = _deep_biceps_tube(2.7, 0.0)
    for name in ("muscle_index", "muscle_element", "muscle_coords", "rest_field", "local_weight"):
        np.testing.assert_array_equal(getattr(plain.skins[0].muscles, name), getattr(zero.skins[0].muscles, name))
    np.testing.assert_array_equal(a, b)


def test_the_same_muscle_deeper_under_measured_tissue_gives_a_smaller_bulge():
    peaks = []
    for depth_z in (1.5, 1.0):  # tissue 1.6 cm, then 2.1 cm, over the same biceps
        bound, relaxed, active = _deep_biceps_tube(depth_z, 3.0, measured_tissue=True)
        rows = _biceps_side(bound.skins[0].skin.bind_points)
        assert np.median(bound.skins[0].skin.tissue_thickness[rows]) > (4.5 - depth_z - 1.4) * 0.8
        peaks.append(np.linalg.norm(active - relaxed, axis=1).max())
    assert peaks[0] > peaks[1] > 0.0, peaks


def test_check_refuses_a_negative_muscle_reach():
    stage = make_tube_rig()
    stage.GetPrimAtPath(Rig(stage).skins[0].path).GetAttribute(tokens.MUSCLE_REACH).Set(-1.0)
    assert any(f.attribute == tokens.MUSCLE_REACH for f in check.check_stage(stage))
