"""usdarm rig: role guessing, joint maps, the template fit on a body unlike the sample.

The body is tests/assets/humanoid.py (home-made, not by usdarm): metres, Z-up, full body, A-pose,
twist joints between the roles, its own joint names and smooth weights; the RIGHT arm is rigged.
"""

import json
import sys
from pathlib import Path

import numpy as np
import pytest
from pxr import Usd, UsdGeom

from usdarm import binding, cli, tokens
from usdarm.errors import UsdArmError
from usdarm.fit.muscles import fit_inside, transfer_muscles
from usdarm.fit.roles import complete_roles, guess_roles, resolve_roles, split_side
from usdarm.fit.surface import SkinSurface
from usdarm.fit.target import build_target
from usdarm.metrics import segment_distance
from usdarm.fit.template import TemplateMap, sample_frames
from usdarm.fit.writer import rig_file
from usdarm.evaluate import Evaluator
from usdarm.kernels import meshes as kmeshes
from usdarm.kernels import polygonize as kpolygonize
from usdarm.rig import Rig

sys.path.insert(0, str(Path(__file__).parent / "assets"))
import humanoid  # noqa: E402


MAKEHUMAN = ["root", "root/spine05", "root/spine05/spine04", "root/spine05/spine04/spine03",
             "root/spine05/spine04/spine03/spine02", "root/spine05/spine04/spine03/spine02/spine01"]
_mh = "root/spine05/spine04/spine03/spine02/spine01"
for _s in ("L", "R"):
    _c = f"{_mh}/clavicle_{_s}"
    MAKEHUMAN += [_c, f"{_c}/shoulder01_{_s}", f"{_c}/shoulder01_{_s}/upperarm01_{_s}",
                  f"{_c}/shoulder01_{_s}/upperarm01_{_s}/upperarm02_{_s}",
                  f"{_c}/shoulder01_{_s}/upperarm01_{_s}/upperarm02_{_s}/lowerarm01_{_s}",
                  f"{_c}/shoulder01_{_s}/upperarm01_{_s}/upperarm02_{_s}/lowerarm01_{_s}/lowerarm02_{_s}",
                  f"{_c}/shoulder01_{_s}/upperarm01_{_s}/upperarm02_{_s}/lowerarm01_{_s}/lowerarm02_{_s}/wrist_{_s}"]


def _chain(prefix, names):
    out, path = [], prefix
    for n in names:
        path = f"{path}/{n}" if path else n
        out.append(path)
    return out


MIXAMO = _chain("", ["mixamorig_Hips", "mixamorig_Spine", "mixamorig_Spine1", "mixamorig_Spine2"])
MIXAMO += _chain(MIXAMO[-1], ["mixamorig_LeftShoulder", "mixamorig_LeftArm", "mixamorig_LeftForeArm",
                              "mixamorig_LeftHand", "mixamorig_LeftHandIndex1"])
MIXAMO += _chain(MIXAMO[3], ["mixamorig_RightShoulder", "mixamorig_RightArm", "mixamorig_RightForeArm",
                             "mixamorig_RightHand"])
RIGIFY = _chain("", ["DEF_spine", "DEF_spine_001", "DEF_spine_002", "DEF_spine_003"])
RIGIFY += _chain(RIGIFY[-1], ["DEF_shoulder_L", "DEF_upper_arm_L", "DEF_upper_arm_L_001", "DEF_forearm_L",
                              "DEF_forearm_L_001", "DEF_hand_L"])
HUMANIK = _chain("", ["Hips", "Spine", "Spine1", "Spine2", "RightShoulder", "RightArm", "RightArmRoll",
                      "RightForeArm", "RightForeArmRoll", "RightHand"])
UNREAL = _chain("", ["root", "pelvis", "spine_01", "spine_02", "spine_03", "clavicle_l", "upperarm_l",
                     "upperarm_twist_01_l", "lowerarm_l", "lowerarm_twist_01_l", "hand_l"])


def _leaves(roles):
    return {r: j.rsplit("/", 1)[-1] for r, j in roles.items()}


