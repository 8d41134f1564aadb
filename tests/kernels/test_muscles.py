"""Muscle shapes, following the skeleton, the paper's volume rules (usdarm.kernels.muscles),
and skin coordinates on them."""

import numpy as np
import pytest

from usdarm.kernels.muscles import (
    ChainShape,
    EllipsoidShape,
    TriangleMeshShape,
    chain_fractions,
    deform_chain,
    deform_ellipsoid,
    deform_mesh,
    deform_muscle,
    follow_attachments,
    mesh_fractions,
)
from usdarm.kernels.parameterize import parameterize, project_to_level, reconstruct
from usdarm.kernels.primitives import nearest_segment
from usdarm.kernels.rotations import minimal_rotation, nearest_rotation

from .shapes import folding_muscles


def rotation(seed):
    q, _ = np.linalg.qr(np.random.default_rng(seed).normal(size=(3, 3)))
    return q if np.linalg.det(q) > 0 else -q


def xform(rot=np.eye(3), translation=(0.0, 0.0, 0.0)):
    """4x4 in USD's row-vector convention: p' = p @ rot + translation."""
    m = np.eye(4)
    m[:3, :3] = rot
    m[3, :3] = translation
    return m


def apply(m, p):
    return np.asarray(p, float) @ m[:3, :3] + m[3, :3]


def about_point(rot, pivot):
    """Rotation about a pivot point, row-vector convention."""
    pivot = np.asarray(pivot, float)
    return xform(rot, pivot - pivot @ rot)


# a bent chain, a non-planar sheet with a sliver, an ellipsoid between its attachments
ORIGIN, INSERTION = np.array([0.0, 0.0, 0.0]), np.array([3.0, 0.0, 0.0])


def ellipsoid():
    frame = np.eye(3)
    return EllipsoidShape([1.5, 0.0, 0.0], frame, [1.5, 0.6, 0.4])


def chain():
    return ChainShape(
        [[0, 0, 0], [1.0, 0.3, 0.0], [2.0, 0.2, 0.2], [3.0, 0.0, 0.0]], [0.25, 0.35, 0.3]
    )


def sheet():
    points = [[0, -1, 0], [0, 1, 0], [1.5, -1, 0.2], [1.5, 1, 0.1], [3, -1, 0], [3, 1, 0],
              [3, 1 + 1e-10, 0]]  # the last point makes a sliver with 4 and 5
    triangles = [[0, 2, 3], [0, 3, 1], [2, 4, 5], [2, 5, 3], [4, 6, 5]]
    return TriangleMeshShape(points, triangles, [0.3, 0.3, 0.25, 0.25, 0.2])


def shapes():
    return {"ellipsoid": ellipsoid(), "chain": chain(), "sheet": sheet()}


# --------------------------------------------------------------------------------- attachments


def test_follow_attachments_rigid_blend_formula():
    rng = np.random.default_rng(0)
    points = rng.normal(size=(20, 3))
    t = rng.uniform(size=20)
    t[:2] = [0.0, 1.0]
    m_o = xform(rotation(1), [0.1, 0.2, 0.3])
    m_i = xform(rotation(2), [-1.0, 0.5, 2.0])
    moved = follow_attachments(points, t, m_o, m_i, "rigidBlend")
    expected = (1 - t)[:, None] * apply(m_o, points) + t[:, None] * apply(m_i, points)
    np.testing.assert_allclose(moved, expected, atol=1e-14)
    np.testing.assert_allclose(moved[0], apply(m_o, points[0]), atol=1e-14)
    np.testing.assert_allclose(moved[1], apply(m_i, points[1]), atol=1e-14)


