"""kernels.contact_skin: exact at rest and under rigid motion; a folded tube's penetration shrinks."""

import numpy as np
import trimesh

from usdarm.kernels import contact_skin as kcontact
from usdarm.kernels import meshes as kmeshes


def _tube():
    """A closed capped tube along x (-4..4, radius 1) split at x = 0 into joints 0 and 1."""
    tube = trimesh.creation.cylinder(radius=1.0, height=8.0, sections=32)
    tube = tube.subdivide_to_size(0.35)
    points = np.array(tube.vertices)[:, [2, 1, 0]]  # axis z -> x
    faces = np.array(tube.faces)[:, [0, 2, 1]]  # the swap mirrors: keep the outward winding
    counts = np.full(len(faces), 3)
    edges = kmeshes.unique_edges(counts, faces.reshape(-1))
    dominant = (points[:, 0] > 0).astype(np.int64)
    return points, faces, edges, dominant


def _rotation_z(degrees, about):
    a = np.radians(degrees)
    m = np.eye(4)
    m[:2, :2] = [[np.cos(a), np.sin(a)], [-np.sin(a), np.cos(a)]]  # row-vector convention
    m[3, :3] = about - about @ m[:3, :3]
    return m


def _skin(points, dominant, transforms):
    return np.einsum("ni,nij->nj", np.c_[points, np.ones(len(points))], transforms[dominant])[:, :3]


def test_rest_and_rigid_motion_are_exact():
    points, faces, edges, dominant = _tube()
    contact = kcontact.ContactSkin(points, faces, edges, dominant, np.ones(len(points), bool), spacing=0.25, gap=0.05)
    rest = points.copy()
    assert np.array_equal(contact.apply(rest, np.repeat(np.eye(4)[None], 2, axis=0)), points)
    rigid = _rotation_z(37.0, np.array([1.0, 2.0, 0.0]))
    rigid[3, :3] += [0.3, -2.0, 5.0]
    moved = _skin(points, dominant, np.stack([rigid, rigid]))
    assert np.array_equal(contact.apply(moved.copy(), np.stack([rigid, rigid])), moved)


def test_a_folded_tube_comes_out_of_the_other_part():
    points, faces, edges, dominant = _tube()
    contact = kcontact.ContactSkin(points, faces, edges, dominant, np.ones(len(points), bool), spacing=0.25, gap=0.05)
    transforms = np.stack([np.eye(4), _rotation_z(140.0, np.zeros(3))])  # x > 0 folds back over x < 0
    folded = _skin(points, dominant, transforms)

    def inside_other(p):
        """Per vertex of part 1, its rest-frame depth inside part 0's solid (> 0 inside)."""
        y = p[dominant == 1]
        rest_distance = np.hypot(y[:, 1], y[:, 2])  # part 0's solid: |(y, z)| < 1, x < 0
        return np.where(y[:, 0] < -0.2, 1.0 - rest_distance, 0.0)

    before = inside_other(folded)
    assert before.max() > 0.5
    resolved = contact.apply(folded.copy(), transforms)
    assert np.isfinite(resolved).all()
    after = inside_other(resolved)
    # the contact surface lies halfway into both rest solids, so some depth stays; the skinned
    # fold (0.34 mean, 0.96 deepest) comes about halfway out
    assert after[after > 0].mean() < 0.5 * before[before > 0].mean()
    assert after.max() < 0.75 * before.max()
