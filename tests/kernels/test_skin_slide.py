"""Skin sliding (kernels/skin_slide.py): exact where nothing is off band, spreads a squash,
stays in the deformed surface's tangent planes, and does not depend on the thread count."""

import numba
import numpy as np
import pytest

from usdarm.kernels.meshes import unique_edges, vertex_normals
from usdarm.kernels.skin_slide import ANCHOR_FACING, BAND, SkinSlide


def grid(n=21, size=2.0):
    """A flat (n x n) grid in z = 0 and its triangles."""
    g = np.linspace(0.0, size, n)
    x, y = np.meshgrid(g, g, indexing="ij")
    points = np.c_[x.ravel(), y.ravel(), np.zeros(n * n)]
    idx = np.arange(n * n).reshape(n, n)
    tris = []
    for i in range(n - 1):
        for j in range(n - 1):
            tris += [[idx[i, j], idx[i + 1, j], idx[i + 1, j + 1]], [idx[i, j], idx[i + 1, j + 1], idx[i, j + 1]]]
    tris = np.array(tris)
    return points, tris, unique_edges(np.full(len(tris), 3), tris.reshape(-1))


def ratios(rest, points, edges):
    return (np.linalg.norm(points[edges[:, 1]] - points[edges[:, 0]], axis=1)
            / np.linalg.norm(rest[edges[:, 1]] - rest[edges[:, 0]], axis=1))


def test_rest_and_rigid_motion_are_returned_bit_for_bit():
    rest, tris, edges = grid()
    slide = SkinSlide(rest, edges, tris, 30)
    assert np.array_equal(slide.apply(rest), rest)
    q, _ = np.linalg.qr(np.random.default_rng(3).normal(size=(3, 3)))
    moved = rest @ q + [1.0, -2.0, 0.5]
    assert np.array_equal(slide.apply(moved), moved)


def squeezed(rest):
    """The middle column of the grid pinched to a tenth of its width in x (a crease)."""
    x = rest[:, 0]
    pinched = np.where(np.abs(x - 1.0) < 0.15, 1.0 + 0.1 * (x - 1.0), np.where(x > 1.0, x - 0.135, x + 0.135))
    return np.c_[pinched, rest[:, 1], rest[:, 2]]


def test_a_crease_squash_is_spread_within_the_surface():
    rest, tris, edges = grid()
    deformed = squeezed(rest)
    before = 1.0 / ratios(rest, deformed, edges).min()
    after_points = SkinSlide(rest, edges, tris, 60).apply(deformed)
    after = 1.0 / ratios(rest, after_points, edges).min()
    assert before > 9.0
    assert after < 2.5, after
    # the surface is flat, so sliding within its tangent planes keeps every vertex in z = 0
    np.testing.assert_allclose(after_points[:, 2], 0.0, atol=1e-12)


def test_sliding_vertices_stay_on_the_curved_deformed_surface():
    """The crease's vertices slide across a surface curved in the direction they slide
    (z = 0.3 sin(4 x)): each stays on it to about the mesh's own chord error (edge^2 / 8 radius =
    0.006 here), where its first tangent plane is 0.026 off."""
    rest, tris, edges = grid()
    deformed = squeezed(rest)
    surface = lambda p: 0.3 * np.sin(4.0 * p[:, 0])  # noqa: E731
    bent = deformed.copy()
    bent[:, 2] = surface(bent)
    moved = SkinSlide(rest, edges, tris, 40).apply(bent)
    slide = np.linalg.norm(moved - bent, axis=1)
    assert slide.max() > 0.05
    assert np.abs(moved[:, 2] - surface(moved)).max() < 0.01
    normals = vertex_normals(bent, tris)
    first_plane = np.abs(np.einsum("ij,ij->i", moved - bent, normals))
    assert first_plane.max() > 0.02  # it did leave its first tangent plane, following the surface


def test_result_does_not_depend_on_the_thread_count():
    rest, tris, edges = grid()
    deformed = squeezed(rest)
    slide = SkinSlide(rest, edges, tris, 25)
    threads = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        one = slide.apply(deformed)
    finally:
        numba.set_num_threads(threads)
    assert np.array_equal(one, slide.apply(deformed))


def test_overwrite_writes_the_same_values_into_the_given_points():
    rest, tris, edges = grid()
    slide = SkinSlide(rest, edges, tris, 40)
    deformed = squeezed(rest)
    expected = slide.apply(deformed)
    given = deformed.copy()
    got = slide.apply(given, overwrite=True)
    assert got is given and np.array_equal(got, expected) and not np.array_equal(expected, deformed)
    assert not np.array_equal(deformed, expected)  # (the default leaves its input alone)