def test_follow_attachments_translate_formula():
    rng = np.random.default_rng(1)
    points = rng.normal(size=(10, 3))
    t = rng.uniform(size=10)
    m_o = xform(rotation(3), [0.1, 0.0, 0.0])
    m_i = xform(rotation(4), [0.0, 2.0, 0.0])
    moved = follow_attachments(
        points, t, m_o, m_i, "translate", origin=ORIGIN, insertion=INSERTION
    )
    # in the origin's frame: the insertion's displacement there, t of it per point, carried by M_o
    d = apply(m_i @ np.linalg.inv(m_o), INSERTION) - INSERTION
    expected = apply(m_o, points + t[:, None] * d)
    np.testing.assert_allclose(moved, expected, atol=1e-13)
    # while the origin only translates, the design's skeleton-space formula
    m_o = xform(np.eye(3), [0.1, -0.4, 0.2])
    moved = follow_attachments(points, t, m_o, m_i, "translate", origin=ORIGIN, insertion=INSERTION)
    d_o = apply(m_o, ORIGIN) - ORIGIN
    d_i = apply(m_i, INSERTION) - INSERTION
    np.testing.assert_allclose(moved, points + (1 - t)[:, None] * d_o + t[:, None] * d_i, atol=1e-13)
    with pytest.raises(ValueError, match="rigidBlend"):
        follow_attachments(points, t, m_o, m_i, "slide")


@pytest.mark.parametrize("mode", ["rigidBlend", "translate"])
def test_interior_points_interpolate_when_the_insertion_moves(mode):
    """The paper's case: the origin stays, the insertion is translated; a point at fraction t of
    the way moves t of the insertion's displacement, in both modes."""
    rest = chain()
    t = chain_fractions(rest.points)
    d = np.array([-0.6, 0.9, 0.2])
    moved = follow_attachments(rest.points, t, np.eye(4), xform(translation=d), mode,
                               origin=ORIGIN, insertion=INSERTION)
    np.testing.assert_allclose(moved, rest.points + t[:, None] * d, atol=1e-14)
    deformed = deform_muscle(rest, ORIGIN, INSERTION, np.eye(4), xform(translation=d), mode=mode)
    np.testing.assert_allclose(deformed.points, moved, atol=1e-14)
    np.testing.assert_allclose(deformed.points[0], ORIGIN)
    np.testing.assert_allclose(deformed.points[-1], INSERTION + d)


@pytest.mark.parametrize("mode", ["rigidBlend", "translate"])
def test_mesh_interior_points_interpolate_when_the_insertion_moves(mode):
    rest = sheet()
    t = mesh_fractions(rest.points, ORIGIN, INSERTION)
    np.testing.assert_allclose(t, rest.points[:, 0] / 3.0)  # the sheet spans x = 0 .. 3
    d = np.array([0.5, -0.3, 0.8])
    now = deform_muscle(rest, ORIGIN, INSERTION, np.eye(4), xform(translation=d), mode=mode)
    np.testing.assert_allclose(now.points, rest.points + t[:, None] * d, atol=1e-14)


def test_rigid_blend_wraps_a_flexing_joint_translate_cuts_the_corner():
    """Flex the insertion joint 90 degrees about a pivot in the middle: rigid blending keeps the
    middle point near the pivot's circle; translation pulls it straight toward the chord."""
    points = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0], [3, 0, 0], [4, 0, 0]], float)
    t = chain_fractions(points)
    quarter = np.array([[0, 1, 0], [-1, 0, 0], [0, 0, 1]], float)  # x -> y
    m_i = about_point(quarter, [2, 0, 0])
    blend = follow_attachments(points, t, np.eye(4), m_i, "rigidBlend")
    slide = follow_attachments(points, t, np.eye(4), m_i, "translate")
    np.testing.assert_allclose(blend[-1], [2, 2, 0], atol=1e-14)
    np.testing.assert_allclose(slide[-1], [2, 2, 0], atol=1e-14)
    # the middle point: blend keeps it at the pivot, translate moves it off by half the chord
    np.testing.assert_allclose(blend[2], [2, 0, 0], atol=1e-14)
    assert np.linalg.norm(slide[2] - [2, 0, 0]) > 1.0


def test_chain_fractions_are_arc_length():
    points = np.array([[0, 0, 0], [3, 0, 0], [3, 4, 0], [3, 4, 3]], float)
    np.testing.assert_allclose(chain_fractions(points), [0, 0.3, 0.7, 1.0], atol=1e-15)
    np.testing.assert_allclose(chain_fractions(np.zeros((3, 3))), [0, 0.5, 1])


