"""binding.bind: new data from a Rig (the Rig unchanged), equal to what `usdarm bind` authors."""

import dataclasses

import numpy as np
import pytest
from pxr import Usd

from usdarm import bake, binding
from usdarm.evaluate import Evaluator
from usdarm.rig import Rig

from small_rigs import make_tube_rig

MUSCLE_FIELDS = ("muscle_index", "muscle_element", "muscle_coords", "rest_field", "local_weight")


@pytest.fixture(scope="module")
def tube_files(tmp_path_factory):
    root = tmp_path_factory.mktemp("binding")
    rig_path, bound_path = root / "rig.usda", root / "bound.usda"
    make_tube_rig(rig_path, frames=3, flex_deg=100)
    bake.bind_file(rig_path, bound_path)
    return rig_path, bound_path


def test_bind_leaves_the_rig_as_it_was():
    rig = Rig(make_tube_rig(frames=2))
    assert all(skin.authored is None for skin in rig.skins)
    joint_order = [list(skin.joint_order) for skin in rig.skins]
    bound = binding.bind(rig)
    assert bound.rig is rig
    assert all(skin.authored is None for skin in rig.skins), "bind must not write bindings into the Rig"
    assert [list(skin.joint_order) for skin in rig.skins] == joint_order
    assert [b.skin for b in bound.skins] == rig.skins and [b.muscle for b in bound.muscles] == rig.muscles
    again = binding.bind(rig)
    for a, b in zip(bound.skins, again.skins):
        np.testing.assert_array_equal(a.joint_weights, b.joint_weights)
        for name in MUSCLE_FIELDS:
            np.testing.assert_array_equal(getattr(a.muscles, name), getattr(b.muscles, name))


def test_computed_binding_has_the_authored_dtypes_and_valid_values():
    bound = binding.bind(Rig(make_tube_rig(frames=2)))
    skin = bound.skins[0]
    assert skin.joints_computed and skin.muscles_computed
    assert skin.joint_indices.dtype == np.int32 and skin.joint_weights.dtype == np.float32
    assert skin.joint_indices.shape == (len(skin.skin.points), binding.MAX_INFLUENCES)
    np.testing.assert_allclose(skin.joint_weights.sum(axis=1), 1.0, atol=1e-6)
    assert skin.joint_order == tuple(bound.rig.joints)
    m = skin.muscles
    assert m.muscle_index.dtype == np.int32 and m.muscle_coords.dtype == np.float32
    bound_rows = m.muscle_index >= 0
    assert bound_rows.any()
    assert np.all((m.local_weight[bound_rows] > 0) & (m.local_weight[bound_rows] <= 1))
    assert np.all(m.local_weight[~bound_rows] == 0)
    # the rest field is the bound muscle's own field at the vertex (so the skin is exact at rest)
    for slot, muscle_id in enumerate(skin.skin.muscle_ids):
        rows = np.flatnonzero(m.muscle_index == slot)
        if rows.size:
            field = bound.muscles[muscle_id].shape.field(skin.skin.bind_points[rows])
            np.testing.assert_allclose(m.rest_field[rows], field.astype(np.float32), rtol=1e-6)


def test_bound_rig_round_trips_through_usdarm_bind(tube_files):
    """The layer `usdarm bind` writes reads back as exactly the binding computed in memory."""
    rig_path, bound_path = tube_files
    in_memory = binding.bind(Rig(Usd.Stage.Open(str(rig_path))))
    from_file = binding.bind(Rig(Usd.Stage.Open(str(bound_path))))
    for a, b in zip(in_memory.skins, from_file.skins):
        assert not b.joints_computed and not b.muscles_computed, "an authored binding is kept, not recomputed"
        np.testing.assert_array_equal(a.joint_indices, b.joint_indices)
        np.testing.assert_array_equal(a.joint_weights, b.joint_weights)
        assert a.joint_order == b.joint_order
        for name in MUSCLE_FIELDS:
            np.testing.assert_array_equal(getattr(a.muscles, name), getattr(b.muscles, name))
    t = 2.0
    np.testing.assert_array_equal(Evaluator(in_memory).evaluate(t).skin_points[0],
                                  Evaluator(from_file).evaluate(t).skin_points[0])


PREVIEW_ARRAYS = ("faces", "rest_points", "element", "coords")
PREVIEW_MEASURES = ("spacing", "rest_volume", "lattice_spacing", "lattice_volume", "volume_exponent")


