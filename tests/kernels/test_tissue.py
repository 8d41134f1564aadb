"""kernels/tissue.py: rest thickness, the thickness-wide smoothing and the layer's damping."""

import numpy as np
import pytest

from usdarm.kernels import meshes as kmeshes
from usdarm.kernels import skinning as kskinning
from usdarm.kernels import tissue as ktissue


def _grid(n=21, spacing=1.0):
    """(points (n*n, 3), edges) of a flat square grid in z = 0."""
    i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    points = np.stack([i.ravel() * spacing, j.ravel() * spacing, np.zeros(n * n)], axis=1)
    quads = np.array([[a * n + b, (a + 1) * n + b, (a + 1) * n + b + 1, a * n + b + 1]
                      for a in range(n - 1) for b in range(n - 1)])
    edges = kmeshes.unique_edges(np.full(len(quads), 4), quads.reshape(-1))
    return points, edges


def _push(points, layer, centre, height=1.0, sigma=1.5):
    """The layer's output for a Gaussian push along +z on the bound vertices, over all points."""
    region, bound, weights = layer.smoothing
    raw = np.zeros((len(points), 3))
    raw[:, 2] = height * np.exp(-np.sum((points - centre) ** 2, axis=1) / (2 * sigma**2))
    out = np.zeros_like(raw)
    out[region] = layer.damp(weights @ raw[bound])
    return out[:, 2]


def unit_cube_and_skin():
    """A unit cube (closed, outward triangles) as a muscle surface, and four skin points: 2 and
    0.25 above its top face, inside it, and beside it unbound; (corners, faces, skin, bound)."""
    corners = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], dtype=float)
    faces = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
                      [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]])
    skin = np.array([[0.5, 0.5, 3.0], [0.5, 0.5, 1.25], [0.5, 0.5, 0.5], [4.0, 0.5, 0.5]])
    return corners, faces, skin, np.array([True, True, True, False])


def test_rest_thickness_is_the_distance_to_the_nearest_muscle_surface_for_bound_vertices():
    corners, faces, skin, bound = unit_cube_and_skin()
    t = ktissue.rest_thickness(skin, bound, [(corners, faces)])
    np.testing.assert_allclose(t, [2.0, 0.25, 0.0, 0.0], atol=1e-12)  # inside reads 0, unbound 0
    far = corners + [0.0, 0.0, 10.0]
    np.testing.assert_allclose(ktissue.rest_thickness(skin, bound, [(far, faces), (corners, faces)])[:2], [2.0, 0.25])


def test_zero_thickness_is_the_plain_displacement_smoothing():
    points, edges = _grid()
    bound = np.flatnonzero(np.linalg.norm(points[:, :2] - 10.0, axis=1) < 5.0)
    layer = ktissue.TissueLayer(points, edges, bound, 2.5, np.zeros(len(points)), 1.0)
    region, rows, weights = kskinning.displacement_smoothing(points, edges, bound, 2.5)
    np.testing.assert_array_equal(layer.smoothing[0], region)
    np.testing.assert_allclose(layer.smoothing[2].toarray(), weights.toarray(), rtol=1e-14, atol=0)
    move = np.random.default_rng(3).normal(size=(len(region), 3))
    np.testing.assert_array_equal(layer.damp(move), move)


def test_a_thicker_layer_gives_a_smaller_and_broader_bulge():
    points, edges = _grid(31)
    centre = np.array([15.0, 15.0, 0.0])
    bound = np.flatnonzero(np.linalg.norm(points - centre, axis=1) < 6.0)
    peaks, widths = [], []
    for thickness in (0.0, 0.5, 2.0):
        t = np.zeros(len(points))
        t[bound] = thickness
        z = _push(points, ktissue.TissueLayer(points, edges, bound, 2.5, t, 1.0), centre)
        peaks.append(z.max())
        widths.append(int(np.count_nonzero(z > 0.5 * z.max())))
    assert peaks[0] > peaks[1] > peaks[2] > 0.0, peaks
    assert widths[0] < widths[1] < widths[2], widths


def test_the_layer_is_never_squeezed_below_half_its_rest_thickness():
    points, edges = _grid()
    bound = np.arange(len(points))
    t = np.full(len(points), 0.2)
    layer = ktissue.TissueLayer(points, edges, bound, 2.5, t, 0.01)  # stiffness alone passes ~nothing
    move = np.zeros((len(layer.smoothing[0]), 3))
    move[:, 2] = np.linspace(0.0, 3.0, len(move))
    out = layer.damp(move)
    lag = move[:, 2] - out[:, 2]
    assert np.all(lag <= (1.0 - ktissue.MIN_CLEARANCE) * 0.2 + 1e-12)
    assert np.all(out[:, 2] >= layer.scale * move[:, 2] - 1e-12)
    np.testing.assert_array_equal(layer.damp(np.zeros_like(move)), 0.0)  # rest stays rest


@pytest.mark.parametrize("bad", [np.nan, -0.1])
def test_the_layer_refuses_a_bad_thickness(bad):
    points, edges = _grid(5)
    t = np.zeros(len(points))
    t[3] = bad
    with pytest.raises(ValueError):
        ktissue.TissueLayer(points, edges, np.arange(5), 2.5, t, 1.0)
    with pytest.raises(ValueError):
        ktissue.TissueLayer(points, edges, np.arange(5), 2.5, np.zeros(len(points)), 0.0)


