"""The upper arm's hold (kernels/limb_hold.py): exact at rest and under rigid motion, undoes
skinning's collapse of a flexed elbow's crease, continuous in the pose."""

import numpy as np
import pytest

from usdarm.kernels import limb_hold as klimb
from usdarm.kernels.skinning import prepare_lbs, skin_prepared_lbs

from .shapes import TUBE_RADIUS as RADIUS, TUBE_UPPER as UPPER, arm_tube, elbow_flexion as elbow_transforms


@pytest.fixture(scope="module")
def arm():
    points, tris, indices, weights = arm_tube()
    hold = klimb.LimbHold(points, tris, np.zeros(3), np.array([0.0, -UPPER, 0.0]), np.ones(len(points)))
    prepared = prepare_lbs(points, indices, weights)
    return points, tris, hold, prepared


def front_rows(points):
    s = -points[:, 1] / UPPER
    return np.flatnonzero((s >= 0.5) & (s <= 0.95) & (points[:, 2] > 0.5 * RADIUS))


def test_height_field_is_the_tube_radius(arm):
    points, _, hold, _ = arm
    middle = hold.field.radius[(np.linspace(0, klimb.S_MAX, klimb.S_SAMPLES) > 0.1)
                               & (np.linspace(0, klimb.S_MAX, klimb.S_SAMPLES) < 1.0)]
    # a 32-gon's inscribed circle .. its circumscribed one
    assert np.all(np.isfinite(middle))
    assert middle.min() >= RADIUS * np.cos(np.pi / 32) - 1e-9
    assert middle.max() <= RADIUS + 1e-9


def test_rest_and_rigid_motion_are_returned_unchanged(arm):
    points, _, hold, _ = arm
    assert hold.apply(points, np.eye(4)) is points
    q, _ = np.linalg.qr(np.random.default_rng(5).normal(size=(3, 3)))
    q *= np.sign(np.linalg.det(q))
    m = np.eye(4)
    m[:3, :3] = q
    m[3, :3] = [3.0, -1.0, 2.0]
    moved = points @ q + m[3, :3]
    assert hold.apply(moved, m) is moved


def test_the_flexed_crease_is_held_on_the_upper_arm(arm):
    """At 130 degrees, skinning pulls the crease's front in past the axis; held, the front of
    the lower upper arm stays at its rest distance from the axis (within the depth band)."""
    points, _, hold, prepared = arm
    skinned = skin_prepared_lbs(prepared, elbow_transforms(130.0))
    held = hold.apply(skinned, np.eye(4))
    rows = front_rows(points)
    radius = lambda p: np.hypot(p[rows, 0], p[rows, 2])  # noqa: E731 - the axis is y
    rest = radius(points)
    assert radius(skinned).mean() / rest.mean() < 0.8  # skinning collapses it
    ratio = radius(held) / rest
    # fully held down to where the hold fades out: none closer to the axis than at rest
    full = -points[rows, 1] / UPPER <= klimb.FADE_OUT[0]
    assert full.sum() > 0.5 * len(rows)
    assert ratio[full].min() >= 1.0 - 1e-9, ratio[full].min()
    assert ratio.min() > 0.97, ratio.min()
    assert abs(radius(held).mean() / rest.mean() - 1.0) < 0.03
    # skin that skinning does not sink into the upper arm (the back of the elbow, stretched
    # outward; the forearm below the fade) is left exactly where skinning put it
    outside = np.flatnonzero(np.hypot(skinned[:, 0], skinned[:, 2]) >= RADIUS)
    assert outside.size > 0.3 * len(points)
    np.testing.assert_array_equal(held[outside], skinned[outside])


def test_the_hold_is_continuous_in_the_pose(arm):
    """Flexed in 0.25-degree steps, no held vertex moves faster than skinning moves its fastest
    one (the hand) -- a pop would: a move toward rest over a narrow depth band was 1.6x (band
    0.1) to 3x (0.05), a switch 40x."""
    points, _, hold, prepared = arm
    previous = previous_skinned = None
    fastest_skinned = fastest_held = 0.0
    for degrees in np.arange(0.0, 130.01, 0.25):
        skinned = skin_prepared_lbs(prepared, elbow_transforms(degrees))
        held = hold.apply(skinned, np.eye(4))
        if previous is not None:
            fastest_skinned = max(fastest_skinned, np.linalg.norm(skinned - previous_skinned, axis=1).max())
            fastest_held = max(fastest_held, np.linalg.norm(held - previous, axis=1).max())
        previous, previous_skinned = held, skinned
    assert fastest_held < 1.25 * fastest_skinned, (fastest_held, fastest_skinned)


def test_skin_weighted_off_the_limb_is_not_held():
    """limb_weight 0 (skin of the thorax beside the arm) is never moved."""
    points, tris, indices, weights = arm_tube()
    hold = klimb.LimbHold(points, tris, np.zeros(3), np.array([0.0, -UPPER, 0.0]), np.zeros(len(points)))
    assert hold.rows.size == 0
    skinned = skin_prepared_lbs(prepare_lbs(points, indices, weights), elbow_transforms(130.0))
    assert hold.apply(skinned, np.eye(4)) is skinned


def test_height_field_matches_trimesh_ray_casting():
    """The sample-restricted ray casting gives trimesh's nearest hits (its generic ray caster is
    the oracle) on a bumpy, bent tube, where rays meet several layers."""
    import trimesh

    points, tris, _, _ = arm_tube(rings_per_cm=0.7, sections=20)
    rng = np.random.default_rng(11)
    points = points * (1.0 + 0.15 * rng.random((len(points), 1)) * np.array([[1.0, 0.0, 1.0]]))
    bend = points[:, 1] < -UPPER
    points[bend, 2] += 0.3 * (points[bend, 1] + UPPER) ** 2 / 10.0  # the forearm curls off the axis
    field = klimb.LimbHeightField(points, tris, np.zeros(3), np.array([0.0, -UPPER, 0.0]))
    s = np.linspace(0.0, klimb.S_MAX, klimb.S_SAMPLES)
    theta = np.linspace(-np.pi, np.pi, klimb.THETA_SAMPLES, endpoint=False)
    S, TH = np.meshgrid(s, theta, indexing="ij")
    origins = field.start + np.outer(S.ravel() * field.length, field.axis)
    directions = np.outer(np.cos(TH.ravel()), field.u) + np.outer(np.sin(TH.ravel()), field.v)
    hits, ray, _ = trimesh.Trimesh(points, tris, process=False).ray.intersects_location(
        origins, directions, multiple_hits=True)
    expected = np.full(len(origins), np.nan)
    np.fmin.at(expected, ray, np.linalg.norm(hits - origins[ray], axis=1))
    expected = expected.reshape(field.radius.shape)
    hit = np.isfinite(expected)
    assert hit.mean() > 0.8
    np.testing.assert_allclose(field.radius[hit], expected[hit], rtol=0, atol=1e-9)
