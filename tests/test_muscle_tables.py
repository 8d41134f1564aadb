"""Muscle pose tables: exact at their nodes, a pinned interpolation error between them, the exact
hold outside them; the Evaluator's preview modes."""

import numpy as np
import pytest
from pxr import Usd

from usdarm import binding, muscle_tables
from usdarm.evaluate import Evaluator
from usdarm.kernels.meshes import closed_mesh_volume
from usdarm.kernels.polygonize import polygonize
from usdarm.kernels.pose_table import relative_from_coordinates
from usdarm.kernels.preview import match_volume
from usdarm.rig import Rig

from small_rigs import make_tube_rig

FRAMES = 5
#: Between the frames the tables were built from (UsdSkel interpolates the elbow's rotation).
BETWEEN = np.linspace(0.0, FRAMES - 1.0, 4 * FRAMES - 3)


@pytest.fixture(scope="module")
def tube():
    """(BoundRig with tables over its 90-degree elbow flexion, exact frames at BETWEEN, the
    tables by muscle index)."""
    bound = binding.bind(Rig(make_tube_rig(frames=FRAMES, flex_deg=90.0)))
    exact = Evaluator(bound)
    frames = {t: exact.evaluate(t) for t in BETWEEN}
    tabulated = muscle_tables.tabulate(bound)
    assert all(m.table is None for m in bound.muscles)  # the given BoundRig is unchanged
    tables = {m: muscle.table for m, muscle in enumerate(tabulated.muscles) if muscle.table is not None}
    return tabulated, frames, tables


def test_a_hinge_gets_one_axis_tables_for_its_chain_and_sheet_only(tube):
    rig, _, tables = tube
    kinds = {rig.muscles[m].spec.kind for m in tables}
    assert kinds == {"segment", "triangle"}  # the ellipsoid's hold is analytic: no table
    for m, table in tables.items():
        assert table.grid.axes.shape == (1, 6) and table.grid.nodes >= 8
        assert table.offsets.shape == (table.grid.nodes, len(rig.muscles[m].preview.rest_points), 3)


