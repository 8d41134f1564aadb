"""The elbow's contact (kernels/elbow_contact.py) on a folded tube: exact at rest and under rigid
motion, the forearm's skin out of the upper arm's (few crossing faces left, none up to 110
degrees), the upper arm's skin untouched, the order along the push kept, and the move engaging with
the bend from rest."""

import numpy as np
import pytest

from usdarm.kernels import elbow_contact as kcontact
from usdarm.kernels import self_intersect as kself
from usdarm.kernels.meshes import unique_edges
from usdarm.kernels.skinning import prepare_lbs, skin_prepared_lbs

from .shapes import TUBE_FORE as FORE, TUBE_RADIUS as RADIUS, TUBE_UPPER as UPPER, arm_tube, elbow_flexion as flexion

SHOULDER, ELBOW, WRIST = np.zeros(3), np.array([0.0, -UPPER, 0.0]), np.array([0.0, -UPPER - FORE, 0.0])


def folded_tube(rings_per_cm=1.5, sections=36):
    """shapes.arm_tube weighted to the upper arm down to 85 % of the humerus, then fading to the
    forearm by 15 % past the elbow."""
    return arm_tube(rings_per_cm, sections, blend_from=0.85, blend_width=0.3)


def moved(p, m):
    return p @ m[:3, :3] + m[3, :3]


@pytest.fixture(scope="module")
def tube():
    points, tris, indices, weights = folded_tube()
    contact = kcontact.ElbowContact(points, unique_edges(np.full(len(tris), 3), tris.ravel()), SHOULDER, ELBOW,
                                    WRIST, weights[:, 1], np.ones(len(points)))
    return points, tris, prepare_lbs(points, indices, weights), weights, contact


def contact_at(tube, degrees, rigid=np.eye(4)):
    """(skinned points, contact's points, transforms) at a flexion, the whole carried by ``rigid``."""
    points, tris, prepared, weights, contact = tube
    xforms = flexion(degrees) @ rigid
    skinned = skin_prepared_lbs(prepared, xforms)
    return skinned, contact.apply(skinned, xforms[0], xforms[1], moved(WRIST, xforms[1])), xforms


def crossing_beyond_rest(points, tris, rest):
    return int((kself.crossing_faces(points, tris) & ~kself.crossing_faces(rest, tris)).sum())


def test_takes_the_forearm_and_leaves_the_wall(tube):
    points, tris, prepared, weights, contact = tube
    assert contact.rows.size > 0 and contact.wall.size > 0
    assert np.all(weights[contact.rows, 1] >= 0.5) and np.all(weights[contact.wall, 1] < 0.5)


@pytest.mark.parametrize("degrees", [0.0, 20.0])
def test_rest_pose_and_rigid_motion_return_the_input(tube, degrees):
    # a tube bent at rest (as MakeHuman's elbow is) is its own rest: nothing moves
    points, tris, prepared, weights, _ = tube
    bent = skin_prepared_lbs(prepared, flexion(degrees))
    wrist = moved(WRIST, flexion(degrees)[1])
    contact = kcontact.ElbowContact(bent, unique_edges(np.full(len(tris), 3), tris.ravel()), SHOULDER, ELBOW,
                                    wrist, weights[:, 1], np.ones(len(points)))
    assert contact.apply(bent, np.eye(4), np.eye(4), wrist) is bent
    a, b = np.radians(50.0), np.radians(-20.0)
    rigid = np.eye(4)
    rigid[:3, :3] = (np.array([[np.cos(a), -np.sin(a), 0.0], [np.sin(a), np.cos(a), 0.0], [0.0, 0.0, 1.0]])
                     @ np.array([[1.0, 0.0, 0.0], [0.0, np.cos(b), -np.sin(b)], [0.0, np.sin(b), np.cos(b)]]))
    rigid[3, :3] = [12.0, -3.0, 40.0]
    carried = moved(bent, rigid)
    assert contact.apply(carried, rigid, rigid, moved(wrist, rigid)) is carried


@pytest.mark.parametrize("degrees, most", [(90.0, 0.0), (110.0, 0.0), (130.0, 0.15), (140.0, 0.1)])
def test_flexion_leaves_few_crossing_faces(tube, degrees, most):
    # skinning folds the forearm through the upper arm from about 100 degrees (tube: 95, 137
    # and 169 crossing faces at 110, 130 and 140); the contact leaves none at 110 and, at
    # full flexion, a few in the crease's blend band (weights 0.3-0.6: 20 and 14)
    points, tris, _, weights, contact = tube
    skinned, out, _ = contact_at(tube, degrees)
    lbs = crossing_beyond_rest(skinned, tris, points)
    assert crossing_beyond_rest(out, tris, points) <= most * lbs
    if degrees >= 110.0:
        assert lbs > 50
    # the upper arm's skin (the wall) is not moved: its bulge is the passes' before
    np.testing.assert_array_equal(out[contact.wall], skinned[contact.wall])
    # and the forearm's moves stay within the layer's reach: no vertex is thrown far
    assert np.linalg.norm(out - skinned, axis=1).max() < 2.0 * RADIUS