def test_edges_inside_the_band_exert_no_force():
    rest, tris, edges = grid()
    stretched = rest * [0.95 * BAND, 1.0, 1.0]  # every edge at most BAND long: nothing to do
    assert np.array_equal(SkinSlide(rest, edges, tris, 30).apply(stretched), stretched)


def reference_slide(rest, points, edges, triangles, iterations, step, band, momentum, tail=0, tail_momentum=0.0):
    """Every vertex, every iteration, in numpy (the anchor walk in Python): what the kernel's
    moving-region loop must equal."""
    normals = vertex_normals(points, triangles)
    rest_length = np.linalg.norm(rest[edges[:, 1]] - rest[edges[:, 0]], axis=1)
    degree = np.bincount(edges.ravel(), minlength=len(rest)).astype(float)
    neighbours = [[] for _ in range(len(rest))]
    for a, b in edges:
        neighbours[a].append(b)
        neighbours[b].append(a)
    anchor = np.arange(len(rest))
    x = points.copy()
    previous = points.copy()
    for iteration in range(iterations):
        m = momentum if iteration < iterations - tail else tail_momentum
        d = x[edges[:, 1]] - x[edges[:, 0]]
        length = np.linalg.norm(d, axis=1)
        excess = np.where(length > rest_length * band, length - rest_length * band,
                          np.where(length < rest_length / band, length - rest_length / band, 0.0))
        f = (excess / np.maximum(length, 1e-300))[:, None] * d
        force = np.zeros_like(x)
        np.add.at(force, edges[:, 0], f)
        np.add.at(force, edges[:, 1], -f)
        q = x + step * force / np.maximum(degree, 1)[:, None] + m * (x - previous)
        for i in range(len(q)):
            a = anchor[i]
            while True:
                facing = [k for k in neighbours[a] if normals[k] @ normals[i] >= ANCHOR_FACING]
                best = min([a] + facing, key=lambda k: (np.sum((points[k] - q[i]) ** 2), k != a))
                if best == a:
                    break
                a = best
            anchor[i] = a
        n = normals[anchor]
        previous, x = x, q - np.sum((q - points[anchor]) * n, axis=1, keepdims=True) * n
    return x


def test_moving_region_iterations_equal_iterating_every_vertex():
    from usdarm.kernels.skin_slide import MOMENTUM, STEP, TAIL, TAIL_MOMENTUM

    rest, tris, edges = grid()
    deformed = squeezed(rest)
    deformed[:, 2] = 0.2 * np.cos(deformed[:, 1])
    ours = SkinSlide(rest, edges, tris, 20).apply(deformed)
    np.testing.assert_allclose(ours, reference_slide(rest, deformed, edges, tris, 20, STEP, BAND, MOMENTUM,
                                                   TAIL, TAIL_MOMENTUM), atol=1e-12)


def test_edge_csr_equals_the_lexsorted_directed_pairs_in_any_edge_order():
    """The counting-sort CSR is the lexsort of both directions of every edge, whatever the
    order and orientation of the edges given (unique_edges gives them sorted)."""
    from usdarm.kernels.skin_slide import _edge_csr

    rest, tris, edges = grid(9)
    rest = rest + np.random.default_rng(4).normal(scale=0.01, size=rest.shape)
    both = np.concatenate([edges, edges[:, ::-1]])
    both = both[np.lexsort((both[:, 1], both[:, 0]))]
    shuffled = edges[np.random.default_rng(5).permutation(len(edges))]
    shuffled[::2] = shuffled[::2, ::-1]
    for given in (edges, np.ascontiguousarray(shuffled)):
        indptr, neighbours, rest_length = _edge_csr(given, rest, len(rest))
        assert np.array_equal(neighbours, both[:, 1])
        assert np.array_equal(indptr, np.searchsorted(both[:, 0], np.arange(len(rest) + 1)))
        assert np.array_equal(rest_length, np.linalg.norm(rest[both[:, 1]] - rest[both[:, 0]], axis=1))


