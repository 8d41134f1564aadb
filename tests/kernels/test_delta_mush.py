"""Fast paths of the kernels against their reference computations (issue 7). No timings."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from usdarm.kernels import relax as krelax
from usdarm.kernels import skinning as kskinning


def _rotation(axis, angle):
    axis = np.asarray(axis, dtype=np.float64)
    axis = axis / np.linalg.norm(axis)
    x, y, z = axis
    c, s = np.cos(angle), np.sin(angle)
    k = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    return np.eye(3) + s * k + (1.0 - c) * (k @ k)


def _xform(rotation, translation):
    m = np.eye(4)
    m[:3, :3] = rotation.T  # row vectors: p' = p @ m[:3, :3] + m[3, :3]
    m[3, :3] = translation
    return m


@pytest.fixture(scope="module")
def capsule():
    """A closed ellipsoid along z (2,562 vertices): joint 0 below z = -1.5, joint 1 above 1.5,
    blended between; the rest points (n, 3), triangles, joint indices and weights (n, 2)."""
    mesh = trimesh.creation.icosphere(subdivisions=4)
    points = np.asarray(mesh.vertices, dtype=np.float64) * [1.0, 1.0, 5.0]
    triangles = np.asarray(mesh.faces, dtype=np.int64)
    z = points[:, 2]
    w1 = np.clip((z + 1.5) / 3.0, 0.0, 1.0)
    indices = np.stack([np.zeros(len(z), np.int64), np.ones(len(z), np.int64)], axis=1)
    weights = np.stack([1.0 - w1, w1], axis=1)
    order = np.argsort(-weights, axis=1, kind="stable")
    indices = np.take_along_axis(indices, order, axis=1)
    weights = np.take_along_axis(weights, order, axis=1)
    return points, triangles, indices, weights


def _pose(points, indices, weights, xforms):
    prepared = kskinning.prepare_lbs(points, indices, weights)
    return kskinning.skin_prepared_lbs(prepared, xforms)


def test_delta_mush_compiled_equals_reference_bitwise(capsule):
    points, triangles, indices, weights = capsule
    rng = np.random.default_rng(7)
    xforms = np.stack([_xform(np.eye(3), [0.0, 0.0, 0.0]), _xform(_rotation([1, 0.2, 0], 1.1), [0.3, -0.2, 0.5])])
    moved = _pose(points, indices, weights, xforms) + 0.01 * rng.standard_normal(points.shape)
    for iterations in (0, 1, 2, 5):
        mush = krelax.DeltaMush(points, triangles, iterations)
        assert np.array_equal(mush.apply(moved), mush.apply_reference(moved))
        assert np.allclose(mush.apply(points), points, atol=1e-12 * np.abs(points).max())


def test_delta_mush_restricted_matches_full(capsule):
    points, triangles, indices, weights = capsule
    rigid = kskinning.rigid_influence(indices, weights)
    assert (rigid == 0).any() and (rigid == 1).any() and (rigid < 0).any()
    iterations = 4
    full = krelax.DeltaMush(points, triangles, iterations)
    restricted = krelax.DeltaMush(points, triangles, iterations, rigid_joint=rigid)
    assert 0 < len(restricted.affected) < len(points)
    scale = np.abs(points).max()
    for angle in (0.0, 0.4, 1.3):
        xforms = np.stack([
            _xform(_rotation([0, 1, 0.3], 0.2 * angle), [0.1 * angle, 0.0, 0.0]),
            _xform(_rotation([1, 0.2, 0], angle), [0.3, -0.2 * angle, 0.5]),
        ])
        moved = _pose(points, indices, weights, xforms)
        reference = full.apply_reference(moved)
        got = restricted.apply(moved, xforms)
        # the affected vertices: bitwise the unrestricted computation
        assert np.array_equal(got[restricted.affected], full.apply(moved)[restricted.affected])
        # the others: returned as they came in, which is Delta-Mush's result up to rounding
        outside = np.setdiff1d(np.arange(len(points)), restricted.affected)
        assert np.array_equal(got[outside], moved[outside])
        assert np.abs(got - reference).max() <= 1e-12 * scale


def test_delta_mush_restriction_needs_rigid_transforms(capsule):
    points, triangles, indices, weights = capsule
    rigid = kskinning.rigid_influence(indices, weights)
    full = krelax.DeltaMush(points, triangles, 3)
    restricted = krelax.DeltaMush(points, triangles, 3, rigid_joint=rigid)
    xforms = np.stack([_xform(np.eye(3), [0.0, 0.0, 0.0]), _xform(1.2 * np.eye(3), [0.0, 0.0, 0.0])])
    assert not krelax.rigid_transforms(xforms).all()
    moved = _pose(points, indices, weights, xforms)
    # a scaled joint: every vertex relaxed, as without the restriction (and without transforms)
    assert np.array_equal(restricted.apply(moved, xforms), full.apply(moved))
    assert np.array_equal(restricted.apply(moved), full.apply(moved))


def test_rigid_influence_and_transforms():
    indices = np.array([[2, 0], [1, 3], [0, 0], [4, 1]])
    weights = np.array([[1.0, 0.0], [0.5, 0.5], [0.0, 0.0], [1.0, 1e-9]])
    assert kskinning.rigid_influence(indices, weights).tolist() == [2, -1, -1, -1]
    xforms = np.stack([
        _xform(_rotation([1, 2, 3], 0.7), [1.0, 2.0, 3.0]),
        _xform(-np.eye(3), [0.0, 0.0, 0.0]),  # a reflection
        _xform(np.diag([1.0, 1.0, 1.001]), [0.0, 0.0, 0.0]),
    ])
    assert krelax.rigid_transforms(xforms).tolist() == [True, False, False]


# ------------------------------------------------------------------ muscle kernels (issue 7)

from usdarm.kernels.muscles import deform_muscle  # noqa: E402
from usdarm.kernels.parameterize import project_to_level, reconstruct  # noqa: E402
from usdarm.kernels.volume import LATTICE_REACH, LatticeVolume, hold_volume, make_preview  # noqa: E402

from test_kernels_volume import design_muscles  # noqa: E402  (the design's chain and sheet)


def _turned(degrees, pivot):
    """Skinning transform turning about z through ``pivot`` (row vectors)."""
    angle = np.radians(degrees)
    turn = np.array([[np.cos(angle), np.sin(angle), 0], [-np.sin(angle), np.cos(angle), 0], [0, 0, 1]])
    m = np.eye(4)
    m[:3, :3] = turn
    m[3, :3] = pivot - pivot @ turn
    return m


def _folding_muscles():
    """(rest, deformed by the paper's rule) pairs whose previews fold: a 3-segment chain flexed
    130 degrees about its middle, and a 2x2-quad sheet whose insertion edge turns 100 degrees."""
    muscles = design_muscles()
    chain, o, i = muscles["chain"]
    sheet, so, si = muscles["sheet"]
    return {
        "chain": (chain, deform_muscle(chain, o, i, np.eye(4), _turned(130, np.array([1.5, 0, 0])))),
        "sheet": (sheet, deform_muscle(sheet, so, si, np.eye(4), _turned(100, np.array([1.0, 1.0, 0])))),
    }


@pytest.mark.parametrize("kind", ["chain", "sheet"])
def test_fold_relax_compiled_equals_reference(kind):
    """FoldRelax's compiled weights are the array version's bit for bit; its compiled loop
    (gradients from the projection's last step, no sparse product) the array version's to
    rounding: the two gradients differ in the last bits (two implementations of the field), and
    ten iterations on this hard sheet fold grow that to ~1.5e-12 of the size at a few vertices
    (the sample's muscles: <= 5e-16). The poses really fold, so both paths run."""
    rest, now = _folding_muscles()[kind]
    preview = make_preview(rest, 32)
    held = hold_volume(preview, rest, now)
    shape = held.shape
    raw = project_to_level(shape, reconstruct(rest, shape, preview.element, preview.coords), shape.threshold)
    relax = preview.relax
    weight = relax.weights(raw)
    assert np.count_nonzero(weight) > 20  # folded: the loop runs
    assert np.array_equal(weight, relax.weights(raw, compiled=False))
    fast = relax.apply(shape, raw)
    reference = relax.apply(shape, raw, compiled=False)
    assert not np.array_equal(fast, raw)
    scale = np.max(np.abs(raw))
    assert np.max(np.abs(fast - reference)) <= 1e-10 * scale
    assert np.array_equal(fast, relax.apply(shape, raw))  # deterministic
    assert np.array_equal(held.points, fast)  # hold_volume moves its preview with the fast path


@pytest.mark.parametrize("kind", ["chain", "sheet"])
def test_lattice_volume_shared_crossings_equal_reference(kind):
    """Each lattice edge's crossing computed once and shared by its cut cells: the same volumes,
    bit for bit, as computing it in every cell, at any sequence of scales."""
    rest, now = _folding_muscles()[kind]
    spacing = make_preview(rest, 32).lattice_spacing
    fast = LatticeVolume(now, spacing, LATTICE_REACH)
    reference = LatticeVolume(now, spacing, LATTICE_REACH, share_crossings=False)
    for s in (1.0, 0.9, 1.1, 0.97, 1.0, LATTICE_REACH):
        assert fast.volume(s) == reference.volume(s)


@pytest.mark.parametrize("references", [True, False])
def test_chain_reconstruct_compiled_equals_reference(references):
    """The compiled chain rebuild (knot blends included) is the array version's to rounding (its
    sin, cos and atan2 are libm's), with and without the deformed chain's theta references."""
    from dataclasses import replace

    from usdarm.kernels import parameterize as kparameterize

    rest, now = _folding_muscles()["chain"]
    if not references:
        now = replace(now, theta_references=None)
    preview = make_preview(rest, 32)
    blended = (preview.coords[:, 0] < kparameterize.KNOT_BLEND) & (preview.element > 0)
    assert blended.any()  # the knot blend runs
    fast = kparameterize._chain_reconstruct(rest, now, preview.element, preview.coords)
    reference = kparameterize._chain_reconstruct_reference(rest, now, preview.element, preview.coords)
    assert np.max(np.abs(fast - reference)) <= 1e-13 * np.max(np.abs(reference))
    assert np.array_equal(fast, reconstruct(rest, now, preview.element, preview.coords))


def test_lattice_cut_tables_equal_tet_inside():
    """_lattice_volume's per-pattern tables give _tet_inside's fractions bit for bit, for every
    above-pattern of a cell's corners."""
    from usdarm.kernels import volume as kvolume

    rng = np.random.default_rng(3)
    te = rng.uniform(0.0, 1.0, len(kvolume._KUHN_EDGES))
    for mask in range(256):
        above = np.array([(mask >> c) & 1 == 1 for c in range(8)])
        cut = {e for e, (a, b) in enumerate(kvolume._KUHN_EDGES) if above[a] != above[b]}
        count = kvolume._CUT_COUNT[mask]
        assert set(kvolume._CUT_EDGES[mask, :count].tolist()) == cut
        assert all(above[a] and not above[b] for a, b in kvolume._CUT_ENDS[mask, :count])
        for t, tet in enumerate(kvolume._KUHN_TETS):
            expected = kvolume._tet_inside(above, te, tet, kvolume._EDGE_OF)
            kind, edges = kvolume._TET_CASE[mask, t], te[kvolume._TET_EDGES[mask, t]]
            if kind == 0:
                got = 0.0
            elif kind == 1:
                got = 1.0
            elif kind == 2:
                got = edges[0] * edges[1] * edges[2]
            elif kind == 3:
                got = 1.0 - ((1.0 - edges[0]) * (1.0 - edges[1]) * (1.0 - edges[2]))
            else:
                p1, p2, q1, q2 = edges
                got = p1 * p2 * (1.0 - q2) + p1 * q2 * (1.0 - q1) + q1 * q2
            assert got == expected


def test_lattice_volumes_share_work_arrays():
    """Lattices share their thread's work arrays: interleaved evaluations of two lattices (a
    large one first, so the arrays are bigger than the small one needs) give each one's numbers
    bit for bit as a lattice built and evaluated alone."""
    shapes = _folding_muscles()
    chain, sheet = shapes["chain"][1], shapes["sheet"][1]
    spacing = {"chain": make_preview(shapes["chain"][0], 32).lattice_spacing,
               "sheet": make_preview(shapes["sheet"][0], 32).lattice_spacing}
    scales = (1.0, 0.93, 1.1)
    alone = {}
    for name, shape in (("sheet", sheet), ("chain", chain)):
        alone[name] = [LatticeVolume(shape, spacing[name], LATTICE_REACH).volume(s) for s in scales]
    big = LatticeVolume(sheet, spacing["sheet"] / 2.0, LATTICE_REACH)  # grows the work arrays
    big.volume(1.0)
    a = LatticeVolume(sheet, spacing["sheet"], LATTICE_REACH)
    b = LatticeVolume(chain, spacing["chain"], LATTICE_REACH)
    for k, s in enumerate(scales):
        assert b.volume(s) == alone["chain"][k]
        assert a.volume(s) == alone["sheet"][k]


def test_shape_kept_values_follow_their_fields():
    """A shape's kept values (theta frames, packings) are read-only, shared by scaled copies,
    and computed anew when a field they depend on changes, in place or assigned."""
    from usdarm.kernels.parameterize import _pack, packed_field

    rest, now = _folding_muscles()["chain"]
    frames = now.theta_frames()
    assert all(not f.flags.writeable for f in frames)
    assert now.theta_frames() is frames
    assert now.scaled(1.1).theta_frames() is frames  # radii do not move them
    packed = packed_field(now)
    assert packed[1].flags.writeable  # callers get copies
    for x, y in zip(packed_field(now.scaled(1.1))[1:], _pack(now.scaled(1.1))[1:]):
        assert np.array_equal(x, y)  # the copy's radii count
    now.points[1] += 0.05  # in place
    fresh = now.theta_frames()
    assert fresh is not frames and not np.array_equal(fresh[0], frames[0])
    for x, y in zip(packed_field(now)[1:], _pack(now)[1:]):
        assert np.array_equal(x, y)
    now.theta_references = None  # assigned
    assert np.array_equal(now.theta_frames()[1], now._theta_frames()[1])


def _umbrella_by_scipy(n_points, triangles, step=0.5):
    """umbrella_operator as it was built: a COO of the 6t directed corner pairs, then scipy."""
    import scipy.sparse

    tri = np.asarray(triangles, dtype=np.int64)
    i = np.concatenate([tri[:, 0], tri[:, 1], tri[:, 2], tri[:, 1], tri[:, 2], tri[:, 0]])
    j = np.concatenate([tri[:, 1], tri[:, 2], tri[:, 0], tri[:, 0], tri[:, 1], tri[:, 2]])
    adjacency = scipy.sparse.coo_matrix((np.ones(i.size), (i, j)), shape=(n_points, n_points)).tocsr()
    adjacency.data[:] = 1.0
    degree = np.asarray(adjacency.sum(axis=1)).reshape(-1)
    inverse = np.divide(1.0, degree, out=np.zeros_like(degree), where=degree > 0)
    keep = np.where(degree > 0, 1.0 - step, 1.0)
    return (scipy.sparse.diags(keep) + scipy.sparse.diags(step * inverse) @ adjacency).tocsr()


def test_umbrella_operator_is_scipys_entry_for_entry(capsule):
    """The compiled CSR build is the scipy construction's matrix, in its entry order (the
    order the smoothing sums in), also with degenerate triangles (a repeated corner: the
    vertex its own neighbour), unused vertices and steps that zero the diagonal or the rest."""
    points, triangles = capsule[:2]
    rng = np.random.default_rng(7)
    odd = rng.integers(0, 30, size=(60, 3))
    odd[:5, 1] = odd[:5, 0]
    odd[5] = 7
    for n, tri, step in ((len(points), triangles, 0.5), (40, odd, 0.5), (40, odd, 0.3), (40, odd, 1.0),
                         (40, odd, 0.0)):
        got, want = krelax.umbrella_operator(n, tri, step), _umbrella_by_scipy(n, tri, step)
        for name in ("indptr", "indices", "data"):
            assert np.array_equal(getattr(got, name), getattr(want, name)), (n, step, name)


def test_delta_mush_frame_neighbours_and_detail_as_numpy_computes_them(capsule):
    """__init__'s compiled frame neighbours and blockwise rest detail are the numpy ones."""
    points, triangles = capsule[:2]
    mush = krelax.DeltaMush(points, triangles, 4)
    n = len(points)
    first = np.full(n, -1, dtype=np.int64)
    for a, b in ((0, 1), (1, 2), (2, 0)):
        unset = first[triangles[:, a]] < 0
        first[triangles[unset, a]] = triangles[unset, b]
    assert np.array_equal(mush.neighbour, np.where(first >= 0, first, np.arange(n)))
    smooth = mush._smooth_reference(points)
    want = np.einsum("nij,nj->ni", mush._frames(smooth), points - smooth)
    old_block = krelax.DeltaMush._DELTA_BLOCK
    try:
        krelax.DeltaMush._DELTA_BLOCK = 1000  # several blocks, the last one short
        blocked = krelax.DeltaMush(points, triangles, 4).delta
    finally:
        krelax.DeltaMush._DELTA_BLOCK = old_block
    assert np.array_equal(mush.delta, want)
    assert np.array_equal(blocked, want)