def test_mesh_fractions_project_and_clamp():
    points = np.array([[-1, 5, 0], [0, 0, 0], [1.5, -2, 1], [3, 0, 0], [4, 0, 0]], float)
    np.testing.assert_allclose(mesh_fractions(points, ORIGIN, INSERTION), [0, 0, 0.5, 1, 1])
    np.testing.assert_allclose(mesh_fractions(points, ORIGIN, ORIGIN), 0.0)


# --------------------------------------------------------------------------------- volume rules


def test_ellipsoid_rule_and_frame():
    rest = EllipsoidShape([1.2, 0.1, 0.0], np.eye(3), [1.5, 0.6, 0.4])  # centre off-axis by 0.1
    rot_o = rotation(5)
    o2 = np.array([0.5, 0.2, -0.1])
    i2 = o2 + 2.4 * np.array([0.0, 0.6, 0.8])  # 0.8x the rest length of 3, new direction
    now = deform_ellipsoid(rest, ORIGIN, INSERTION, o2, i2, rot_o)
    a, b, c = now.axes
    assert a == pytest.approx(1.5 * 0.8)
    assert b == pytest.approx(0.6 * np.sqrt(1.5 / a))
    assert c / b == pytest.approx(0.4 / 0.6)
    assert a * b * c == pytest.approx(1.5 * 0.6 * 0.4, rel=1e-14)
    np.testing.assert_allclose(now.frame @ now.frame.T, np.eye(3), atol=1e-14)
    assert np.linalg.det(now.frame) == pytest.approx(1.0)
    np.testing.assert_allclose(now.frame[0], [0.0, 0.6, 0.8], atol=1e-14)
    # the b-direction is the origin-rotated one, turned minimally onto the new a-direction
    turned = rest.frame @ rot_o
    expected_b = turned[1] @ minimal_rotation(turned[0], now.frame[0])
    np.testing.assert_allclose(now.frame[1], expected_b, atol=1e-14)
    # centre: rest fraction 0.4 along the axis, plus the 0.1 offset carried in the b-direction
    np.testing.assert_allclose(now.center, o2 + 0.4 * (i2 - o2) + 0.1 * now.frame[1], atol=1e-14)


def test_chain_rule():
    rest = chain()
    moved = rest.points * [1.3, 1.0, 1.0]
    now = deform_chain(rest, moved)
    ratio = np.linalg.norm(np.diff(rest.points, axis=0), axis=1) / np.linalg.norm(
        np.diff(moved, axis=0), axis=1
    )
    np.testing.assert_allclose(now.radii, rest.radii * np.sqrt(ratio), rtol=1e-14)
    # pi r^2 |l| per segment is kept
    np.testing.assert_allclose(
        now.radii**2 * np.linalg.norm(np.diff(moved, axis=0), axis=1),
        rest.radii**2 * np.linalg.norm(np.diff(rest.points, axis=0), axis=1),
        rtol=1e-13,
    )


def _areas(points, triangles):
    p = points[triangles]
    return 0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1)


def test_mesh_rule():
    rest = sheet()
    moved = rest.points * [0.75, 1.0, 1.0]
    now = deform_mesh(rest, moved)
    regular = slice(0, 4)  # the sliver's area ratio is rounding noise
    # 2 S r per triangle is kept
    np.testing.assert_allclose(
        (now.radii * _areas(moved, rest.triangles))[regular],
        (rest.radii * _areas(rest.points, rest.triangles))[regular],
        rtol=1e-12,
    )
    flat = TriangleMeshShape([[0, 0, 0], [2, 0, 0], [0, 2, 0]], [[0, 1, 2]], [0.4])
    np.testing.assert_allclose(deform_mesh(flat, flat.points * [0.75, 1, 1]).radii, 0.4 / 0.75)


def test_collapse_gives_finite_sizes():
    rest = chain()
    collapsed = rest.points.copy()
    collapsed[2] = collapsed[1]
    now = deform_chain(rest, collapsed)
    assert np.all(np.isfinite(now.radii)) and now.radii[1] > rest.radii[1]
    now = deform_ellipsoid(ellipsoid(), ORIGIN, INSERTION, ORIGIN, ORIGIN, np.eye(3))
    assert np.all(np.isfinite(now.axes)) and np.all(np.isfinite(now.frame))
    flat = sheet()
    squashed = flat.points * [0.0, 1.0, 0.0]
    assert np.all(np.isfinite(deform_mesh(flat, squashed).radii))