def test_vertex_triangles_counting_sort_equals_a_stable_argsort():
    from usdarm.kernels.meshes import vertex_triangles

    _, tris, _ = grid(7)
    tris = np.concatenate([tris, [[3, 3, 5]]])  # a repeated corner lists its triangle twice
    corners = tris.reshape(-1)
    want_ptr = np.concatenate([[0], np.cumsum(np.bincount(corners, minlength=60))])
    want_around = (np.argsort(corners, kind="stable") // 3).astype(np.int32)
    ptr, around = vertex_triangles(tris, 60)
    assert ptr.dtype == np.int32 and np.array_equal(ptr, want_ptr)  # (narrow: a bake holds it)
    assert around.dtype == np.int32 and np.array_equal(around, want_around)
    with pytest.raises(ValueError, match="triangles must index"):
        vertex_triangles(tris, 10)


def test_out_of_range_indices_are_refused():
    rest, tris, edges = grid(5)
    with pytest.raises(ValueError):
        SkinSlide(rest, np.concatenate([edges, [[0, len(rest)]]]), tris, 10)
    with pytest.raises(ValueError):
        SkinSlide(rest, edges, np.concatenate([tris, [[-1, 0, 1]]]), 10)


def test_the_squared_band_test_never_contradicts_the_exact_one():
    """_surely_in_band (no square root) accepts only edges the exact test keeps in band, here
    for lengths within a few roundings of both bounds and of the rest length."""
    from usdarm.kernels.skin_slide import _surely_in_band
    from usdarm.kernels.tolerances import SLIDE_SQUARED_MARGIN

    lo_sq = (1.0 / BAND) ** 2 * (1.0 + SLIDE_SQUARED_MARGIN)
    hi_sq = BAND * BAND * (1.0 - SLIDE_SQUARED_MARGIN)
    rng = np.random.default_rng(6)
    for rest in np.concatenate([rng.uniform(1e-6, 1e3, 200), [0.0, 1e-200, 1.0]]):
        for bound in (rest * BAND, rest / BAND, rest):
            for length in bound * (1.0 + np.arange(-40, 41) * 2.0 ** -52) + np.array([0.0]):
                squared = length * length
                exact = not (np.sqrt(squared) > rest * BAND or np.sqrt(squared) < rest / BAND)
                if _surely_in_band(squared, rest, lo_sq, hi_sq):
                    assert exact, (rest, length)


def test_compact_arrays_growing_mid_iteration_change_nothing():
    """The moving region's state lives in compact arrays grown as it spreads: growing them from
    as small as they can start (at every chance) gives the same result, bit for bit, as
    room for every vertex from the start."""
    from usdarm.kernels.skin_slide import MOMENTUM, STEP, TAIL, TAIL_MOMENTUM, _slide_iterations

    rest, tris, edges = grid(41, size=4.0)
    deformed = squeezed(rest * 0.5) * 2.0
    deformed[:, 2] = 0.2 * np.cos(deformed[:, 1])
    slide = SkinSlide(rest, edges, tris, 30)
    args = (deformed, slide.triangles, slide.corner_indptr, slide.corner_triangles, slide.indptr, slide.neighbours,
            slide.rest_length, 30, STEP, BAND, MOMENTUM, TAIL, TAIL_MOMENTUM, slide.fold_cos, slide.fold_release)
    roomy = _slide_iterations(*args, len(rest))
    grown = _slide_iterations(*args, 1)
    assert np.array_equal(grown, roomy)
    assert np.array_equal(slide.apply(deformed), roomy)
    assert np.abs(roomy - deformed).max() > 0.01  # it did slide


def _flexed_arm_tube(degrees):
    """The limb hold's arm tube skinned (LBS) at an elbow flexion of ``degrees``: (rest points,
    triangles, edges, flexed points)."""
    from usdarm.kernels.skinning import prepare_lbs, skin_prepared_lbs

    from .test_limb_hold import arm_tube, elbow_transforms

    rest, tris, indices, weights = arm_tube()
    edges = unique_edges(np.full(len(tris), 3), tris.reshape(-1))
    return rest, tris, edges, skin_prepared_lbs(prepare_lbs(rest, indices, weights, None), elbow_transforms(degrees))


def test_a_fold_limit_keeps_the_crease_from_folding_through_itself():
    """At 90 degrees the LBS tube crosses itself nowhere; sliding spreads the crease's squash by
    folding faces through one another, and the fold limit keeps them from it while still
    spreading most of the squash."""
    from usdarm.kernels.self_intersect import crossing_faces

    rest, tris, edges, flexed = _flexed_arm_tube(90.0)
    assert crossing_faces(flexed, tris).sum() == 0
    lbs_squash = 1.0 / ratios(rest, flexed, edges).min()
    free = SkinSlide(rest, edges, tris, 60).apply(flexed)
    limited = SkinSlide(rest, edges, tris, 60, fold_limit=45.0).apply(flexed)
    assert crossing_faces(free, tris).sum() > 20
    assert crossing_faces(limited, tris).sum() == 0
    squash = 1.0 / ratios(rest, limited, edges).min()
    assert squash < 0.5 * lbs_squash, (squash, lbs_squash)
    assert ratios(rest, limited, edges).max() < BAND * 1.05


def test_a_fold_limit_changes_nothing_at_rest_or_under_rigid_motion():
    rest, tris, edges = grid()
    slide = SkinSlide(rest, edges, tris, 30, fold_limit=45.0)
    assert np.array_equal(slide.apply(rest), rest)
    q, _ = np.linalg.qr(np.random.default_rng(5).normal(size=(3, 3)))
    moved = rest @ q + [1.0, -2.0, 0.5]
    assert np.array_equal(slide.apply(moved), moved)


def test_a_fold_limit_keeps_a_flat_crease_from_flipping_faces():
    """A flat crease slid freely flips faces within its plane (a 180-degree turn); with the limit
    none flips, and the squash is spread as far."""
    rest, tris, edges = grid()
    deformed = squeezed(rest)

    def flipped(points):
        a, b, c = points[tris[:, 0]], points[tris[:, 1]], points[tris[:, 2]]
        return int((np.cross(b - a, c - a)[:, 2] < 0.0).sum())

    free = SkinSlide(rest, edges, tris, 30).apply(deformed)
    limited = SkinSlide(rest, edges, tris, 30, fold_limit=45.0).apply(deformed)
    assert flipped(deformed) == 0 and flipped(free) > 0
    assert flipped(limited) == 0
    assert 1.0 / ratios(rest, limited, edges).min() < 1.0 / ratios(rest, free, edges).min() + 0.01


def test_a_per_vertex_fold_limit_holds_where_it_is_set_and_nowhere_else():
    """fold_limit may be (n,): the flat crease limited on its half y < 0.9 only flips no face
    whose corners all lie there, and flips faces in the other half as free sliding does; one
    limit for every vertex given as an array is the scalar's, and 180 everywhere is no limit,
    bit for bit."""
    rest, tris, edges = grid()
    deformed = squeezed(rest)
    limit = np.where(rest[:, 1] < 0.9, 45.0, 180.0)
    half = SkinSlide(rest, edges, tris, 30, fold_limit=limit).apply(deformed)
    a, b, c = half[tris[:, 0]], half[tris[:, 1]], half[tris[:, 2]]
    flipped = np.cross(b - a, c - a)[:, 2] < 0.0
    limited_face = (limit[tris] < 180.0).all(axis=1)
    free_face = (limit[tris] == 180.0).all(axis=1)
    assert not flipped[limited_face].any()
    assert flipped[free_face].sum() > 0
    scalar = SkinSlide(rest, edges, tris, 30, fold_limit=45.0).apply(deformed)
    assert np.array_equal(SkinSlide(rest, edges, tris, 30, fold_limit=np.full(len(rest), 45.0)).apply(deformed), scalar)
    free = SkinSlide(rest, edges, tris, 30).apply(deformed)
    assert np.array_equal(SkinSlide(rest, edges, tris, 30, fold_limit=np.full(len(rest), 180.0)).apply(deformed), free)
    assert np.array_equal(SkinSlide(rest, edges, tris, 30, fold_limit=limit).apply(rest), rest)


def test_a_released_fold_limit_lets_no_edge_stay_further_off_than_the_release():
    """fold_release: the limit yields at a vertex while one of its edges is more than that ratio
    off its rest length. The tube flexed 120 degrees keeps a 2.2x squash under a 45-degree limit
    (free sliding 1.3x, LBS 17x); released at 1.5 no edge stays squashed past about 1.5x, and
    released past every edge's ratio (or 0: never) the limit is the plain one, bit for bit. Rest
    and rigid motion are still returned unchanged."""
    rest, tris, edges, flexed = _flexed_arm_tube(120.0)
    limited = SkinSlide(rest, edges, tris, 60, fold_limit=45.0).apply(flexed)
    assert 1.0 / ratios(rest, limited, edges).min() > 2.0
    released = SkinSlide(rest, edges, tris, 60, fold_limit=45.0, fold_release=1.5).apply(flexed)
    r = ratios(rest, released, edges)
    assert 1.0 / r.min() < 1.55 and r.max() < 1.55
    for never in (0.0, None, 1e9):
        assert np.array_equal(SkinSlide(rest, edges, tris, 60, fold_limit=45.0, fold_release=never).apply(flexed),
                              limited)
    slide = SkinSlide(rest, edges, tris, 60, fold_limit=45.0, fold_release=1.5)
    assert np.array_equal(slide.apply(rest), rest)
    q, _ = np.linalg.qr(np.random.default_rng(7).normal(size=(3, 3)))
    moved = rest @ q + [0.5, 1.0, -2.0]
    assert np.array_equal(slide.apply(moved), moved)
    with pytest.raises(ValueError, match="fold_release"):
        SkinSlide(rest, edges, tris, 60, fold_limit=45.0, fold_release=1.2)