def test_tables_are_exact_at_their_nodes(tube):
    rig, _, tables = tube
    from usdarm.evaluate import exact_muscle_state

    for m, table in tables.items():
        muscle = rig.muscles[m]
        size = float(np.abs(muscle.preview.rest_points).max())
        for q in table.grid.node_coordinates()[[0, table.grid.nodes // 2, -1]]:
            relative = relative_from_coordinates(q, table.pivot, table.length)
            shape, points, volume, _, scale = table.state(muscle, relative)
            e_shape, e_points, e_volume, _, e_scale = exact_muscle_state(muscle, np.eye(4), relative,
                                                                         rtol=muscle_tables.NODE_RTOL)
            assert scale == pytest.approx(e_scale, rel=1e-12) and volume == pytest.approx(e_volume, rel=1e-12)
            # the exact preview offset along its normals to the held volume (float32 offsets)
            assert np.abs(points - match_volume(e_points, muscle.preview.faces, e_volume)).max() <= 1e-5 * size
            assert closed_mesh_volume(points, muscle.preview.faces) == pytest.approx(volume, rel=1e-6)


def test_interpolation_error_bound(tube):
    """The bound the tables keep between their nodes on a 90-degree hinge (measured: radius scale
    within 4.0e-4 of the exact hold's, which stops within 1e-4 of the rest volume; preview points
    within 0.0056 of the preview's grid cell of the exact preview's but at one frame, where the
    chain's fold differs by 0.12 cells; the preview's volume the held one, within 7.6e-7 of rest
    where the exact preview's drifts up to 3.8e-3; true volume on this test's grid: the sheet's
    drift 0.18 % where the exact hold's is 0.13 %)."""
    rig, frames, tables = tube
    evaluator = Evaluator(rig)
    for m in tables:
        muscle = rig.muscles[m]
        faces = muscle.preview_triangles
        size = float(np.max(muscle.shape.radii))
        spacing = 2.0 * size / 16.0  # a grid of its own, finer than the hold's lattice
        fine = lambda shape: closed_mesh_volume(*polygonize(shape, spacing=spacing))  # noqa: E731
        rest_volume = fine(muscle.shape)
        worst_exact = worst_table = 0.0
        for t in BETWEEN:
            exact, ours = frames[t], evaluator.evaluate(t)
            assert abs(ours.muscle_scales[m] / exact.muscle_scales[m] - 1.0) <= 6e-4, t
            distance = np.linalg.norm(ours.muscle_points[m] - exact.muscle_points[m], axis=1).max()
            assert distance <= 0.25 * muscle.preview.spacing, (muscle.spec.name, t, distance)
            preview = closed_mesh_volume(ours.muscle_points[m], faces)
            assert preview == pytest.approx(ours.muscle_volumes[m], rel=1e-6), t
            # the nodes hold their lattice volume within NODE_RTOL: so does a blend of them
            assert abs(preview / muscle.preview.rest_volume - 1.0) <= 2.0 * muscle_tables.NODE_RTOL, t
            if t in BETWEEN[1::4]:  # a frame between each pair of authored ones
                worst_exact = max(worst_exact, abs(fine(exact.muscle_shapes[m]) / rest_volume - 1.0))
                worst_table = max(worst_table, abs(fine(ours.muscle_shapes[m]) / rest_volume - 1.0))
        assert worst_table <= worst_exact + 1e-3, (muscle.spec.name, worst_table, worst_exact)


def test_outside_its_poses_the_exact_hold_and_identical_frames():
    bound = binding.bind(Rig(make_tube_rig(frames=FRAMES, flex_deg=90.0)))
    exact = Evaluator(bound).evaluate(FRAMES - 1.0)
    rig = muscle_tables.tabulate(bound, times=[0.0, 1.0, 2.0])
    assert any(m.table is not None for m in rig.muscles)
    ours = Evaluator(rig).evaluate(FRAMES - 1.0)  # beyond the tables' flexion
    for a, b in zip(exact.muscle_points, ours.muscle_points):
        assert np.array_equal(a, b)
    assert np.array_equal(exact.muscle_scales, ours.muscle_scales)
    assert np.array_equal(exact.skin_points[0], ours.skin_points[0])
    # a volume mode the tables were not held with does not use them either
    paper = Evaluator(rig, volume_mode="paperRule").evaluate(1.5)
    assert np.array_equal(paper.skin_points[0], Evaluator(bound, volume_mode="paperRule").evaluate(1.5).skin_points[0])


def test_an_active_muscle_takes_the_exact_state():
    """The tables hold muscles shaped by their joints alone: at a non-zero activation the
    Evaluator contracts and holds the muscle exactly, tables or not."""
    bound = binding.bind(Rig(make_tube_rig(frames=FRAMES, flex_deg=90.0)))
    tabulated = muscle_tables.tabulate(bound)
    skinning = bound.rig.skinning_transforms(1.5)
    checked = 0
    for plain, muscle in zip(bound.muscles, tabulated.muscles):
        if muscle.table is None or plain.spec.max_shortening <= 0.0:
            continue
        checked += 1
        exact = Evaluator(bound).muscle_state(plain, skinning, 0.5)
        ours = Evaluator(tabulated).muscle_state(muscle, skinning, 0.5)
        assert np.array_equal(exact[1], ours[1]) and exact[4] == ours[4]
        resting = Evaluator(tabulated).muscle_state(muscle, skinning, 0.0)
        assert resting[4] != Evaluator(bound).muscle_state(plain, skinning, 0.0)[4]  # the table's
    assert checked


@pytest.mark.parametrize("with_tables", [False, True])
def test_preview_modes_leave_the_skin_alone(with_tables):
    rig = binding.bind(Rig(make_tube_rig(frames=3, flex_deg=60.0)))
    if with_tables:
        rig = muscle_tables.tabulate(rig)
    t = 1.5
    animated = Evaluator(rig).evaluate(t)
    none = Evaluator(rig, previews="none").evaluate(t)
    rest = Evaluator(rig, previews="rest").evaluate(t)
    assert none.muscle_points == [] and none.muscle_volumes.size == 0
    assert np.array_equal(none.skin_points[0], animated.skin_points[0])
    assert np.array_equal(rest.skin_points[0], animated.skin_points[0])
    assert np.array_equal(rest.muscle_scales, animated.muscle_scales)
    skinning = rig.rig.skinning_transforms(t)
    to_root = rig.rig.skel_to_root
    for muscle, points in zip(rig.muscles, rest.muscle_points):
        origin = skinning[muscle.origin_joint]
        carried = muscle.preview.rest_points @ origin[:3, :3] + origin[3, :3]
        assert np.allclose(points, carried @ to_root[:3, :3] + to_root[3, :3], atol=1e-9)
    with pytest.raises(ValueError, match="previews"):
        Evaluator(rig, previews="some")


def test_the_sample_s_tabulated_muscles_over_its_animation():
    """The built-in sample, every frame: each tabulated preview encloses its held volume, within
    the frame hold's tolerance (1e-4) of rest (measured 4.5e-6: a node whose hold stops short of
    NODE_RTOL; the exact previews drift up to 0.89 %, the brachialis in its fold), and
    each radius scale lies within 6e-4 of the exact hold's (measured: 3.3e-4, the deltoid; true
    volume at 6 cells per radius with the tables: worst the deltoid's -0.167 %, exact -0.168 %)."""
    from usdarm.sample_arm import stage as sample_stage

    bound = binding.bind(Rig(sample_stage.build_sample(Usd.Stage.CreateInMemory())))
    tabulated = muscle_tables.tabulate(bound)
    assert sum(m.table is not None for m in tabulated.muscles) == 5  # the two chains and three sheets
    exact, ours = Evaluator(bound), Evaluator(tabulated)
    for t in bound.rig.time_codes():
        skinning = bound.rig.skinning_transforms(t)
        for plain, muscle in zip(bound.muscles, tabulated.muscles):
            if muscle.table is None:
                continue
            _, points, volume, _, scale = ours.muscle_state(muscle, skinning)
            assert muscle.table.grid.cell(muscle.table.coordinates(
                muscle_tables._relative(skinning, muscle))) is not None, (muscle.spec.name, t)
            assert closed_mesh_volume(points, muscle.preview_triangles) == pytest.approx(volume, rel=1e-6)
            assert abs(volume / muscle.preview.rest_volume - 1.0) <= 1e-4, (muscle.spec.name, t, volume)
            assert abs(scale / exact.muscle_state(plain, skinning)[4] - 1.0) <= 6e-4, (muscle.spec.name, t)


def test_the_tables_are_the_same_for_any_number_of_threads(tube):
    rig, _, tables = tube
    bound = binding.bind(Rig(make_tube_rig(frames=FRAMES, flex_deg=90.0)))
    for threads in (1, 3):
        other = muscle_tables.tabulate(bound, threads=threads)
        for m, table in tables.items():
            theirs = other.muscles[m].table
            assert theirs.key == table.key
            for name in ("scales", "volumes", "paper_volumes", "offsets"):
                assert np.array_equal(getattr(theirs, name), getattr(table, name)), (threads, name)