@pytest.mark.parametrize("joints, side, expected", [
    (MAKEHUMAN, "R", dict(thorax="spine01", SC="clavicle_R", AC="shoulder01_R", ST="shoulder01_R",
                          GH="upperarm01_R", UH="lowerarm01_R", RA="wrist_R")),
    (MIXAMO, None, dict(thorax="mixamorig_Spine2", SC="mixamorig_LeftShoulder", GH="mixamorig_LeftArm",
                        UH="mixamorig_LeftForeArm", RA="mixamorig_LeftHand")),
    (RIGIFY, "L", dict(thorax="DEF_spine_003", SC="DEF_shoulder_L", GH="DEF_upper_arm_L", UH="DEF_forearm_L",
                       RA="DEF_hand_L")),
    (HUMANIK, "R", dict(thorax="Spine2", SC="RightShoulder", GH="RightArm", UH="RightForeArm", RA="RightHand")),
    (UNREAL, None, dict(thorax="spine_03", SC="clavicle_l", GH="upperarm_l", UH="lowerarm_l", RA="hand_l")),
])
def test_guess_roles_conventions(joints, side, expected):
    guess = guess_roles(joints, side)
    assert guess.sure, guess.problems
    leaves = _leaves(complete_roles(guess.roles))
    for role, name in expected.items():
        assert leaves[role] == name, (role, leaves)
    assert leaves["UR"] == leaves["UH"]


def test_guess_roles_unsure():
    guess = guess_roles(["Root", "Root/Bone1", "Root/Bone1/Bone2"])
    assert not guess.sure and "upper-arm" in guess.problems[0]
    with pytest.raises(UsdArmError, match="--joint-map"):
        resolve_roles(["Root", "Root/Bone1"], None, None)


def test_split_side():
    assert split_side("upper_arm.L.001") == ("L", "upper_arm")
    assert split_side("mixamorig:RightForeArm") == ("R", "forearm")
    assert split_side("L_Elbow") == ("L", "elbow")
    assert split_side("lowerarm_twist_01_l")[0] == "L"
    assert split_side("Spine2") == (None, "spine2")


@pytest.fixture(scope="module")
def body(tmp_path_factory):
    folder = tmp_path_factory.mktemp("body")
    path = folder / "humanoid.usda"
    humanoid.build(path, cell=0.03, side="R", frames=3)
    return path


@pytest.fixture(scope="module")
def rigged(body):
    out = body.parent / "rigged.usda"
    assert cli.main(["rig", str(body), "--side", "R", "-o", str(out), "-q"]) == 0
    return out


def test_rig_writes_seven_muscles_inside_the_skin(body, rigged):
    stage = Usd.Stage.Open(str(rigged))
    assert UsdGeom.GetStageUpAxis(stage) == "Z" and UsdGeom.GetStageMetersPerUnit(stage) == 1.0
    rig = Rig(stage)
    assert len(rig.muscles) == 7
    assert {m.spec.kind for m in rig.muscles} == {"point", "segment", "triangle"}
    roles = rig.skeleton_settings.roles
    assert roles["GH"].endswith("R_UpperArm") and roles["UH"].endswith("R_Elbow")
    # twist helpers carry attachments: the brachioradialis' insertion rides on the forearm twist joint
    by_name = {m.spec.name: m.spec for m in rig.muscles}
    assert by_name["Brachioradialis"].insertion_joint.endswith("R_ForearmTwist")
    assert by_name["TricepsBrachii"].insertion_joint.endswith("R_Elbow")
    # inside the skin at rest
    skin = rig.skins[0]
    triangles = kmeshes.triangulate_faces(skin.face_vertex_counts, skin.face_vertex_indices)[0]
    surface = SkinSurface(skin.bind_points, triangles)
    bound_muscles = [binding.bind_muscle(m) for m in rig.muscles]
    for m in bound_muscles:
        verts, _ = kpolygonize.polygonize(m.shape, 24)
        assert surface.signed_distance(verts)[0].max() < 0, m.spec.name
    # on the right arm's side: muscles have x < 0 (the character's right, this body faces -Y)
    for m in bound_muscles:
        assert m.preview_rest_points[:, 0].mean() < 0, m.spec.name
    # the input is untouched: its layer has no muscles
    source = Usd.Stage.Open(str(body))
    assert not any(p.GetTypeName() in tokens.MUSCLE_TYPES for p in source.Traverse())


