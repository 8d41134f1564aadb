"""rig.Rig: a read-only view of the stage, read once; time queries take the time as an argument."""

import numpy as np
import pytest
from pxr import Usd, UsdGeom, UsdSkel

from usdarm.errors import UsdArmError
from usdarm.rig import Rig, layer_stack_paths, open_stage

from small_rigs import make_tube_rig


def test_reading_a_rig_changes_nothing_on_the_stage():
    stage = make_tube_rig(frames=3)
    before = stage.GetRootLayer().ExportToString()
    rig = Rig(stage)
    rig.skinning_transforms(1.0)
    rig.time_codes()
    assert stage.GetRootLayer().ExportToString() == before


def test_the_rig_reads_what_the_stage_authors():
    stage = make_tube_rig(frames=3)
    rig = Rig(stage)
    skel = UsdSkel.Skeleton(stage.GetPrimAtPath("/Arm/Skel"))
    assert rig.joints == [str(j) for j in skel.GetJointsAttr().Get()]
    assert rig.parents[0] == -1 and all(0 <= p < j for j, p in enumerate(rig.parents) if j)
    skin = rig.skins[0]
    points = np.array(UsdGeom.Mesh(stage.GetPrimAtPath(skin.path)).GetPointsAttr().Get(), dtype=np.float64)
    np.testing.assert_array_equal(skin.points, points)
    np.testing.assert_allclose(skin.bind_points, points @ skin.geom_bind[:3, :3] + skin.geom_bind[3, :3])
    assert int(skin.face_vertex_counts.sum()) == skin.face_vertex_indices.size
    for muscle in rig.muscles:
        assert rig.joints[muscle.origin_joint] == muscle.spec.origin_joint
        assert rig.joints[muscle.insertion_joint] == muscle.spec.insertion_joint
        assert rig.muscle_index(muscle.spec.path) == rig.muscles.index(muscle)
    assert [rig.muscles[m].spec.path for m in skin.muscle_ids] == list(skin.settings.muscles)


@pytest.mark.parametrize("time", [0.0, 1.0, 2.5])
def test_skinning_transforms_are_inverse_bind_times_the_pose(time):
    rig = Rig(make_tube_rig(frames=4, flex_deg=80))
    expected = np.linalg.inv(rig.bind_transforms) @ rig.joint_skel_transforms(time)
    np.testing.assert_allclose(rig.skinning_transforms(time), expected, atol=1e-9)


def test_bind_pose_skinning_is_the_identity():
    rig = Rig(make_tube_rig(frames=3))
    np.testing.assert_allclose(rig.skinning_transforms(0.0), np.broadcast_to(np.eye(4), (len(rig.joints), 4, 4)),
                               atol=1e-9)


def test_time_codes_refuse_an_empty_range():
    rig = Rig(make_tube_rig(frames=3))
    with pytest.raises(UsdArmError, match="empty"):
        rig.time_codes(2.0, 1.0)


def test_open_stage_errors_name_the_file(tmp_path):
    with pytest.raises(UsdArmError, match="does not exist"):
        open_stage(tmp_path / "missing.usda")
    with pytest.raises(UsdArmError, match="is a directory"):
        open_stage(tmp_path)
    bad = tmp_path / "bad.usda"
    bad.write_text("#usda 1.0\n(\n  this is not usda\n")
    with pytest.raises(UsdArmError, match="cannot be read") as info:
        open_stage(bad)
    assert "bad.usda" in str(info.value) and "\n" not in str(info.value)


def test_layer_stack_paths_list_every_sublayer(tmp_path):
    base = tmp_path / "base.usda"
    make_tube_rig(base, frames=2)
    over = Usd.Stage.CreateNew(str(tmp_path / "over.usda"))
    over.GetRootLayer().subLayerPaths.append("base.usda")
    over.GetRootLayer().Save()
    paths = layer_stack_paths(open_stage(tmp_path / "over.usda"))
    assert base.resolve() in paths and (tmp_path / "over.usda").resolve() in paths


def test_a_stage_without_a_skeleton_is_one_error():
    stage = Usd.Stage.CreateInMemory()
    UsdGeom.Xform.Define(stage, "/World")
    with pytest.raises(UsdArmError, match="no UsdSkel Skeleton"):
        Rig(stage)