def test_the_layer_spreads_no_displacement_past_the_vertices_a_muscle_may_move():
    points, edges = _grid()
    bound = np.flatnonzero(points[:, 0] <= 8.0)
    thickness = np.full(len(points), 3.0)
    free = ktissue.TissueLayer(points, edges, bound, 2.5, thickness, 2.0)
    movable = points[:, 0] <= 10.0
    kept = ktissue.TissueLayer(points, edges, bound, 2.5, thickness, 2.0, movable=movable)
    centre = np.array([8.0, 10.0, 0.0])
    spread, limited = _push(points, free, centre), _push(points, kept, centre)
    assert np.any(spread[~movable] > 1e-3)  # without the limit the bulge's rim runs on past x = 10
    assert np.all(limited[~movable] == 0.0)
    np.testing.assert_array_equal(limited[movable & (points[:, 0] <= 8.0)], spread[movable & (points[:, 0] <= 8.0)])


def _layer_top_by_solving(T: float) -> float:
    """The top's displacement of an incompressible elastic layer T = k t thick (k = 1) over a bonded
    bottom pushed by cos(x), its top traction-free, from the four boundary conditions on
    W(z) = (A + B z) cosh z + (C + D z) sinh z (u_z = W cos x, u_x = -W' sin x), solved numerically."""
    def rows(z):
        c, s = np.cosh(z), np.sinh(z)
        return (np.array([c, z * c, s, z * s]), np.array([s, c + z * s, c, s + z * c]),
                np.array([c, 2 * s + z * c, s, 2 * c + z * s]), np.array([s, 3 * c + z * s, c, 3 * s + z * c]))
    w0, w0_1, _, _ = rows(0.0)
    w, w1, w2, w3 = rows(T)
    # bottom: u_z = 1, u_x = 0 (W' = 0); top: no shear (W'' + W = 0), no normal traction (W''' = 3 W')
    coefficients = np.linalg.solve(np.array([w0, w0_1, w2 + w, w3 - 3 * w1]), [1.0, 0.0, 0.0, 0.0])
    return float(w @ coefficients)


def test_the_transmission_is_the_incompressible_layers_and_passes_half_at_half_pass():
    for T in (0.05, 0.3, 1.0, 2.0, ktissue.HALF_PASS, 4.0, 7.0):
        assert ktissue.transmission(T) == pytest.approx(_layer_top_by_solving(T), rel=1e-9)
    assert ktissue.transmission(0.0) == 1.0
    assert ktissue.transmission(ktissue.HALF_PASS) == pytest.approx(0.5, abs=1e-12)
    values = ktissue.transmission(np.linspace(0.0, 60.0, 6001))
    assert np.all(np.diff(values) < 0.0) and values[-1] >= 0.0
    assert ktissue.transmission(1e4) == 0.0  # overflow reads as none passed, not nan


def test_a_layer_as_thick_as_the_stiffness_length_passes_half():
    points, edges = _grid()
    bound = np.arange(len(points))
    t = np.linspace(0.0, 3.0, len(points))
    layer = ktissue.TissueLayer(points, edges, bound, 2.5, t, 1.5)
    region = layer.smoothing[0]
    np.testing.assert_allclose(layer.scale, ktissue.transmission(ktissue.HALF_PASS * t[region] / 1.5))
    assert layer.scale[np.argmin(np.abs(t[region] - 1.5))] == pytest.approx(0.5, abs=0.01)


def test_rest_thickness_with_the_fat_reads_no_more_than_the_fat():
    corners, faces, skin, bound = unit_cube_and_skin()
    np.testing.assert_allclose(ktissue.rest_thickness(skin, bound, [(corners, faces)], fat=0.5), [0.5, 0.25, 0.0, 0.0])
    with pytest.raises(ValueError, match="fat"):
        ktissue.rest_thickness(skin, bound, [(corners, faces)], fat=-1.0)


def test_a_layer_thickening_toward_the_bulges_flanks_narrows_it_and_one_of_the_fat_broadens_it():
    """Why `usdarm rig` caps the measured layer at the build's fat (rest_thickness's fat): read
    as the distance to a curved muscle, the layer thickens away from the crown of the bulge, so
    doubling it damps the flanks more than the crown and the bulge narrows; a layer of one
    thickness over all of it, doubled, gives a smaller and broader bulge. Width: the bulge's
    area over its peak (sum z / max z, grid cells), which the grid's sampling does not step."""
    points, edges = _grid(41)
    centre = np.array([20.0, 20.0, 0.0])
    r = np.linalg.norm(points - centre, axis=1)
    bound = np.flatnonzero(r < 10.0)

    def bulges(thickness_of):
        out = []
        for scale in (1.0, 2.0):
            t = np.zeros(len(points))
            t[bound] = scale * thickness_of(r[bound])
            z = _push(points, ktissue.TissueLayer(points, edges, bound, 2.5, t, 2.0), centre, sigma=3.0)
            out.append((z.max(), z.sum() / z.max()))
        return out

    (crown_peak, crown_width), (thick_peak, thick_width) = bulges(lambda d: 0.2 + 0.05 * d ** 2)
    assert thick_peak < crown_peak and thick_width < 0.9 * crown_width
    (thin_peak, thin_width), (fat_peak, fat_width) = bulges(lambda d: np.full_like(d, 0.5))
    assert fat_peak < 0.9 * thin_peak and fat_width > thin_width