def test_rig_bind_pose_far_skin_and_finite(rigged):
    rig = binding.bind(Rig(Usd.Stage.Open(str(rigged))))
    bound = rig.skins[0].muscles.local_weight > 0
    skin = rig.skins[0].skin
    assert bound.sum() > 20
    # only the right arm's side binds to muscles: through the tissue (arm:muscleReach) a few
    # vertices just across the sternum take a few percent of the sheets' motion, none beyond 0.1
    weight = rig.skins[0].muscles.local_weight
    assert np.all(skin.bind_points[weight > 0.05, 0] < 0.05)
    assert np.all(skin.bind_points[bound, 0] < 0.1)
    full, lbs = Evaluator(rig), Evaluator(rig, muscles=False)
    rest = full.evaluate(0.0).skin_points[0]
    assert np.abs(rest - skin.points).max() < 1e-4  # metres
    flexed, plain = full.evaluate(2.0).skin_points[0], lbs.evaluate(2.0).skin_points[0]
    assert np.all(np.isfinite(flexed))
    far = skin.bind_points[:, 0] > 0.1  # the left half of the body
    assert np.array_equal(flexed[far], plain[far])


def test_rig_with_joint_map_and_errors(body, tmp_path):
    stage = Usd.Stage.Open(str(body))
    joints = list(stage.GetPrimAtPath("/Character/Rig").GetAttribute("joints").Get())
    leaf = {j.rsplit("/", 1)[-1]: j for j in joints}
    mapping = {"thorax": "Chest", "SC": leaf["L_Clavicle"], "AC": "L_Clavicle", "ST": "L_Clavicle",
               "GH": "L_UpperArm", "UH": "L_Elbow", "UR": "L_Elbow", "RA": "L_Wrist"}
    path = tmp_path / "map.json"
    path.write_text(json.dumps(mapping))
    out = tmp_path / "left.usda"
    report = rig_file(body, out, joint_map=path)
    assert report.side == "L" and not report.guessed
    assert report.roles["GH"].endswith("L_UpperArm")
    # bad maps: exit 2, nothing written
    bad = tmp_path / "bad.json"
    for content in ('{"GH": "NoSuchJoint"}', "[1, 2]", "{not json", json.dumps({**mapping, "XY": "Chest"}),
                    json.dumps({k: v for k, v in mapping.items() if k != "RA"})):
        bad.write_text(content)
        target = tmp_path / "never.usda"
        assert cli.main(["rig", str(body), "--joint-map", str(bad), "-o", str(target), "-q"]) == 2
        assert not target.exists()


def test_rig_refuses_unsure_guess(tmp_path, capsys):
    from small_rigs import make_tube_rig

    path = tmp_path / "tube.usda"
    make_tube_rig(path, muscles=False, weights=True)
    out = tmp_path / "out.usda"
    assert cli.main(["rig", str(path), "-o", str(out), "-q"]) == 2
    assert "--joint-map" in capsys.readouterr().err and not out.exists()


def test_template_onto_the_sample_is_nearly_identity():
    """Oracle: fitted to the sample's own skeleton and skin, the template gives back the sample's muscles."""
    from usdarm.sample_arm import muscles as sample_muscles
    from usdarm.sample_arm import skeleton as sample_skeleton
    from usdarm.sample_arm import stage as sample_stage

    stage = sample_stage.build_sample(Usd.Stage.CreateInMemory())
    rig = Rig(stage)
    roles = {role: path for path, role in sample_skeleton.JOINTS}
    target = build_target(rig, roles, "L")
    fitted = transfer_muscles(target, TemplateMap(sample_frames(), target.frames))
    fit_inside(target, fitted)
    for fm, m in zip(fitted, sample_muscles.MUSCLES):
        assert fm.spec.origin_joint == m.spec.origin_joint and fm.spec.insertion_joint == m.spec.insertion_joint, fm.name
        tol = 0.3 if fm.spec.kind != "triangle" else 1.2  # cm; sheets are re-laid under the polygonized skin
        assert np.linalg.norm(fm.spec.origin_point - m.spec.origin_point) < tol, fm.name
        assert np.linalg.norm(fm.spec.insertion_point - m.spec.insertion_point) < tol, fm.name
        if fm.spec.kind == "point":
            np.testing.assert_allclose(fm.spec.axes, m.spec.axes, rtol=0.02)
        else:
            # sheets are re-laid under the skin: the pectoralis' corner in the armpit's fold 8 %
            if fm.spec.kind == "segment":
                np.testing.assert_allclose(fm.spec.radii, m.spec.radii, rtol=0.05)
            else:  # smooth sheets carry their vertex radii
                assert fm.spec.radii is None
                np.testing.assert_allclose(fm.spec.vertex_radii, m.spec.vertex_radii, rtol=0.1)
            assert np.abs(fm.spec.points - m.spec.points).max() < (0.3 if fm.spec.kind == "segment" else 2.5), fm.name
        assert fm.clearance > 0, fm.name


