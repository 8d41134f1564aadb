"""Smooth sheets: TriangleMeshShape with vertex radii, the union of curved shells
(primitives.pack_shells, shells_at)."""

import numpy as np
import pytest

from usdarm.kernels import muscles as km
from usdarm.kernels import polygonize as kp
from usdarm.kernels.lattice_volume import LatticeVolume, lattice_spacing
from usdarm.kernels.meshes import closed_mesh_volume
from usdarm.kernels.parameterize import parameterize, project_to_level, reconstruct
from usdarm.kernels.fields import field_function
from usdarm.kernels.primitives import field_of_packed, pack_shells, shell_heights

SQUARE = np.array([[0.0, 0.0, 0.0], [4.0, 0.0, 0.0], [0.0, 4.0, 0.0], [4.0, 4.0, 0.0]])
SQUARE_TRIANGLES = np.array([[0, 1, 2], [1, 3, 2]])


def _cylinder_sheet(rows=4, cols=9, radius=5.0, arc=np.pi, length=8.0):
    """A sheet on half a cylinder of ``radius`` about the z axis: control vertices on the arc,
    normals outward."""
    phi = np.linspace(0.0, arc, cols)
    z = np.linspace(0.0, length, rows)
    points = np.array([[radius * np.cos(p), radius * np.sin(p), h] for h in z for p in phi])
    tris = []
    for i in range(rows - 1):
        for j in range(cols - 1):
            a, b, c, d = i * cols + j, i * cols + j + 1, (i + 1) * cols + j, (i + 1) * cols + j + 1
            tris += [(a, b, d), (a, d, c)]
    return points, np.array(tris)


def _iso_height(shape, base, direction, top):
    """Distance along ``direction`` (unit) from ``base`` to f = T (bisection; f decreases outward)."""
    lo, hi = np.zeros(len(base)), np.full(len(base), top)
    for _ in range(50):
        mid = 0.5 * (lo + hi)
        inside = shape.field(base + mid[:, None] * direction) > shape.threshold
        lo, hi = np.where(inside, mid, lo), np.where(inside, hi, mid)
    return 0.5 * (lo + hi)


def test_gradient_is_the_field_derivative():
    points, tris = _cylinder_sheet()
    rng = np.random.default_rng(1)
    radii = rng.uniform(0.4, 0.9, len(points))
    shape = km.TriangleMeshShape(points, tris, vertex_radii=radii)
    x = points[rng.integers(0, len(points), 400)] + rng.normal(0.0, 0.6, (400, 3))
    f, g = shape.field_and_gradient(x)
    assert (f > 0).sum() > 200
    e = 1e-6
    numeric = np.stack(
        [(shape.field(x + e * np.eye(3)[k]) - shape.field(x - e * np.eye(3)[k])) / (2 * e) for k in range(3)], axis=1
    )
    np.testing.assert_allclose(g, numeric, atol=1e-6 * np.abs(g).max())


def test_flat_sheet_is_its_offset_without_a_ridge_where_triangles_meet():
    """Over a flat sheet the iso-surface lies at the radius, inside a triangle and over the
    edge two triangles share alike; the paper's sum of the same triangles rises 30 % there."""
    smooth = km.TriangleMeshShape(SQUARE, SQUARE_TRIANGLES, vertex_radii=np.ones(4))
    summed = km.TriangleMeshShape(SQUARE, SQUARE_TRIANGLES, radii=np.ones(2))
    up = np.tile([0.0, 0.0, 1.0], (2, 1))
    heights = _iso_height(smooth, np.array([[1.0, 1.0, 0.0], [2.0, 2.0, 0.0]]), up, 3.0)
    edge_summed = _iso_height(summed, np.array([[2.0, 2.0, 0.0]]), up[:1], 3.0)
    np.testing.assert_allclose(heights, 1.0, atol=1e-9)
    assert edge_summed[0] > 1.3


