"""True volumes: polygonization, mesh volume, preview meshes and holding the volume.

Run as a script for the drift table at the design's resolution (120):
    python tests/test_kernels_volume.py
"""

import numpy as np
import pytest
import trimesh

from usdarm.kernels.parameterize import project_to_level, reconstruct

from usdarm.kernels.fields import FIELD_FUNCTIONS
from usdarm.kernels.meshes import is_closed_manifold
from usdarm.kernels.muscles import (
    ChainShape,
    EllipsoidShape,
    TriangleMeshShape,
    deform_muscle,
)
from usdarm.kernels.volume import (
    HOLD_METHODS,
    hold_volume,
    make_preview,
    mesh_volume,
    move_preview,
    moved_shape,
    polygonize,
    preview_volume,
    true_volume,
)

#: resolutions used by the tests (modest, for speed; the script uses 120)
MEASURE_RESOLUTION = 64
PREVIEW_RESOLUTION = 32


def translation(d):
    m = np.eye(4)
    m[3, :3] = d
    return m


def rotation(seed):
    q, _ = np.linalg.qr(np.random.default_rng(seed).normal(size=(3, 3)))
    return q if np.linalg.det(q) > 0 else -q


def design_muscles():
    """The design's test muscles (DESIGN.md §3), each with origin and insertion:
    an ellipsoid spanning its attachments, a 3-segment chain, a 2x2-quad sheet stretched in
    width (along origin -> insertion)."""
    ellipsoid = EllipsoidShape([1.5, 0, 0], np.eye(3), [1.5, 0.6, 0.45])
    chain = ChainShape(np.c_[np.linspace(0, 3, 4), np.zeros(4), np.zeros(4)], [0.5] * 3)
    g = np.linspace(0.0, 2.0, 3)
    x, y = np.meshgrid(g, g, indexing="ij")
    points = np.c_[x.ravel(), y.ravel(), np.zeros(9)]
    idx = np.arange(9).reshape(3, 3)
    triangles = []
    for i in range(2):
        for j in range(2):
            triangles += [[idx[i, j], idx[i + 1, j], idx[i + 1, j + 1]],
                          [idx[i, j], idx[i + 1, j + 1], idx[i, j + 1]]]
    sheet = TriangleMeshShape(points, triangles, [0.2] * 8)
    return {
        "ellipsoid": (ellipsoid, np.array([0.0, 0, 0]), np.array([3.0, 0, 0])),
        "chain": (chain, np.array([0.0, 0, 0]), np.array([3.0, 0, 0])),
        "sheet": (sheet, np.array([0.0, 1, 0]), np.array([2.0, 1, 0])),
    }


def stretched(kind, factor):
    """(rest, deformed by the paper's rule) with the insertion moved to `factor` x the length."""
    rest, origin, insertion = design_muscles()[kind]
    move = (factor - 1.0) * (insertion - origin)
    return rest, deform_muscle(rest, origin, insertion, np.eye(4), translation(move))


# ------------------------------------------------------------------------------- polygonize


def _assert_closed_manifold(verts, faces):
    """Every edge in two faces of opposite winding, one fan per vertex, facing outward."""
    check = is_closed_manifold(np.full(len(faces), 3), faces.reshape(-1))
    assert check.ok, check.reason
    assert trimesh.Trimesh(verts, faces, process=False).is_watertight
    assert mesh_volume(verts, faces) > 0.0


@pytest.mark.parametrize("name", sorted(FIELD_FUNCTIONS))
def test_ellipsoid_iso_surface_volume_is_analytic(name):
    """Error of polygonize + mesh_volume on the analytic ellipsoid (chord error, an
    underestimate): about -0.28 % at resolution 48, -0.16 % at 64, -0.04 % at 120."""
    shape = EllipsoidShape([0.3, -0.2, 0.1], rotation(1), [2.0, 1.0, 0.7], field_function=name)
    exact = 4.0 / 3.0 * np.pi * 2.0 * 1.0 * 0.7
    verts, faces = polygonize(shape, 48)
    _assert_closed_manifold(verts, faces)
    error = mesh_volume(verts, faces) / exact - 1.0
    assert -0.005 < error < 0.0
    np.testing.assert_allclose(shape.field(verts), shape.threshold, atol=1e-9)  # snapped