def test_rig_arm_stretch_not_worse_than_lbs_and_front_holds_better(rigged):
    """The muscle correction must not stretch any arm edge past plain skinning's worst (the
    push-out at a deep elbow crease did, on the MakeHuman body 6.05x vs 4.88x), and where it
    acts on the front of the lower upper arm at flexion it moves the skin outward of LBS."""
    from usdarm import metrics

    rig = binding.bind(Rig(Usd.Stage.Open(str(rigged))))
    skin = rig.skins[0].skin
    roles = rig.rig.skeleton_settings.roles
    gh_j, uh_j, ra_j = (rig.rig.joints.index(roles[r]) for r in ("GH", "UH", "RA"))
    bind = rig.rig.bind_transforms[:, 3, :3]
    gh, uh, ra = bind[gh_j], bind[uh_j], bind[ra_j]
    humerus = np.linalg.norm(uh - gh)
    x = skin.bind_points
    d_arm = np.minimum(segment_distance(x, gh, uh), segment_distance(x, uh, ra))
    edges = kmeshes.unique_edges(skin.face_vertex_counts, skin.face_vertex_indices)
    arm_edges = edges[(d_arm[edges] < 0.6 * humerus).all(axis=1)]
    full, lbs = Evaluator(rig), Evaluator(rig, muscles=False)
    worst_ua = worst_lbs = 1.0
    for t in rig.rig.time_codes():
        a, b = full.evaluate(t).skin_points[0], lbs.evaluate(t).skin_points[0]
        worst_ua = max(worst_ua, float(np.nanmax(kmeshes.edge_length_ratios(skin.points, a, arm_edges))))
        worst_lbs = max(worst_lbs, float(np.nanmax(kmeshes.edge_length_ratios(skin.points, b, arm_edges))))
    # 1 %: on this coarse (3 cm cell) body one crease edge ends 0.6 % past LBS's worst
    assert worst_ua <= worst_lbs * 1.01, (worst_ua, worst_lbs)
    # front of the lower upper arm (this body faces -Y) at full flexion: farther out than LBS
    front = metrics.front_of_upper_arm(x, gh, uh, np.array([0.0, -1.0, 0.0]), max_radius=0.08)
    assert len(front) > 10
    t = rig.rig.time_codes()[-1]
    joints = rig.rig.joint_skel_transforms(t)[:, 3, :3]
    a, b = full.evaluate(t).skin_points[0], lbs.evaluate(t).skin_points[0]
    d_ua = metrics.point_line_distance(a[front], joints[gh_j], joints[uh_j]).mean()
    d_lbs = metrics.point_line_distance(b[front], joints[gh_j], joints[uh_j]).mean()
    # 4 %: the brachialis' belly now slides up the front of the humerus (translate) instead of
    # folding through the elbow with the blended transforms (5.3 % here; 2.5 % with rigidBlend)
    assert d_ua > d_lbs * 1.04, (d_ua, d_lbs)
    # the upper arm's hold (arm:limbHold) keeps it near its rest distance where LBS loses 25 %
    # (this coarse body: -0.8 %; without the hold -16 %)
    d_rest = metrics.point_line_distance(x[front], gh, uh).mean()
    assert d_ua > 0.97 * d_rest, (d_ua, d_rest)