def _assert_same_preview(a, b):
    for name in PREVIEW_ARRAYS:
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
        assert getattr(a, name).dtype == getattr(b, name).dtype, name
    for name in PREVIEW_MEASURES:
        x, y = getattr(a, name), getattr(b, name)
        assert x == y or (np.isnan(x) and np.isnan(y)), name
    np.testing.assert_array_equal(a.relax.mean.toarray(), b.relax.mean.toarray())
    np.testing.assert_array_equal(a.relax.judged, b.relax.judged)


def test_usdarm_bind_stores_the_rest_previews_a_bake_reuses(tube_files):
    """The rest previews `usdarm bind` stores read back as the very arrays binding builds: a bind
    from the bound layer polygonizes nothing and evaluates the same frames, bit for bit."""
    rig_path, bound_path = tube_files
    in_memory = binding.bind(Rig(Usd.Stage.Open(str(rig_path))))
    rig = Rig(Usd.Stage.Open(str(bound_path)))
    assert all(m.stored_preview is not None for m in rig.muscles)
    from_file = binding.bind(rig)
    assert all(m.preview_computed for m in in_memory.muscles)
    assert not any(m.preview_computed for m in from_file.muscles), "a stored preview is reused, not rebuilt"
    for a, b in zip(in_memory.muscles, from_file.muscles):
        _assert_same_preview(a.preview, b.preview)
    for t in (1.0, 2.0):
        a, b = Evaluator(in_memory).evaluate(t), Evaluator(from_file).evaluate(t)
        for x, y in zip(a.muscle_points, b.muscle_points):
            np.testing.assert_array_equal(x, y)
        np.testing.assert_array_equal(a.muscle_volumes, b.muscle_volumes)


def test_a_stored_preview_of_another_shape_is_rebuilt(tube_files, caplog):
    """A muscle edited after `usdarm bind` (its radii here) does not get the stale stored preview."""
    from pxr import Vt

    _, bound_path = tube_files
    stage = Usd.Stage.Open(str(bound_path))
    muscle = next(m for m in Rig(stage).muscles if m.spec.radii is not None)
    stage.SetEditTarget(stage.GetSessionLayer())
    radii = stage.GetPrimAtPath(muscle.spec.path).GetAttribute("arm:radii")
    radii.Set(Vt.FloatArray([float(r) * 1.1 for r in radii.Get()]))
    edited = Rig(stage)
    with caplog.at_level("WARNING", logger="usdarm"):
        bound = binding.bind(edited)
    index = [m.spec.path for m in edited.muscles].index(muscle.spec.path)
    assert bound.muscles[index].preview_computed
    assert "stored rest preview" in caplog.text
    fresh = binding.bind_muscle(dataclasses.replace(edited.muscles[index], stored_preview=None))
    _assert_same_preview(bound.muscles[index].preview, fresh.preview)
    others = [m for i, m in enumerate(bound.muscles) if i != index]
    assert not any(m.preview_computed for m in others)


def test_rebind_recomputes_what_the_stage_authors(tube_files):
    _, bound_path = tube_files
    rig = Rig(Usd.Stage.Open(str(bound_path)))
    kept, rebound = binding.bind(rig), binding.bind(rig, rebind=True)
    assert rebound.skins[0].joints_computed and rebound.skins[0].muscles_computed
    np.testing.assert_array_equal(kept.skins[0].joint_weights, rebound.skins[0].joint_weights)


def test_a_skin_without_arm_skin_api_has_no_muscle_binding():
    bound = binding.bind(Rig(make_tube_rig(frames=2, muscles=False)))
    assert bound.skins[0].muscles is None and not bound.skins[0].muscles_computed
    assert bound.muscles == ()


def test_bound_muscles_carry_their_rest_state():
    bound = binding.bind(Rig(make_tube_rig(frames=2)))
    for muscle in bound.muscles:
        assert muscle.rest_volume > 0
        assert muscle.preview_triangles.shape[1] == 3
        assert muscle.preview_rest_points.shape[1] == 3
        # every rest preview point lies on the rest iso-surface f = T
        f = muscle.shape.field(muscle.preview_rest_points)
        np.testing.assert_allclose(f, muscle.spec.threshold, atol=1e-3)
        assert (muscle.fractions is None) == (muscle.spec.kind == "point")


def test_the_evaluator_takes_a_bound_rig_only():
    with pytest.raises(TypeError, match="BoundRig"):
        Evaluator(Rig(make_tube_rig(frames=2)))