def test_true_volume_on_the_ellipsoid_at_the_design_resolution():
    shape = EllipsoidShape([0, 0, 0], np.eye(3), [2.0, 1.0, 0.7])
    error = true_volume(shape) / (4.0 / 3.0 * np.pi * 1.4) - 1.0
    assert -0.001 < error < 0.0


@pytest.mark.parametrize("name", sorted(FIELD_FUNCTIONS))
def test_polygonize_with_grid_points_on_the_surface(name):
    """Grid points exactly on f = T make marching cubes emit duplicate vertices and
    zero-area faces; the welded mesh is still closed and manifold."""
    for axes in ([1.0, 1.0, 1.0], [1.0, 0.75, 0.5]):
        shape = EllipsoidShape([0, 0, 0], np.eye(3), axes, field_function=name)
        assert shape.field(np.array([[1.0, 0.0, 0.0]]))[0] == pytest.approx(0.5, abs=1e-15)
        verts, faces = polygonize(shape, spacing=0.125)
        _assert_closed_manifold(verts, faces)


def test_polygonize_lattice_makes_volume_continuous():
    """On a fixed spacing the grid is the world lattice, so a tiny change of the shape gives a
    tiny change of the volume (hold_volume's root finding needs this)."""
    rest, now = stretched("chain", 0.8)
    h = 0.05
    volumes = [mesh_volume(*polygonize(now.scaled(s), spacing=h)) for s in (1.0, 1.0 + 1e-7)]
    assert 0.0 < volumes[1] - volumes[0] < 1e-5 * volumes[0]


@pytest.mark.parametrize("kind", ["chain", "sheet"])
def test_polygonize_blended_shapes_is_closed(kind):
    rest, _ = stretched(kind, 0.7)
    verts, faces = polygonize(rest, 40)
    _assert_closed_manifold(verts, faces)
    np.testing.assert_allclose(rest.field(verts), rest.threshold, atol=1e-9)


def test_mesh_volume():
    cube = trimesh.creation.box()
    assert mesh_volume(cube.vertices, cube.faces) == pytest.approx(1.0, abs=1e-14)
    far = cube.vertices + 1e6
    assert mesh_volume(far, cube.faces) == pytest.approx(1.0, abs=1e-8)
    assert mesh_volume(cube.vertices, cube.faces[:, ::-1]) == pytest.approx(-1.0, abs=1e-14)
    assert mesh_volume(np.zeros((0, 3)), np.zeros((0, 3), int)) == 0.0


# ------------------------------------------------------------------------------- previews


@pytest.mark.parametrize("kind", ["ellipsoid", "chain", "sheet"])
def test_preview_at_rest_is_the_rest_mesh(kind):
    rest, _ = stretched(kind, 1.0)
    preview = make_preview(rest, PREVIEW_RESOLUTION)
    points, volume = preview_volume(preview, rest, rest)
    np.testing.assert_allclose(points, preview.rest_points, atol=1e-12)
    assert volume == pytest.approx(preview.rest_volume, rel=1e-12)


@pytest.mark.parametrize("kind", ["ellipsoid", "chain", "sheet"])
def test_moved_preview_lies_on_the_deformed_surface(kind):
    rest, now = stretched(kind, 0.7)
    preview = make_preview(rest, PREVIEW_RESOLUTION)
    points = move_preview(preview, rest, now)
    np.testing.assert_allclose(now.field(points), now.threshold, atol=1e-9)
    _assert_closed_manifold(points, preview.faces)


def test_ellipsoid_paper_rule_is_exact():
    """The paper's rule maps the ellipsoid affinely with det 1: the preview keeps its volume to
    rounding and the true volume within the measurement error."""
    for factor in (0.7, 1.3):
        rest, now = stretched("ellipsoid", factor)
        preview = make_preview(rest, PREVIEW_RESOLUTION)
        _, volume = preview_volume(preview, rest, now)
        assert volume == pytest.approx(preview.rest_volume, rel=1e-9)
        drift = true_volume(now, MEASURE_RESOLUTION) / true_volume(rest, MEASURE_RESOLUTION) - 1
        assert abs(drift) < 0.005  # the measurement's own error at this resolution