def test_rig_brachialis_stays_on_the_flexion_side(rigged):
    """At full flexion the brachialis' belly (its middle control point) stays in front of the
    humerus axis, on the flexion side, and its iso radii grow as it shortens."""
    rig = binding.bind(Rig(Usd.Stage.Open(str(rigged))))
    muscle = next(m for m in rig.muscles if m.spec.name == "Brachialis")
    assert muscle.spec.interpolation == "translate"
    roles = rig.rig.skeleton_settings.roles
    gh_j, uh_j = (rig.rig.joints.index(roles[r]) for r in ("GH", "UH"))
    full = Evaluator(rig)
    k = rig.muscles.index(muscle)
    for t in (rig.rig.time_codes()[0], rig.rig.time_codes()[-1]):
        joints = rig.rig.joint_skel_transforms(t)[:, 3, :3]
        gh, uh = joints[gh_j], joints[uh_j]
        axis = (uh - gh) / np.linalg.norm(uh - gh)
        anterior = np.array([0.0, -1.0, 0.0])  # this body faces -Y
        front = anterior - (anterior @ axis) * axis
        front /= np.linalg.norm(front)
        shape = full.evaluate(t).muscle_shapes[k]
        rel = shape.points[1] - gh
        assert (rel - (rel @ axis) * axis) @ front > 0.02, t  # > 2 cm in front of the axis
    rest_radii = muscle.shape.radii
    assert np.all(shape.radii > rest_radii), (shape.radii, rest_radii)


def test_the_same_skeleton_under_a_fatter_skin_gets_the_same_arm_muscles_and_a_leaner_skin_thinner_ones():
    """The arm's muscles scale with the skin's radius only up to the bone's own scale (the rest is
    fat): skins 1.3x and 1.6x as wide as the sample's about the same bones give the same arm
    muscles, the template's own sizes; one 0.8x as wide shrinks them."""
    import copy

    from usdarm.fit.muscles import ARM_MUSCLES
    from usdarm.sample_arm import muscles as sample_muscles
    from usdarm.sample_arm import skeleton as sample_skeleton
    from usdarm.sample_arm import stage as sample_stage

    rig = Rig(sample_stage.build_sample(Usd.Stage.CreateInMemory()))
    target = build_target(rig, {role: path for path, role in sample_skeleton.JOINTS}, "L")

    def fitted(scale):
        frames = copy.deepcopy(target.frames)
        frames.radii1, frames.radii2 = frames.radii1 * scale, frames.radii2 * scale
        return {fm.name: fm.spec for fm in transfer_muscles(target, TemplateMap(sample_frames(), frames))}

    fat, fatter, lean = fitted(1.3), fitted(1.6), fitted(0.8)
    template = {m.name: m.spec for m in sample_muscles.MUSCLES}
    for name in ARM_MUSCLES:
        size = "axes" if template[name].kind == "point" else "radii"
        np.testing.assert_allclose(getattr(fat[name], size), getattr(template[name], size), rtol=1e-6, err_msg=name)
        np.testing.assert_array_equal(getattr(fatter[name], size), getattr(fat[name], size), err_msg=name)
        np.testing.assert_array_equal(fatter[name].origin_point, fat[name].origin_point, err_msg=name)
        np.testing.assert_array_equal(fatter[name].insertion_point, fat[name].insertion_point, err_msg=name)
        across = np.asarray(getattr(lean[name], size))[-2:] / np.asarray(getattr(template[name], size))[-2:]
        assert np.all(across < 0.9), (name, across)


def test_a_belly_keeps_its_span_down_the_humerus_whatever_the_forearm():
    """An ellipsoid's belly (biceps, triceps) lies over the same stretch of the humerus as in the
    sample when the target's forearm is longer and bent forward at bind time: its ends are the
    mapped ends of the sample's belly, not the origin-insertion line scaled (which moves the
    biceps up the arm, away from the skin over the distal humerus the flex bulges)."""
    import copy
    import dataclasses

    from usdarm.sample_arm import muscles as sample_muscles
    from usdarm.sample_arm import skeleton as sample_skeleton
    from usdarm.sample_arm import stage as sample_stage

    rig = Rig(sample_stage.build_sample(Usd.Stage.CreateInMemory()))
    target = build_target(rig, {role: path for path, role in sample_skeleton.JOINTS}, "L")
    f = target.frames
    bend = np.radians(45.0)  # the line scaled: the biceps' belly would end at 0.72 of the humerus, not 0.78
    ra = f.uh + 1.2 * f.forearm * (np.cos(bend) * f.d2 + np.sin(bend) * f.ant1)
    frames = dataclasses.replace(copy.deepcopy(f), ra=ra)
    source = sample_frames()

    def span(spec, fr):
        o, i = spec.origin_point, spec.insertion_point
        axis = (i - o) / np.linalg.norm(i - o)
        c = o + spec.center_fraction * (i - o)
        ends = c + np.outer([-spec.axes[0], spec.axes[0]], axis)
        return (ends - fr.gh) @ fr.d1 / fr.humerus

    fitted = {fm.name: fm.spec for fm in transfer_muscles(target, TemplateMap(source, frames))}
    for m in sample_muscles.MUSCLES:
        if m.spec.kind == "point":
            np.testing.assert_allclose(span(fitted[m.name], frames), span(m.spec, source), atol=0.01, err_msg=m.name)