def test_the_same_under_rigid_motion_of_the_flexed_arm(tube):
    a = np.radians(35.0)
    rigid = np.eye(4)
    rigid[:3, :3] = [[np.cos(a), 0.0, -np.sin(a)], [0.0, 1.0, 0.0], [np.sin(a), 0.0, np.cos(a)]]
    rigid[3, :3] = [-5.0, 8.0, 2.0]
    _, out, _ = contact_at(tube, 130.0)
    _, carried, _ = contact_at(tube, 130.0, rigid)
    np.testing.assert_allclose(carried, moved(out, rigid), atol=1e-9)


def test_order_along_the_push_is_kept(tube):
    # a column of probe vertices along the push (+z, the front, at full flexion) through the
    # upper arm, weighted to the forearm alone and far from the blend band at rest: after the
    # contact they lie outside the front, in the same order, on the same column
    points, tris, prepared, weights, contact = tube
    xforms = flexion(130.0)
    column = np.stack([np.full(15, 0.3), np.full(15, -0.6 * UPPER), np.linspace(-2.0, 12.0, 15)], axis=1)
    rest_column = (column - xforms[1][3, :3]) @ np.linalg.inv(xforms[1][:3, :3])
    rest = np.vstack([points, rest_column])
    child = np.concatenate([weights[:, 1], np.ones(len(column))])
    probe = kcontact.ElbowContact(rest, unique_edges(np.full(len(tris), 3), tris.ravel()), SHOULDER, ELBOW,
                                  WRIST, child, np.ones(len(rest)))
    skinned = np.vstack([skin_prepared_lbs(prepared, xforms), column])
    out = probe.apply(skinned, xforms[0], xforms[1], moved(WRIST, xforms[1]))[len(points):]
    np.testing.assert_allclose(out[:, :2], column[:, :2], atol=1e-12)
    assert np.all(np.diff(out[:, 2]) > 0.0)
    front = skinned[probe.wall]
    front = front[(np.abs(front[:, 0] - 0.3) < 1.0) & (np.abs(front[:, 1] + 0.6 * UPPER) < 1.0), 2].max()
    assert out[0, 2] > front  # the deepest probe now lies outside the upper arm's front
    np.testing.assert_array_equal(out[-1], column[-1])  # one far enough out is left alone


def test_engagement_rises_smoothly_with_the_bend_from_rest(tube):
    # 0 up to ENGAGE_FROM degrees past the rest pose's forearm, 1 from ENGAGE_FULL, rising between
    contact = tube[4]
    share = [contact.engagement(moved(WRIST, flexion(d)[1])) for d in np.linspace(0.0, 60.0, 61)]
    assert share[0] == 0.0 and share[int(kcontact.ENGAGE_FROM) - 1] == 0.0
    assert share[int(kcontact.ENGAGE_FULL) + 1] == 1.0 and share[-1] == 1.0
    assert np.all(np.diff(share) >= 0.0)
    assert 0.0 < share[int(0.5 * (kcontact.ENGAGE_FROM + kcontact.ENGAGE_FULL))] < 1.0


def test_a_partly_engaged_contact_moves_its_share_of_the_full_move(tube, monkeypatch):
    # at 30 degrees (between ENGAGE_FROM and ENGAGE_FULL) each vertex moves the engagement's
    # share of what the fully engaged contact moves it, along the same push
    skinned, out, xforms = contact_at(tube, 30.0)
    share = tube[4].engagement(moved(WRIST, xforms[1]))
    assert 0.0 < share < 1.0
    monkeypatch.setattr(kcontact, "ENGAGE_FROM", 0.0)
    monkeypatch.setattr(kcontact, "ENGAGE_FULL", 1e-3)
    _, full, _ = contact_at(tube, 30.0)
    assert np.linalg.norm(full - skinned, axis=1).max() > 0.05  # the full move is there to share
    np.testing.assert_allclose(out - skinned, share * (full - skinned), atol=1e-12)


def test_the_threshold_pairs_are_kept_grouped_and_narrow(tube):
    """The contact's neighbour pairs (millions on a skin subdivided twice) are kept grouped by
    row, no row index per pair, band indices int32 and distances float32; each row's partners
    are those within the layer's depth over the slope, as a direct search finds them."""
    from scipy.spatial import cKDTree

    contact = tube[-1]
    assert contact.pair_band.dtype == np.int32 and contact.pair_distance.dtype == np.float32
    assert contact.pair_band.size > 10 * contact.pair_rows.size > 0
    assert contact.pair_starts.size == contact.pair_rows.size and contact.pair_starts[0] == 0
    assert np.all(np.diff(contact.pair_rows) > 0)
    rest = contact.rest[contact.rows]
    band = rest[contact.band]
    radius = contact.width / kcontact.THRESHOLD_SLOPE
    ends = np.r_[contact.pair_starts[1:], contact.pair_band.size]
    for k in (0, contact.pair_rows.size // 2, contact.pair_rows.size - 1):
        row = contact.pair_rows[k]
        found = np.sort(contact.pair_band[contact.pair_starts[k]:ends[k]])
        expected = np.sort(cKDTree(band).query_ball_point(rest[row], radius))
        assert np.array_equal(found, expected), k