# ------------------------------------------------------------------------------- holding volume

FACTORS = (0.7, 0.85, 1.15, 1.3)


@pytest.mark.parametrize("method", HOLD_METHODS)
@pytest.mark.parametrize("kind", ["ellipsoid", "chain", "sheet"])
def test_hold_volume_under_stretch(kind, method):
    """Correction on: the TRUE volume (re-polygonized finer) stays within 1 % from 0.7x to 1.3x.
    The paper's rule alone drifts; for the blended kinds by more than 5 % at the extremes, so
    the test would catch a correction that does nothing."""
    rest, _ = stretched(kind, 1.0)
    preview = make_preview(rest, PREVIEW_RESOLUTION)
    rest_true = true_volume(rest, MEASURE_RESOLUTION)
    rows = []
    for factor in FACTORS:
        _, now = stretched(kind, factor)
        held = hold_volume(preview, rest, now, method=method)
        assert held.method == method
        assert held.converged
        if kind == "ellipsoid":
            assert held.scale == pytest.approx(1.0, abs=1e-12)  # analytic: the paper's rule
        else:
            assert abs(held.volume / preview.rest_volume - 1.0) <= 1e-3
        np.testing.assert_allclose(held.points, move_preview(preview, rest, held.shape))
        paper = true_volume(now, MEASURE_RESOLUTION) / rest_true - 1.0
        corrected = true_volume(held.shape, MEASURE_RESOLUTION) / rest_true - 1.0
        rows.append((factor, paper, corrected, held.scale, held.evaluations))
        assert abs(corrected) < 0.01, f"{kind} {factor}x: true volume drift {corrected:+.2%}"
        if kind != "ellipsoid" and factor in (0.7, 1.3):
            assert abs(paper) > 0.05, f"{kind} {factor}x: paper drift only {paper:+.2%}"
    print(f"\n{kind} ({method}): factor, paper-rule drift, corrected drift, scale, evaluations")
    for row in rows:
        factor, paper, corrected, scale, evaluations = row
        print(f"  {factor:.2f}x  {100 * paper:+7.2f}%  {100 * corrected:+6.3f}%  "
              f"s={scale:.4f}  {evaluations}")


def test_hold_volume_scales_the_right_sizes():
    for kind in ("ellipsoid", "chain", "sheet"):
        rest, now = stretched(kind, 0.75)
        held = hold_volume(make_preview(rest, 24), rest, now)
        if kind == "ellipsoid":
            np.testing.assert_allclose(held.shape.axes, now.axes * [1, held.scale, held.scale])
        else:
            np.testing.assert_allclose(held.shape.radii, now.radii * held.scale)
            assert held.scale < 0.97  # compressing a blended muscle inflates it: radii shrink
            assert held.paper_volume > 1.05 * make_preview(rest, 24).rest_volume


def flexed_chain(degrees):
    """(rest, deformed) design chain, its insertion joint turned about z through the chain's
    middle (rigid blend), as an elbow flexes a muscle that crosses it."""
    rest, origin, insertion = design_muscles()["chain"]
    angle = np.radians(degrees)
    turn = np.array([[np.cos(angle), np.sin(angle), 0], [-np.sin(angle), np.cos(angle), 0],
                     [0, 0, 1]])
    pivot = np.array([1.5, 0.0, 0.0])
    m_insertion = np.eye(4)
    m_insertion[:3, :3] = turn
    m_insertion[3, :3] = pivot - pivot @ turn
    return rest, deform_muscle(rest, origin, insertion, np.eye(4), m_insertion)


def test_hold_volume_on_a_flexed_chain():
    """A chain bent 90 degrees by its insertion joint (rigid blend): the default measure still
    holds the true volume within 1 % (the preview measure is off by about 3 % here: its
    constant topology folds inside the bend)."""
    rest, now = flexed_chain(90)
    preview = make_preview(rest, PREVIEW_RESOLUTION)
    held = hold_volume(preview, rest, now)
    rest_true = true_volume(rest, MEASURE_RESOLUTION)
    assert held.converged
    assert abs(true_volume(held.shape, MEASURE_RESOLUTION) / rest_true - 1.0) < 0.01