def test_rig_authors_the_tissue_stiffness_length_that_halves_its_biceps_bulge(rigged):
    """arm:tissueStiffnessLength of a rigged body is the fat thickness passing half a push of its
    fitted biceps's wavenumber (half a wave along and across the belly): it follows the muscle's
    own size in stage units, not a fixed length."""
    from usdarm.fit.writer import tissue_stiffness_length
    from usdarm.kernels import tissue as ktissue

    rig = Rig(Usd.Stage.Open(str(rigged)))
    biceps = next(m.spec for m in rig.muscles if m.spec.name == "BicepsBrachii")
    a, b = biceps.axes[0], biceps.axes[1]
    length = rig.skins[0].settings.tissue_stiffness_length
    wavenumber = 0.5 * np.pi * np.hypot(1.0 / a, 1.0 / b)
    assert float(ktissue.transmission(wavenumber * length)) == pytest.approx(0.5, abs=1e-6)
    assert 0.3 * b < length < 3.0 * b  # about the belly's half-width, whatever the stage's units

    class Fitted:
        name = "bicepsBrachii"

        def __init__(self, axes):
            self.spec = type("Spec", (), {"axes": np.asarray(axes, dtype=np.float64)})()

    one = tissue_stiffness_length([Fitted([a, b, 1.0])])
    assert one == pytest.approx(length, rel=1e-6)
    assert tissue_stiffness_length([Fitted([100 * a, 100 * b, 1.0])]) == pytest.approx(100 * one)


def _sample_target():
    from usdarm.sample_arm import skeleton as sample_skeleton
    from usdarm.sample_arm import stage as sample_stage

    rig = Rig(sample_stage.build_sample(Usd.Stage.CreateInMemory()))
    return rig, build_target(rig, {role: path for path, role in sample_skeleton.JOINTS}, "L")


def _front_ridge_depths(target, fm):
    """The fitted ellipsoid's front ridge (as lay_under_skin finds it) and every vertex of it:
    (ridge depths, all depths) under the target's skin."""
    from usdarm.fit import muscles as fmuscles
    from usdarm.fit.surface import _perp

    verts, _ = kpolygonize.polygonize(fm.shape(), 64, snap=False)
    depth = -target.surface.signed_distance(verts)[0]
    o, i = fm.spec.origin_point, fm.spec.insertion_point
    centre = o + fm.spec.center_fraction * (i - o)
    outward = _perp(centre - target.frames.gh, target.frames.d1)
    tau = ((verts - centre) @ (i - o) / np.linalg.norm(i - o)) / fm.spec.axes[0]
    edges = np.linspace(-fmuscles.RIDGE_EXTENT, fmuscles.RIDGE_EXTENT, fmuscles.RIDGE_SLICES + 1)
    reach = (verts - centre) @ outward
    ridge = [sl[np.argmax(reach[sl])] for lo, hi in zip(edges[:-1], edges[1:])
             if (sl := np.flatnonzero((tau >= lo) & (tau < hi))).size]
    return depth[ridge], depth


