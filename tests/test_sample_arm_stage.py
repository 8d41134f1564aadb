"""The built-in sample as a stage, and the skin it bakes: better than plain skinning where it counts."""

import subprocess
import sys

import numpy as np
import pytest
from pxr import Usd

from usdarm import binding, metrics
from usdarm.sample_arm import motion as sample_motion
from usdarm.sample_arm import stage as sample_stage
from usdarm.evaluate import Evaluator
from usdarm.kernels import meshes as kmeshes
from usdarm.kernels.meshes import closed_mesh_volume
from usdarm.rig import Rig


@pytest.fixture(scope="module")
def sample_path(tmp_path_factory):
    path = tmp_path_factory.mktemp("sample") / "arm.usda"
    sample_stage.write_sample(path)
    return path


@pytest.fixture(scope="module")
def rig(sample_path):
    return binding.bind(Rig(Usd.Stage.Open(str(sample_path))))


def test_sample_in_a_fresh_python_is_a_valid_three_layer_arm(sample_path):
    script = r"""
import sys, json
import usdarm
from pxr import Usd, UsdGeom, UsdSkel, UsdValidation
from usdarm.kernels import meshes
import numpy as np
s = Usd.Stage.Open(sys.argv[1])
types = sorted({str(p.GetTypeName()) for p in s.Traverse() if str(p.GetTypeName()).startswith('Arm')})
skel = [p for p in s.Traverse() if p.IsA(UsdSkel.Skeleton)][0]
joints = len(UsdSkel.Skeleton(skel).GetJointsAttr().Get())
anims = [p for p in s.Traverse() if p.IsA(UsdSkel.Animation)]
frames = len(UsdSkel.Animation(anims[0]).GetRotationsAttr().GetTimeSamples())
mesh = UsdGeom.Mesh(s.GetPrimAtPath('/Arm/Skin'))
n = len(mesh.GetPointsAttr().Get())
closed = bool(meshes.is_closed_manifold(mesh.GetFaceVertexCountsAttr().Get(), mesh.GetFaceVertexIndicesAttr().Get()))
ctx = UsdValidation.ValidationContext(UsdValidation.ValidationRegistry().GetOrLoadAllValidators())
errors = [str(e.GetMessage()) for e in ctx.Validate(s) if e.GetType() == UsdValidation.ValidationErrorType.Error]
print(json.dumps(dict(types=types, joints=joints, frames=frames, n=n, closed=closed, errors=errors,
                      up=UsdGeom.GetStageUpAxis(s), mpu=UsdGeom.GetStageMetersPerUnit(s),
                      fps=s.GetTimeCodesPerSecond(), default=s.GetDefaultPrim().GetName(),
                      subdiv=mesh.GetSubdivisionSchemeAttr().Get())))
"""
    import json

    out = subprocess.run([sys.executable, "-c", script, str(sample_path)], capture_output=True, text=True, check=True)
    info = json.loads(out.stdout.strip().splitlines()[-1])
    assert info["types"] == ["ArmPointMuscle", "ArmSegmentMuscle", "ArmTriangleMuscle"]
    assert info["joints"] >= 8 and info["frames"] >= 48
    assert 10_000 <= info["n"] <= 60_000 and info["closed"]
    assert info["errors"] == []
    assert (info["up"], info["mpu"], info["fps"], info["default"], info["subdiv"]) == ("Y", 0.01, 24.0, "Arm", "none")


def test_sample_bytes_are_the_same_on_every_run(sample_path, tmp_path):
    again = tmp_path / "again.usda"
    sample_stage.write_sample(again)
    assert again.read_bytes() == sample_path.read_bytes()


def test_bind_pose_reproduces_the_rest_skin(rig):
    skin = rig.skins[0].skin
    frame = Evaluator(rig).evaluate(sample_motion.FIRST_FRAME)
    diagonal = np.linalg.norm(skin.points.max(axis=0) - skin.points.min(axis=0))
    assert np.abs(frame.skin_points[0] - skin.points).max() <= 1e-5 * diagonal