def test_fold_relax_untangles_a_chain_flexed_130_degrees():
    """Rebuilt from rest parameters, a chain's preview folds inside a 130 degree bend and loses
    1.4 % of its volume although every vertex is on f = T; relaxed over f = T where it folded
    (surface_relax.FoldRelax), it covers the true surface again: within 0.5 %, still on f = T."""
    rest, now = flexed_chain(130)
    preview = make_preview(rest, PREVIEW_RESOLUTION)
    held = hold_volume(preview, rest, now)
    raw = project_to_level(held.shape, reconstruct(rest, held.shape, preview.element, preview.coords),
                           held.shape.threshold)
    truth = true_volume(held.shape, MEASURE_RESOLUTION) / true_volume(rest, MEASURE_RESOLUTION)
    raw_error = abs(mesh_volume(raw, preview.faces) / preview.rest_volume - truth)
    relaxed_error = abs(mesh_volume(held.points, preview.faces) / preview.rest_volume - truth)
    assert raw_error > 0.01  # the fold this guards against is really there
    assert relaxed_error < 0.005
    np.testing.assert_allclose(held.shape.field(held.points), held.shape.threshold, atol=1e-6)
    _assert_closed_manifold(held.points, preview.faces)


@pytest.mark.parametrize("kind", ["ellipsoid", "chain", "sheet"])
def test_fold_relax_leaves_rest_and_rigid_motion_untouched(kind):
    """No face is distorted at rest or under a rigid motion, so no vertex moves (bit for bit)."""
    rest, _ = stretched(kind, 1.0)
    preview = make_preview(rest, PREVIEW_RESOLUTION)
    motion = np.eye(4)
    motion[:3, :3] = rotation(7)
    motion[3, :3] = [0.3, -2.0, 5.0]
    moved = moved_shape(rest, motion)
    points = preview.rest_points @ motion[:3, :3] + motion[3, :3]
    assert not preview.relax.weights(points).any()
    assert np.array_equal(preview.relax.apply(moved, points), points)
    assert np.array_equal(move_preview(preview, rest, rest), project_to_level(
        rest, reconstruct(rest, rest, preview.element, preview.coords), rest.threshold))


if __name__ == "__main__":  # the drift tables at the design's resolution (120)
    import time

    def report(label, rest, now, preview, rest_true):
        paper = true_volume(now) / rest_true - 1.0
        cells = [f"{label:26s} paper rule {100 * paper:+8.3f}%"]
        for method in HOLD_METHODS:
            start = time.perf_counter()
            held = hold_volume(preview, rest, now, method=method)
            seconds = time.perf_counter() - start
            corrected = true_volume(held.shape) / rest_true - 1.0
            cells.append(f"{method}: {100 * corrected:+7.3f}% s={held.scale:.4f} "
                         f"n={held.evaluations} {1e3 * seconds:4.0f} ms")
        print("   ".join(cells))

    for kind, factors in (("ellipsoid", (0.7, 0.8, 1.3)), ("chain", (0.7, 0.85, 1.15, 1.3)),
                          ("sheet", (0.7, 0.75, 1.25, 1.3))):
        rest, _ = stretched(kind, 1.0)
        preview = make_preview(rest)
        rest_true = true_volume(rest)
        print(f"{kind}: {len(preview.rest_points)} preview vertices; true volume drift at 120")
        for factor in factors:
            report(f"  {factor:.2f}x origin->insertion", rest, stretched(kind, factor)[1], preview, rest_true)
    rest, _ = flexed_chain(0)
    preview = make_preview(rest)
    rest_true = true_volume(rest)
    print("chain flexed about its middle (rigidBlend)")
    for degrees in (30, 60, 90, 130):
        report(f"  {degrees:3d} degrees", rest, flexed_chain(degrees)[1], preview, rest_true)