def test_the_fitted_biceps_lies_over_the_lower_humerus_at_the_fats_depth_under_the_skin():
    """The biceps is the superficial muscle of the front of the upper arm: fitted (here to the
    sample's own body) its belly spans the lower two thirds of the humerus (BELLY_SPANS), its
    front ridge lies the build's fat depth under the skin (the sample's own fat, 4.8 mm, on the
    sample) and no point of it nearer the skin than half that; its volume is the sample's."""
    from usdarm.fit import muscles as fmuscles
    from usdarm.sample_arm import muscles as sample_muscles

    _, target = _sample_target()
    tmap = TemplateMap(sample_frames(), target.frames)
    fitted = transfer_muscles(target, tmap)
    fmuscles.lay_under_skin(target, fitted, tmap)
    biceps = next(fm for fm in fitted if fm.name == "bicepsBrachii")
    np.testing.assert_allclose(fmuscles.belly_stations(biceps, target.frames), fmuscles.BELLY_SPANS["bicepsBrachii"], atol=1e-6)
    template = next(m.spec for m in sample_muscles.MUSCLES if m.name == "bicepsBrachii")
    np.testing.assert_allclose(np.prod(biceps.spec.axes), np.prod(template.axes), rtol=0.02)
    fat = fmuscles.fat_depth(biceps, tmap)
    assert abs(fat - fmuscles.sample_fat_depth("bicepsBrachii")) < 0.05 * fat  # the sample's own fat
    ridge, every = _front_ridge_depths(target, biceps)
    assert abs(ridge.mean() - fat) < 0.15 * fat, (ridge, fat)
    assert every.min() > 0.4 * fat, every.min()
    assert np.all(ridge < 2.0 * fat), ridge  # the whole front under the skin, not its closest point alone


def test_a_heavier_build_of_the_same_skeleton_has_the_same_biceps_under_a_thicker_layer():
    """The sample's skin moved out 1 cm along its normals (the same bones, 1 cm more fat): the
    fitted biceps keeps its size, its fat depth grows by about the centimetre, and its front
    ridge lies that much deeper under the skin."""
    import copy
    import dataclasses

    from usdarm.fit import muscles as fmuscles

    rig, target = _sample_target()
    skin = rig.skins[target.skin_index]
    triangles = kmeshes.triangulate_faces(skin.face_vertex_counts, skin.face_vertex_indices)[0]
    normals = kmeshes.vertex_normals(skin.bind_points, triangles)
    if np.mean(np.einsum("ij,ij->i", normals, skin.bind_points - skin.bind_points.mean(axis=0))) < 0:
        normals = -normals  # outward
    surface = SkinSurface(skin.bind_points + 1.0 * normals, triangles)
    frames = copy.deepcopy(target.frames)
    frames.measure(surface.first_hit)
    heavier = dataclasses.replace(target, surface=surface, frames=frames)

    def fitted(t):
        tmap = TemplateMap(sample_frames(), t.frames)
        muscles = transfer_muscles(t, tmap)
        fmuscles.lay_under_skin(t, muscles, tmap)
        biceps = next(fm for fm in muscles if fm.name == "bicepsBrachii")
        return biceps, fmuscles.fat_depth(biceps, tmap), _front_ridge_depths(t, biceps)[0].mean()

    lean_biceps, lean_fat, lean_ridge = fitted(target)
    heavy_biceps, heavy_fat, heavy_ridge = fitted(heavier)
    np.testing.assert_allclose(heavy_biceps.spec.axes, lean_biceps.spec.axes, rtol=0.005)  # a with the line o -> i as laid
    assert 0.75 < heavy_fat - lean_fat < 1.25, (lean_fat, heavy_fat)
    assert 0.6 < heavy_ridge - lean_ridge < 1.4, (lean_ridge, heavy_ridge)


def test_the_elbow_contact_and_fold_limits_go_with_sliding(rigged):
    """`usdarm rig` authors the sample's elbow contact, fold limits and release on a body that
    slides, and none of them on one too coarse to slide (the contact's compressed layer would
    keep its stretch)."""
    from usdarm.fit.writer import crease_settings
    from usdarm.sample_arm import stage as sample

    assert crease_settings(0) == {}
    assert crease_settings(60) == dict(elbow_contact=sample.ELBOW_CONTACT, slide_fold_limit=sample.SLIDE_FOLD_LIMIT,
                                       elbow_contact_fold_limit=sample.ELBOW_CONTACT_FOLD_LIMIT,
                                       slide_fold_release=sample.SLIDE_FOLD_RELEASE)
    rig = Rig(Usd.Stage.Open(str(rigged)))
    settings = next(s for s in rig.skins if s.settings is not None).settings
    assert settings.slide_iterations == 0
    assert settings.elbow_contact == "none" and settings.slide_fold_limit == 180.0
    assert settings.elbow_contact_fold_limit == 180.0 and settings.slide_fold_release == 0.0