def test_elbow_flexion_better_than_lbs(rig):
    """Frames 0..24 (elbow 0 -> 130 deg with pronation): finite, volume, stretch and squash bounded,
    biceps side bulges."""
    skin = rig.skins[0].skin
    triangles = kmeshes.triangulate_faces(skin.face_vertex_counts, skin.face_vertex_indices)[0]
    edges = kmeshes.unique_edges(skin.face_vertex_counts, skin.face_vertex_indices)
    roles = rig.rig.skeleton_settings.roles
    gh, uh = rig.rig.joints.index(roles["GH"]), rig.rig.joints.index(roles["UH"])
    front = metrics.front_of_upper_arm(skin.points, rig.rig.bind_transforms[gh, 3, :3], rig.rig.bind_transforms[uh, 3, :3],
                                       np.array([0.0, 0.0, 1.0]), max_radius=8.0)
    assert len(front) > 100
    rest_distance = metrics.point_line_distance(skin.points[front], rig.rig.bind_transforms[gh, 3, :3],
                                                rig.rig.bind_transforms[uh, 3, :3]).mean()
    usdarm, lbs = Evaluator(rig), Evaluator(rig, muscles=False)
    # every frame: the crease's squash after sliding is not monotonic in the pose (one frame
    # between two sampled ones reached 2.6x while they stayed under 2.2x)
    for time in range(sample_motion.FIRST_FRAME, sample_motion.FULL_FLEXION_FRAME + 1):
        joints = rig.rig.joint_skel_transforms(time)[:, 3, :3]
        m = metrics.skin_frame_metrics(skin.points, usdarm.evaluate(time).skin_points[0], triangles, edges, front,
                                       joints[gh], joints[uh])
        assert m.finite
        assert abs(m.volume_ratio - 1.0) <= 0.03, time
        assert m.max_stretch <= 2.5, time
        assert m.max_squash <= 2.5, time  # the crease's squash is spread by skin sliding
    flex = sample_motion.FULL_FLEXION_FRAME
    joints = rig.rig.joint_skel_transforms(flex)[:, 3, :3]
    ours = metrics.point_line_distance(usdarm.evaluate(flex).skin_points[0][front], joints[gh], joints[uh]).mean()
    theirs = metrics.point_line_distance(lbs.evaluate(flex).skin_points[0][front], joints[gh], joints[uh]).mean()
    assert theirs < rest_distance, "plain LBS pulls the front of the upper arm in"
    assert ours > rest_distance, "usdarm's biceps pushes it out"
    # the upper arm's hold keeps the crease's upper side up, the muscles bulge it (+2.75 %)
    assert ours > 1.02 * rest_distance, ours / rest_distance


def test_shoulder_abduction_within_issue_4_bounds(rig):
    """Frames 24..48 (elbow back to straight, the arm raised from the 30-degree A-pose to 103
    degrees): finite, no edge stretched or squashed past 2.5x (the armpit: 2.1x, LBS 6.3x), the
    closed volume within 3 % (+2.3 %; from a 13-degree bind the armpit's web made it +3.7 %)."""
    skin = rig.skins[0].skin
    triangles = kmeshes.triangulate_faces(skin.face_vertex_counts, skin.face_vertex_indices)[0]
    edges = kmeshes.unique_edges(skin.face_vertex_counts, skin.face_vertex_indices)
    usdarm = Evaluator(rig)
    for time in range(sample_motion.FULL_FLEXION_FRAME, sample_motion.LAST_FRAME + 1):
        points = usdarm.evaluate(time).skin_points[0]
        assert np.all(np.isfinite(points)), time
        stretch, squash = metrics.edge_ratios(skin.points, points, edges)
        assert squash <= 2.5, (time, squash)
        assert stretch <= 2.5, (time, stretch)
        assert abs(metrics.volume_ratio(skin.points, points, triangles) - 1.0) <= 0.03, time


def test_every_preview_mesh_keeps_its_rest_volume_within_one_percent(rig):
    """The 1 % volume bound at every frame of the sample, on the preview mesh (what a viewer
    shows), not only the held true volume (the worst: brachialis -0.92 % at frame 19)."""
    evaluator = Evaluator(rig)
    for time in range(sample_motion.FIRST_FRAME, sample_motion.LAST_FRAME + 1):
        frame = evaluator.evaluate(time)
        for muscle, points in zip(rig.muscles, frame.muscle_points):
            ratio = closed_mesh_volume(points, muscle.preview_triangles) / muscle.preview.rest_volume
            assert abs(ratio - 1.0) <= 0.01, (muscle.spec.path, time, ratio)


def test_upper_arm_hold_needs_a_humerus(rig):
    """arm:limbHold moves the flexed sample's skin; with GH and UH mapped to one joint (no
    humerus to hold about) the evaluator gives what limbHold = none gives. The elbow's contact,
    which needs the same roles, is off throughout."""
    flex = sample_motion.FULL_FLEXION_FRAME
    settings, roles = rig.skins[0].skin.settings, rig.rig.skeleton_settings.roles
    uh, contact = roles["UH"], settings.elbow_contact
    try:
        settings.elbow_contact = "none"
        held = Evaluator(rig).evaluate(flex).skin_points[0]
        settings.limb_hold = "none"
        plain = Evaluator(rig).evaluate(flex).skin_points[0]
        settings.limb_hold = "upperArm"
        roles["UH"] = roles["GH"]
        one_joint = Evaluator(rig).evaluate(flex).skin_points[0]
    finally:
        settings.limb_hold, roles["UH"], settings.elbow_contact = "upperArm", uh, contact
    assert np.abs(held - plain).max() > 0.5  # cm
    np.testing.assert_array_equal(one_joint, plain)