@pytest.mark.parametrize("kind", ["ellipsoid", "chain", "sheet"])
@pytest.mark.parametrize("mode", ["rigidBlend", "translate"])
def test_rigid_motion_moves_the_muscle_rigidly(kind, mode):
    """Both joints moving by the same rigid transform: same sizes, field carried along.
    (translate mode follows the attachments' displacements only, so it gets a translation)"""
    rest = shapes()[kind]
    rot = rotation(7) if mode == "rigidBlend" or kind == "ellipsoid" else np.eye(3)
    m = xform(rot, [1.0, -2.0, 0.5])
    now = deform_muscle(rest, ORIGIN, INSERTION, m, m, mode=mode)
    if kind == "ellipsoid":
        np.testing.assert_allclose(now.axes, rest.axes, rtol=1e-13)
        np.testing.assert_allclose(now.frame, rest.frame @ m[:3, :3], atol=1e-13)
    else:
        np.testing.assert_allclose(now.radii, rest.radii, rtol=1e-6)  # sliver: area to 1e-7
    x = np.random.default_rng(8).uniform(*rest.bounds(), size=(300, 3))
    np.testing.assert_allclose(now.field(apply(m, x)), rest.field(x), atol=1e-6)


def test_scaled_copies():
    e = ellipsoid().scaled(1.1)
    np.testing.assert_allclose(e.axes, [1.5, 0.66, 0.44])
    np.testing.assert_allclose(chain().scaled(0.5).radii, chain().radii * 0.5)
    np.testing.assert_allclose(sheet().scaled(2.0).radii, sheet().radii * 2.0)
    assert sheet().scaled(2.0).points is not sheet().points


def test_shape_validation():
    with pytest.raises(ValueError, match="radii"):
        ChainShape(np.zeros((3, 3)), [1.0])
    with pytest.raises(ValueError, match="range"):
        TriangleMeshShape(np.zeros((3, 3)), [[0, 1, 3]], [1.0])
    with pytest.raises(ValueError, match="field function"):
        ChainShape(np.zeros((2, 3)), [1.0], field_function="gauss")
    with pytest.raises(ValueError, match="positive"):
        ChainShape(np.zeros((2, 3)), [0.0])
    with pytest.raises(ValueError, match="positive"):
        EllipsoidShape(np.zeros(3), np.eye(3), [1.0, np.nan, 1.0])
    with pytest.raises(ValueError, match="positive"):
        TriangleMeshShape(np.eye(3), [[0, 1, 2]], [-1.0])


@pytest.mark.parametrize("kind", ["ellipsoid", "chain", "sheet"])
def test_empty_point_sets(kind):
    shape = shapes()[kind]
    none = np.zeros((0, 3))
    f, g = shape.field_and_gradient(none)
    assert f.shape == (0,) and g.shape == (0, 3)
    element, coords = parameterize(shape, none)
    assert reconstruct(shape, shape, element, coords).shape == (0, 3)
    assert project_to_level(shape, none, 0.5).shape == (0, 3)


# --------------------------------------------------------------------------------- rotations


def test_minimal_rotation():
    rng = np.random.default_rng(9)
    a, b = rng.normal(size=(2, 50, 3))
    a /= np.linalg.norm(a, axis=1, keepdims=True)
    b /= np.linalg.norm(b, axis=1, keepdims=True)
    b[0] = -a[0]
    b[1] = a[1]
    r = minimal_rotation(a, b)
    np.testing.assert_allclose(np.einsum("ni,nij->nj", a, r), b, atol=1e-14)
    identity = np.broadcast_to(np.eye(3), r.shape)
    np.testing.assert_allclose(r @ np.swapaxes(r, 1, 2), identity, atol=1e-14)
    np.testing.assert_allclose(np.linalg.det(r), 1.0)
    # minimal: the axis a x b is fixed
    axis = np.cross(a[2:], b[2:])
    np.testing.assert_allclose(np.einsum("ni,nij->nj", axis, r[2:]), axis, atol=1e-14)
    np.testing.assert_allclose(nearest_rotation(2.0 * r), r, atol=1e-14)


