"""show: stages and evaluated frames as render scenes (arrays only: no picture is drawn here)."""

import numpy as np
import pytest
from pxr import Usd

from usdarm import bake, binding, show
from usdarm.errors import UsdArmError
from usdarm.evaluate import Evaluator
from usdarm.rig import Rig

from small_rigs import make_tube_rig

TIME = 2.0


@pytest.fixture(scope="module")
def tube(tmp_path_factory):
    root = tmp_path_factory.mktemp("show")
    rig_path, baked_path = root / "rig.usda", root / "baked.usda"
    make_tube_rig(rig_path, frames=3, flex_deg=100)
    bake.bake_file(rig_path, baked_path, progress=False)
    return rig_path, baked_path


def test_a_baked_stage_shows_what_the_evaluator_computed(tube):
    """scene_from_stage of the bake equals scene_from_frame of the same frame evaluated in memory
    (to the float32 the bake stores)."""
    rig_path, baked_path = tube
    bound = binding.bind(Rig(Usd.Stage.Open(str(rig_path))))
    from_frame = show.scene_from_frame(bound, Evaluator(bound).evaluate(TIME))
    baked = Usd.Stage.Open(str(baked_path))
    assert show.is_unbaked_rig(Usd.Stage.Open(str(rig_path))) and not show.is_unbaked_rig(baked)
    from_stage = show.scene_from_stage(baked, TIME)
    by_name = {mesh.name: mesh for mesh in from_stage.meshes}
    assert sorted(by_name) == sorted(mesh.name for mesh in from_frame.meshes)
    for mesh in from_frame.meshes:
        other = by_name[mesh.name]
        assert other.role == mesh.role
        np.testing.assert_array_equal(other.faces, mesh.faces)
        scale = np.abs(mesh.points).max()
        np.testing.assert_allclose(other.points, mesh.points, atol=1e-6 * scale)
    assert len(from_frame.bones) == len(bound.rig.joints) - 1


def test_scene_from_frame_puts_skins_and_previews_in_world_space():
    bound = binding.bind(Rig(make_tube_rig(frames=3)))
    frame = Evaluator(bound).evaluate(1.0)
    scene = show.scene_from_frame(bound, frame)
    skins = [m for m in scene.meshes if m.role == "skin"]
    muscles = [m for m in scene.meshes if m.role == "muscle"]
    assert len(skins) == len(bound.skins) and len(muscles) == len(bound.muscles)
    np.testing.assert_allclose(skins[0].points, frame.skin_points[0])  # the tube's transforms are identities
    assert [m.name for m in muscles] == [m.spec.name for m in bound.muscles]
    assert not [m for m in show.scene_from_frame(bound, frame, skins=False).meshes if m.role == "skin"]


def test_render_file_refuses_bad_outputs_before_any_work(tube, tmp_path):
    rig_path, _ = tube
    with pytest.raises(UsdArmError, match="extension"):
        show.render_file(rig_path, tmp_path / "picture.jpg")
    with pytest.raises(UsdArmError, match="folder"):
        show.render_file(rig_path, tmp_path / "missing" / "picture.png")
    assert list(tmp_path.iterdir()) == []


def test_a_bake_draws_the_bones_of_its_deactivated_skeleton_where_they_moved(tube):
    """A bake deactivates its Skeleton; skeletons_of_bake reads it from the same layers anyway, and the
    joints drawn are the rig's joints at that time (skeleton -> world), not the rest pose."""
    rig_path, baked_path = tube
    rig = Rig(Usd.Stage.Open(str(rig_path)))
    baked = Usd.Stage.Open(str(baked_path))
    assert show.scene_from_stage(baked, TIME).bones == []  # the composed bake has no active Skeleton
    scene = show.scene_from_stage(baked, TIME, skeleton_stage=show.skeletons_of_bake(baked))
    assert len(scene.bones) == len(rig.joints) - 1
    expected = rig.joint_skel_transforms(TIME)[:, 3, :3] @ rig.skel_to_root[:3, :3] + rig.skel_to_root[3, :3]
    np.testing.assert_allclose(scene.joints, expected, atol=1e-6)
    assert not np.allclose(scene.joints, rig.bind_transforms[:, 3, :3])  # the elbow flexed
    assert baked.GetPrimAtPath("/Arm/Skel").IsActive() is False  # the bake's own stage is untouched


@pytest.mark.parametrize("which", ["baked", "unbaked"])
def test_pictures_of_one_file_share_one_camera(tube, tmp_path, monkeypatch, which):
    """Every frame of one file, baked or not, is framed alike: the camera frames the whole animation."""
    from usdarm import render

    rig_path, baked_path = tube
    path = baked_path if which == "baked" else rig_path
    cameras, scenes = [], []

    def record(scene, out, **kw):
        cameras.append(kw["camera"])
        scenes.append(scene)
        return out

    monkeypatch.setattr(render, "render_png", record)
    for frame in (0.0, TIME):
        show.render_file(path, tmp_path / f"f{frame:g}.png", frame=frame, progress=False)
    assert cameras[0] is not None and cameras[0] == cameras[1]
    for scene in scenes:  # and it frames what each picture draws
        box = render.camera_for_bounds(scene.bounds(), view="front", up_axis=scene.up_axis)
        assert cameras[0].scene_size >= box.scene_size * (1 - 1e-9)


def test_a_frame_past_the_animation_warns_in_one_line(tube, tmp_path, monkeypatch, capsys):
    from usdarm import cli, render

    _, baked_path = tube
    monkeypatch.setattr(render, "render_png", lambda scene, path, **kw: path)
    assert cli.main(["render", str(baked_path), "-o", str(tmp_path / "late.png"), "--frame", "999"]) == 0
    err = capsys.readouterr().err.splitlines()
    assert err == [f"usdarm: {baked_path}: --frame 999 lies outside the animation (0-2): it shows the pose at 2"]


def test_demo_frames_sample_the_whole_motion():
    from usdarm import demo
    from usdarm.sample_arm import motion

    assert demo.demo_times(None) is None
    assert demo.demo_times(1) == [motion.FIRST_FRAME]
    five = demo.demo_times(5)
    assert five == [0.0, 12.0, 24.0, 36.0, 48.0]
    assert five[0] == motion.FIRST_FRAME and five[-1] == motion.LAST_FRAME
    assert motion.FULL_FLEXION_FRAME in five
    assert len(demo.demo_times(49)) == 49
