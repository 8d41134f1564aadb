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