def test_radius_tapers_between_vertices():
    radii = np.array([0.5, 1.0, 0.5, 1.0])  # thin along x = 0, thick along x = 4
    shape = km.TriangleMeshShape(SQUARE, SQUARE_TRIANGLES, vertex_radii=radii)
    base = np.array([[0.4, 1.0, 0.0], [2.0, 1.0, 0.0], [3.6, 3.0, 0.0]])
    heights = _iso_height(shape, base, np.tile([0.0, 0.0, 1.0], (3, 1)), 3.0)
    np.testing.assert_allclose(heights, 0.5 + 0.5 * base[:, 0] / 4.0, atol=1e-9)


def test_patch_follows_the_arc_of_a_curved_control_mesh():
    """On a sheet whose control vertices lie on a cylinder the outer surface is round: over the
    middle of the sheet its distance from the axis varies by less than 0.4 of the facets.
    sagitta (the blend's rise over the edges), where shells on the flat facets (no patch
    heights) dip by about the sagitta between the edges."""
    radius, cols = 5.0, 9
    points, tris = _cylinder_sheet(radius=radius, cols=cols)
    shape = km.TriangleMeshShape(points, tris, vertex_radii=np.full(len(points), 0.5))
    flat = km.TriangleMeshShape(points, tris, vertex_radii=np.full(len(points), 0.5))
    kind, *arrays = pack_shells(points, tris, flat.vertex_radii / flat.level, np.zeros((len(tris), 3)))
    flat.field = lambda x: field_of_packed((kind, *arrays), x, field_function(flat.field_function), gradient=False)
    sagitta = radius * (1.0 - np.cos(0.5 * np.pi / (cols - 1)))
    phi = np.linspace(np.pi / 4, 3 * np.pi / 4, 200)
    directions = np.stack([np.cos(phi), np.sin(phi), np.zeros_like(phi)], axis=1)
    base = np.c_[np.zeros((len(phi), 2)), np.full(len(phi), 4.0)] + (radius - 1.0) * directions
    outer = _iso_height(shape, base, directions, 3.0) + radius - 1.0
    outer_flat = _iso_height(flat, base, directions, 3.0) + radius - 1.0
    assert outer.max() - outer.min() < 0.2 * sagitta
    assert outer_flat.max() - outer_flat.min() > 0.8 * sagitta
    assert outer.mean() == pytest.approx(radius + 0.5, abs=0.2 * sagitta)


def test_field_is_continuous_across_shell_supports():
    points, tris = _cylinder_sheet()
    shape = km.TriangleMeshShape(points, tris, vertex_radii=np.linspace(0.3, 0.8, len(points)))
    line = np.linspace([-6.0, 2.0, 3.1], [6.0, 2.5, 3.3], 20001)
    f = shape.field(line)
    step = np.linalg.norm(line[1] - line[0])
    assert f.max() > 0.5
    assert np.abs(np.diff(f)).max() < 50.0 * step


def test_lattice_volume_ratios_match_the_polygonized_ones():
    points, tris = _cylinder_sheet()
    shape = km.TriangleMeshShape(points, tris, vertex_radii=np.linspace(0.4, 0.8, len(points)))
    lattice = LatticeVolume(shape, lattice_spacing(shape), 1.15)
    rest = kp.true_volume(shape)
    assert lattice.volume(1.0) == pytest.approx(rest, rel=0.01)
    for s in (0.94, 1.06):
        assert lattice.volume(s) / lattice.volume(1.0) == pytest.approx(kp.true_volume(shape.scaled(s)) / rest, rel=3e-3)


def test_bounds_hold_the_solid_and_the_support():
    points, tris = _cylinder_sheet()
    shape = km.TriangleMeshShape(points, tris, vertex_radii=np.full(len(points), 0.6))
    verts, _ = kp.polygonize(shape, 60)
    box = shape.bounds(shape.threshold)
    assert np.all(verts >= box[0] - 1e-9) and np.all(verts <= box[1] + 1e-9)
    rng = np.random.default_rng(2)
    support = shape.bounds()
    x = rng.uniform(support[0] - 1.0, support[1] + 1.0, (20000, 3))
    outside = np.any((x < support[0]) | (x > support[1]), axis=1)
    assert np.all(shape.field(x[outside]) == 0.0)