# --------------------------------------------------------------------------------- parameterization


def samples_around(shape, n=600, seed=10):
    return np.random.default_rng(seed).uniform(*shape.bounds(), size=(n, 3))


@pytest.mark.parametrize("kind", ["ellipsoid", "chain", "sheet"])
def test_parameterize_reconstruct_identity(kind):
    rest = shapes()[kind]
    x = samples_around(rest)  # includes points beyond chain ends and outside sheet edges
    element, coords = parameterize(rest, x)
    assert element.dtype == np.int64 and coords.shape == (len(x), 3)
    back = reconstruct(rest, rest, element, coords)
    scale = np.max(np.abs(x))
    np.testing.assert_allclose(back, x, rtol=0, atol=1e-12 * scale)


def test_parameterization_picks_the_nearest_usable_element():
    rest = sheet()
    x = samples_around(rest)
    element, _ = parameterize(rest, x)
    assert not np.any(element == 4)  # the sliver is never chosen
    rest = chain()
    x = samples_around(rest)
    element, coords = parameterize(rest, x)
    inside = (coords[:, 0] >= 0) & (coords[:, 0] <= 1)
    p, vec = rest.points[element], np.diff(rest.points, axis=0)[element]
    foot = p + coords[:, :1] * vec
    np.testing.assert_allclose(np.linalg.norm(x - foot, axis=1), coords[:, 1], atol=1e-12)
    assert inside.mean() > 0.5
    # r is the distance to the nearest segment wherever the foot lies on it
    _, _, d2 = nearest_segment(x, rest.points[:-1], rest.points[1:])
    np.testing.assert_allclose(coords[inside, 1], np.sqrt(d2[inside]), atol=1e-12)


@pytest.mark.parametrize("kind", ["ellipsoid", "chain", "sheet"])
def test_reconstruct_follows_a_rigid_motion(kind):
    rest = shapes()[kind]
    m = xform(rotation(11), [0.3, 2.0, -1.0])
    now = deform_muscle(rest, ORIGIN, INSERTION, m, m)
    x = samples_around(rest)
    element, coords = parameterize(rest, x)
    np.testing.assert_allclose(reconstruct(rest, now, element, coords), apply(m, x), atol=1e-6)


def test_chain_twist_carries_the_skin_around():
    """Pronation-like twist: the insertion joint turns 90 degrees about the chain's own axis.
    The chain's points do not move, but skin points turn about the axis, more near the
    insertion (rigidBlend blends the two joints' rotations along the chain)."""
    rest = ChainShape([[0, 0, 0], [1, 0, 0], [2, 0, 0], [3, 0, 0]], [0.3, 0.3, 0.3])
    twist = np.array([[1, 0, 0], [0, 0, 1], [0, -1, 0]], float)  # y -> z about x
    now = deform_muscle(rest, ORIGIN, INSERTION, np.eye(4), xform(twist))
    np.testing.assert_allclose(now.points, rest.points, atol=1e-15)
    x = np.array([[0.5, 0.4, 0.0], [1.5, 0.4, 0.0], [2.5, 0.4, 0.0]])
    moved = reconstruct(rest, now, *parameterize(rest, x))
    angle = np.degrees(np.arctan2(moved[:, 2], moved[:, 1]))
    np.testing.assert_allclose(np.hypot(moved[:, 1], moved[:, 2]), 0.4, atol=1e-14)
    np.testing.assert_allclose(moved[:, 0], x[:, 0], atol=1e-14)
    np.testing.assert_allclose(angle[1], 45.0, atol=1e-9)  # blended half-way in the middle
    assert 0.0 < angle[0] < angle[1] < angle[2] < 90.0
    # translate mode has no rotations: the skin keeps its angle (the paper's model)
    fixed = deform_muscle(rest, ORIGIN, INSERTION, np.eye(4), xform(twist), mode="translate")
    np.testing.assert_allclose(reconstruct(rest, fixed, *parameterize(rest, x)), x, atol=1e-14)


def test_chain_theta_frame_is_transported_without_twist():
    rest = chain()
    d, e1, e2 = rest.theta_frames()
    np.testing.assert_allclose(np.einsum("ij,ij->i", d, e1), 0.0, atol=1e-15)
    np.testing.assert_allclose(np.linalg.norm(e1, axis=1), 1.0)
    # parallel transport: e1 changes only by the turn between neighbouring directions
    for j in range(1, len(d)):
        expected = e1[j - 1] @ minimal_rotation(d[j - 1], d[j])
        np.testing.assert_allclose(e1[j], expected, atol=1e-14)


@pytest.mark.parametrize("kind", ["chain", "sheet"])
def test_reconstruct_keeps_isolated_field_values_under_the_paper_rule(kind):
    """One segment / one triangle stretched: the reconstructed point has its rest field value
    (offsets scale with the radius), so projection has nothing left to do. Exact everywhere for
    a segment; for a triangle over its face (beyond a sheared edge the offset's direction is the
    triangle's mean rotation, not the new edge normal)."""
    if kind == "chain":
        rest = ChainShape([[0, 0, 0], [2, 0, 0]], [0.4])
        now = deform_chain(rest, rest.points * [1.3, 1, 1])
    else:
        rest = TriangleMeshShape([[0, 0, 0], [2, 0, 0], [0, 2, 0]], [[0, 1, 2]], [0.4])
        now = deform_mesh(rest, rest.points * [0.75, 1, 1])
    x = samples_around(rest)
    x = x[rest.field(x) > 0]
    element, coords = parameterize(rest, x)
    if kind == "sheet":
        over_face = (coords[:, 0] >= 0) & (coords[:, 1] >= 0) & (coords[:, :2].sum(axis=1) <= 1)
        x, element, coords = x[over_face], element[over_face], coords[over_face]
    assert len(x) > 50
    moved = reconstruct(rest, now, element, coords)
    np.testing.assert_allclose(now.field(moved), rest.field(x), atol=1e-12)


# --------------------------------------------------------------------------------- projection


@pytest.mark.parametrize("kind", ["ellipsoid", "chain", "sheet"])
def test_project_to_level_reaches_its_target(kind):
    rest = shapes()[kind]
    now = deform_muscle(rest, ORIGIN, INSERTION, np.eye(4), xform(translation=[-0.6, 0.4, 0]))
    x = samples_around(rest, 800)
    element, coords = parameterize(rest, x)
    start = reconstruct(rest, now, element, coords)
    target = np.clip(rest.field(x), 0.0, None)
    reachable = (target > 0.05) & (now.field(start) > 0)
    out = project_to_level(now, start, target)
    assert np.all(np.isfinite(out))
    assert reachable.sum() > 100
    np.testing.assert_allclose(now.field(out[reachable]), target[reachable], atol=1e-9)
    # per-point targets differ: a constant one reaches the same level everywhere
    level = project_to_level(now, start[reachable], 0.5)
    np.testing.assert_allclose(now.field(level), 0.5, atol=1e-9)


def test_project_to_level_leaves_stuck_points_and_never_nans():
    e = ellipsoid()
    x = np.array([e.center, e.center + [10.0, 0, 0], e.center + [0, 0.1, 0]])
    out = project_to_level(e, x, np.array([0.5, 0.5, 0.5]))
    assert np.all(np.isfinite(out))
    np.testing.assert_array_equal(out[:2], x[:2])  # zero gradient: at the centre, outside support
    assert e.field(out[2:])[0] == pytest.approx(0.5, abs=1e-9)
    # an unreachable target (above the field's maximum) moves toward it without blowing up
    out = project_to_level(e, x[2:], 2.0)
    assert np.all(np.isfinite(out)) and e.field(out)[0] >= e.field(x[2:])[0]


def test_shape_kept_values_follow_their_fields():
    """A shape's kept values (theta frames, packings) are read-only, shared by scaled copies,
    and computed anew when a field they depend on changes, in place or assigned."""
    from usdarm.kernels.parameterize import _pack, packed_field

    rest, now = folding_muscles()["chain"]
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