def test_deformation_keeps_the_rest_and_rigid_motion_exactly():
    points, tris = _cylinder_sheet()
    rest = km.TriangleMeshShape(points, tris, vertex_radii=np.linspace(0.4, 0.8, len(points)))
    assert np.array_equal(km.deform_mesh(rest, rest.points).vertex_radii, rest.vertex_radii)
    angle = 0.7
    rotation = np.array([[np.cos(angle), np.sin(angle), 0.0], [-np.sin(angle), np.cos(angle), 0.0], [0.0, 0.0, 1.0]])
    moved = km.deform_mesh(rest, points @ rotation + [1.0, -2.0, 3.0])
    np.testing.assert_allclose(moved.vertex_radii, rest.vertex_radii, rtol=1e-12)
    x = points + np.random.default_rng(3).normal(0.0, 0.4, points.shape)
    np.testing.assert_allclose(moved.field(x @ rotation + [1.0, -2.0, 3.0]), rest.field(x), atol=1e-12)


def test_stretch_thins_the_vertex_radii_by_area():
    points, tris = _cylinder_sheet()
    rest = km.TriangleMeshShape(points, tris, vertex_radii=np.full(len(points), 0.5))
    stretched = km.deform_mesh(rest, points * [1.0, 1.0, 1.5])
    np.testing.assert_allclose(stretched.vertex_radii, 0.5 / 1.5, rtol=1e-12)
    # the paper's volume 2 A r is kept (the rims, ~ r^2, thin: hold_volume's job)
    def paper(shape):
        c = shape.points[shape.triangles]
        areas = 0.5 * np.linalg.norm(np.cross(c[:, 1] - c[:, 0], c[:, 2] - c[:, 0]), axis=1)
        return 2.0 * (areas * shape.vertex_radii[shape.triangles].mean(axis=1)).sum()

    assert paper(stretched) == pytest.approx(paper(rest), rel=1e-12)


def test_scaled_and_sizes_of_act_on_vertex_radii():
    points, tris = _cylinder_sheet()
    rest = km.TriangleMeshShape(points, tris, vertex_radii=np.linspace(0.4, 0.8, len(points)))
    thick = rest.scaled(1.1)
    np.testing.assert_allclose(thick.vertex_radii, rest.vertex_radii * 1.1)
    np.testing.assert_allclose(thick.radii, rest.vertex_radii[tris].max(axis=1) * 1.1)
    back = km.with_sizes_of(thick, rest)
    assert np.array_equal(back.vertex_radii, rest.vertex_radii)


def test_points_on_the_sheet_rebuild_and_project_onto_a_deformed_one():
    points, tris = _cylinder_sheet()
    rest = km.TriangleMeshShape(points, tris, vertex_radii=np.full(len(points), 0.6))
    verts, faces = kp.polygonize(rest, 50)
    element, coords = parameterize(rest, verts)
    np.testing.assert_allclose(reconstruct(rest, rest, element, coords), verts, atol=1e-9)
    bent = km.deform_mesh(rest, points * [1.0, 1.2, 0.9])
    moved = project_to_level(bent, reconstruct(rest, bent, element, coords), bent.threshold)
    assert np.abs(bent.field(moved) - bent.threshold).max() < 1e-6
    assert closed_mesh_volume(moved, faces) > 0.0


def test_heights_vanish_on_a_flat_mesh_and_bulge_outward_on_a_convex_one():
    assert np.abs(shell_heights(SQUARE, SQUARE_TRIANGLES)).max() < 1e-12
    points, tris = _cylinder_sheet()
    heights = shell_heights(points, tris)
    # edges along the arc bulge outward (+normal); edges along the cylinder's axis are straight
    assert heights.max() > 0.0 and heights.min() > -1e-12


def test_vertex_radii_are_checked():
    with pytest.raises(ValueError, match="vertex radii"):
        km.TriangleMeshShape(SQUARE, SQUARE_TRIANGLES, vertex_radii=np.ones(3))
    with pytest.raises(ValueError, match="vertex radii"):
        km.TriangleMeshShape(SQUARE, SQUARE_TRIANGLES, vertex_radii=[1.0, 1.0, 0.0, 1.0])
    with pytest.raises(ValueError, match="radii or vertex_radii"):
        km.TriangleMeshShape(SQUARE, SQUARE_TRIANGLES)
