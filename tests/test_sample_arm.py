"""The built-in sample arm's data (usdarm.sample_arm): skin, skeleton, muscles, animation.

Self-contained: the muscle fields are re-implemented here (Wyvill, summed, T = 0.5, sizes are
iso-surface sizes as in docs/CONTRACTS.md) so the data is checked independently of the kernels.
"""

from __future__ import annotations

import hashlib
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import pyvista as pv
import trimesh
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from skimage.measure import marching_cubes

from usdarm.kernels import rotations as krotations
from usdarm.sample_arm import motion as sample_motion
from usdarm.sample_arm import muscles as sample_muscles
from usdarm.sample_arm import skeleton as sample_skeleton
from usdarm.sample_arm import skin as sample_skin

ROLE = {r: i for i, r in enumerate(sample_skeleton.JOINT_ROLES)}


# ------------------------------------------------------------------------------ fixtures


@pytest.fixture(scope="module")
def skin():
    return sample_skin.skin_mesh()


@pytest.fixture(scope="module")
def skin_trimesh(skin):
    points, _, indices = skin
    return trimesh.Trimesh(points, indices.reshape(-1, 3), process=False)


@pytest.fixture(scope="module")
def inside(skin, skin_trimesh):
    """inside(points (n, 3)) -> (n,) bool: points enclosed by the skin.

    VTK's enclosed-points test (an OBB tree, fast); trimesh's ray-based ``contains`` (slow here)
    must agree with it on a subset of every call.
    """
    points, counts, indices = skin
    surface = pv.PolyData(points, np.column_stack([counts, indices.reshape(-1, 3)]).ravel())

    def test(x):
        x = np.asarray(x, dtype=np.float64).reshape(-1, 3)
        cloud = pv.PolyData(x)
        if hasattr(cloud, "select_interior_points"):  # pyvista >= 0.47
            sel = cloud.select_interior_points(surface, method="cell_locator", check_surface=False)
            result = np.asarray(sel.point_data["selected_points"]).astype(bool)
        else:
            sel = cloud.select_enclosed_points(surface, check_surface=False)
            result = np.asarray(sel.point_data["SelectedPoints"]).astype(bool)
        pick = np.linspace(0, len(x) - 1, min(len(x), 60)).astype(int)
        assert np.array_equal(skin_trimesh.contains(x[pick]), result[pick])
        return result

    return test


# ------------------------------------------------------------------------------ field helpers


def _wyvill(s):
    u = np.clip(s, 0.0, 1.0) ** 2
    return 1.0 - 4.0 / 9.0 * u**3 + 17.0 / 9.0 * u**2 - 22.0 / 9.0 * u


def _segment_distance(x, a, b):
    ab = b - a
    t = np.clip((x - a) @ ab / (ab @ ab), 0.0, 1.0)
    return np.linalg.norm(x - a - t[:, None] * ab, axis=1)


def _triangle_distance(x, a, b, c):
    """Distance from points x (n, 3) to triangle abc: projection inside, else the nearest edge."""
    n = np.cross(b - a, c - a)
    n = n / np.linalg.norm(n)
    h = (x - a) @ n
    p = x - h[:, None] * n
    inside = np.ones(len(x), dtype=bool)
    for u, v in ((a, b), (b, c), (c, a)):
        inside &= np.cross(v - u, p - u) @ n >= 0.0
    edges = np.min([_segment_distance(x, u, v) for u, v in ((a, b), (b, c), (c, a))], axis=0)
    return np.where(inside, np.abs(h), edges)


def _ellipsoid(m):
    o, i = m.spec.origin_point, m.spec.insertion_point
    a = (i - o) / np.linalg.norm(i - o)
    b = m.spec.b_direction - (m.spec.b_direction @ a) * a
    b = b / np.linalg.norm(b)
    return o + m.spec.center_fraction * (i - o), np.stack([a, b, np.cross(a, b)]), np.asarray(m.spec.axes)


def _field(m, x):
    """Summed Wyvill field of a sample muscle at points x (n, 3); surface f = 0.5 (s_T = 0.5)."""
    x = np.asarray(x, dtype=np.float64).reshape(-1, 3)
    if m.spec.kind == "point":
        center, frame, axes = _ellipsoid(m)
        return _wyvill(0.5 * np.linalg.norm((x - center) @ frame.T / axes, axis=1))
    f = np.zeros(len(x))
    p, r = m.spec.points, m.spec.radii
    if m.spec.kind == "segment":
        for j in range(len(r)):
            f += _wyvill(0.5 * _segment_distance(x, p[j], p[j + 1]) / r[j])
    elif m.spec.vertex_radii is not None:  # a smooth sheet: the kernels' union of shells
        from usdarm.muscle_spec import shape_of

        f = shape_of(m.spec).field(x)
    else:
        for k, (i0, i1, i2) in enumerate(m.spec.triangles):
            f += _wyvill(0.5 * _triangle_distance(x, p[i0], p[i1], p[i2]) / r[k])
    return f


def _sizes(m):
    """A chain's or sheet's iso radii: per segment, per triangle, or a smooth sheet's per vertex."""
    return m.spec.vertex_radii if m.spec.vertex_radii is not None else m.spec.radii


def _iso_surface(m, h=0.4):
    """(vertices, outward unit normals) of the muscle's true iso-surface f = T (marching cubes)."""
    if m.spec.kind == "point":
        center, frame, axes = _ellipsoid(m)
        half = np.sqrt(((frame * axes[:, None]) ** 2).sum(0))
        lo, hi = center - half, center + half
    else:
        r = 2.0 * np.max(_sizes(m))
        lo, hi = m.spec.points.min(0) - r, m.spec.points.max(0) + r
    lo, hi = lo - 2 * h, hi + 2 * h
    axes = [np.arange(lo[k], hi[k] + h, h) for k in range(3)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1)
    values = _field(m, grid.reshape(-1, 3)).reshape(grid.shape[:3])
    verts, _, normals, _ = marching_cubes(values, m.spec.threshold, spacing=(h, h, h))
    normals = -normals / np.linalg.norm(normals, axis=1, keepdims=True)  # field decreases outward
    return verts + lo, normals


def _arm_coordinate(x):
    """Distance (cm) down the bind arm from GH."""
    return (np.asarray(x) - sample_skeleton.bind_positions()[ROLE["GH"]]) @ sample_skeleton.ARM_DISTAL


# ------------------------------------------------------------------------------ skin


def test_skin_is_a_closed_oriented_manifold_of_genus_zero(skin):
    points, counts, indices = skin
    assert points.dtype == np.float64 and points.shape[1] == 3
    assert np.all(counts == 3) and indices.size == 3 * counts.size
    tris = indices.reshape(-1, 3).astype(np.int64)
    assert np.all(tris[:, 0] != tris[:, 1]) and np.all(tris[:, 1] != tris[:, 2]) and np.all(tris[:, 0] != tris[:, 2])
    n = len(points)
    assert np.array_equal(np.unique(tris), np.arange(n)), "unused or missing points"
    # every directed edge once, and its reverse once: closed and consistently oriented
    directed = np.concatenate([tris[:, [0, 1]], tris[:, [1, 2]], tris[:, [2, 0]]])
    keys = directed[:, 0] * n + directed[:, 1]
    assert np.unique(keys).size == keys.size, "a directed edge is used twice (non-manifold or flipped)"
    assert np.all(np.isin(directed[:, 1] * n + directed[:, 0], keys)), "an edge has no opposite: a hole"
    # vertex-manifold: the faces around each vertex form one fan (one connected link)
    corner_v = tris.reshape(-1)
    nxt = np.roll(tris, -1, axis=1).reshape(-1)
    prv = np.roll(tris, 1, axis=1).reshape(-1)
    node_keys = np.unique(np.concatenate([corner_v * n + nxt, corner_v * n + prv]))
    a = np.searchsorted(node_keys, corner_v * n + nxt)
    b = np.searchsorted(node_keys, corner_v * n + prv)
    graph = coo_matrix((np.ones(a.size), (a, b)), shape=(node_keys.size, node_keys.size))
    ncomp, _ = connected_components(graph, directed=False)
    assert ncomp == n, f"{ncomp - n} vertices have more than one fan of faces"
    # one closed piece of genus 0 (Euler characteristic 2), wound outward
    assert n - keys.size // 2 + len(tris) == 2
    mesh = trimesh.Trimesh(points, tris, process=False)
    assert mesh.is_watertight and mesh.is_winding_consistent
    assert len(mesh.split(only_watertight=False)) == 1
    assert mesh.volume > 0.0


def test_skin_size_and_extent(skin):
    points, _, _ = skin
    assert 10_000 <= len(points) <= 60_000
    assert 20_000 <= len(points) <= 40_000, "the default resolution aims at ~25-35k vertices"
    lo, hi = points.min(0), points.max(0)
    # waist ~103 to a neck stub ~153; fingertips ~77 (the A-pose arm); both shoulders; the left
    # arm on +X, its fingertips ~56 out
    assert 74.0 < lo[1] < 80.0 and 150.0 < hi[1] < 156.0
    assert -26.0 < lo[0] < -20.0 and 52.0 < hi[0] < 60.0
    assert -13.0 < lo[2] < -8.0 and 10.0 < hi[2] < 15.0


def test_skin_resolution_is_the_grid_spacing():
    points, counts, indices = sample_skin.skin_mesh(resolution=0.8)
    mesh = trimesh.Trimesh(points, indices.reshape(-1, 3), process=False)
    assert 10_000 <= len(points) <= 20_000 and mesh.is_watertight and mesh.is_winding_consistent
    assert mesh.euler_number == 2 and mesh.volume > 0.0


def test_skin_is_deterministic(skin):
    points, counts, indices = skin
    again = sample_skin.skin_mesh()
    digest = lambda arrays: hashlib.sha256(b"".join(np.ascontiguousarray(a).tobytes() for a in arrays)).hexdigest()  # noqa: E731
    assert digest((points, counts, indices)) == digest(again)


def test_upper_arm_cross_section(skin):
    """Upper-arm skin radius ~4.5-5 cm, wider front-to-back; elbow narrower; flattened wrist."""
    points = skin[0]
    q = points - sample_skeleton.bind_positions()[ROLE["GH"]]
    s, l, a = q @ sample_skeleton.ARM_DISTAL, q @ sample_skeleton.ARM_LATERAL, q @ sample_skeleton.ANTERIOR

    def section(s0):
        k = (np.abs(s - s0) < 0.3) & (np.abs(l) < 6.5) & (np.abs(a) < 8.0)
        return np.ptp(l[k]), np.ptp(a[k])

    ml, ap = section(18.0)
    assert 4.5 <= np.sqrt(ml * ap) / 2.0 <= 5.2 and ap > ml
    elbow = np.sqrt(np.prod(section(30.0))) / 2.0
    assert elbow < np.sqrt(ml * ap) / 2.0
    wrist_ml, wrist_ap = section(54.0)
    assert wrist_ap > 1.2 * wrist_ml  # thin palm-to-back (ML in this neutral forearm)


def test_arm_does_not_touch_the_torso_below_the_armpit(skin_trimesh):
    """Between the arm and the side of the chest there is air below the axilla."""
    gh = sample_skeleton.bind_positions()[ROLE["GH"]]
    for s in (16.0, 22.0, 28.0):
        y = (gh + s * sample_skeleton.ARM_DISTAL)[1]
        xs = np.linspace(12.0, 45.0, 331)
        line = np.stack([xs, np.full_like(xs, y), np.full_like(xs, gh[2])], 1)
        inside = skin_trimesh.contains(line)
        # inside (torso), then outside (the gap), then inside again (the arm)
        changes = np.flatnonzero(np.diff(inside.astype(int)))
        assert len(changes) >= 2 and not inside[changes[0] + 1], f"no gap at s = {s}"


# ------------------------------------------------------------------------------ skeleton


def test_joint_table_and_bind_transforms():
    assert sample_skeleton.JOINT_ROLES == ["thorax", "SC", "AC", "ST", "GH", "UH", "UR", "RA"]
    for path, parent in zip(sample_skeleton.JOINT_PATHS, sample_skeleton.PARENTS):
        assert (parent < 0) == ("/" not in path)
        if parent >= 0:
            assert path.rsplit("/", 1)[0] == sample_skeleton.JOINT_PATHS[parent]
    bind = sample_skeleton.bind_transforms()
    assert bind.shape == (8, 4, 4)
    rot = bind[:, :3, :3]
    assert np.allclose(rot @ np.swapaxes(rot, 1, 2), np.eye(3), atol=1e-12)
    assert np.allclose(np.linalg.det(rot), 1.0)
    assert np.allclose(bind[:, :3, 3], 0.0) and np.allclose(bind[:, 3, 3], 1.0)
    assert np.allclose(bind[:, 3, :3], sample_skeleton.bind_positions())
    # world = local @ parent world, and the rest pose is the bind pose
    assert np.allclose(sample_motion.world_transforms(sample_skeleton.rest_local_transforms()), bind, atol=1e-12)
    # arm joints: +Y down the bone, +Z anterior, +X medial (in the frontal plane); the palm (RA
    # local +X) faces medially, toward the thigh, tilted down with the A-pose
    gh, uh, ra = ROLE["GH"], ROLE["UH"], ROLE["RA"]
    p = sample_skeleton.bind_positions()
    for j, child in ((gh, uh), (uh, ra)):
        d = (p[child] - p[j]) / np.linalg.norm(p[child] - p[j])
        assert np.allclose(bind[j, 1, :3], d)
        assert np.allclose(bind[j, 2, :3], [0.0, 0.0, 1.0])
    assert np.allclose(bind[ra, 0, :3], -sample_skeleton.ARM_LATERAL) and bind[ra, 0, 0] < -0.85


def test_bind_pose_anatomy():
    p = sample_skeleton.bind_positions()
    # sternal notch ~143: the SC joints sit beside it; the shoulder a little below the acromion
    assert 140.0 < p[ROLE["SC"], 1] < 145.0 and p[ROLE["SC"], 2] > 3.0
    assert p[ROLE["AC"], 1] > p[ROLE["GH"], 1] and p[ROLE["AC"], 0] < p[ROLE["GH"], 0]
    assert p[ROLE["ST"], 2] < p[ROLE["GH"], 2] - 3.0, "ST sits on the scapula, behind the shoulder"
    # A-pose: the arm abducted 25-35 deg, elbow straight
    d = (p[ROLE["UH"]] - p[ROLE["GH"]]) / np.linalg.norm(p[ROLE["UH"]] - p[ROLE["GH"]])
    abduction = np.degrees(np.arctan2(d[0], -d[1]))
    assert 25.0 <= abduction <= 35.0 and abs(d[2]) < 1e-12
    e = (p[ROLE["RA"]] - p[ROLE["UH"]]) / np.linalg.norm(p[ROLE["RA"]] - p[ROLE["UH"]])
    assert np.allclose(d, e)


def test_bone_lengths_are_plausible():
    lengths = sample_skeleton.bone_lengths()
    assert 28.0 <= lengths["GH"] <= 32.0  # humerus
    assert 23.0 <= lengths["UH"] + lengths["UR"] <= 27.0  # forearm (elbow to wrist)
    assert 1.5 <= lengths["UH"] <= 4.0  # the pronation joint just below the elbow
    assert 13.0 <= lengths["SC"] <= 18.0  # clavicle
    assert 15.0 <= lengths["thorax"] <= 25.0
    assert 16.0 <= lengths["hand"] <= 21.0


def test_joints_lie_inside_the_skin(skin_trimesh):
    p = sample_skeleton.bind_positions()
    assert np.all(skin_trimesh.contains(p))
    depth = trimesh.proximity.signed_distance(skin_trimesh, p)  # > 0 inside
    assert np.all(depth[1:] > 0.8), dict(zip(sample_skeleton.JOINT_ROLES, np.round(depth, 2)))


# ------------------------------------------------------------------------------ animation


def test_frame_zero_is_the_bind_pose():
    assert np.array_equal(sample_motion.local_transforms_at(0), sample_skeleton.rest_local_transforms())
    times, rotations, translations = sample_motion.animation()
    assert times.shape == (49,) and times[0] == 0.0 and times[-1] == 48.0 and sample_motion.FPS == 24.0
    assert rotations.shape == (49, 8, 4) and translations.shape == (49, 8, 3)
    assert np.allclose(np.linalg.norm(rotations, axis=-1), 1.0)
    rest = sample_skeleton.rest_local_transforms()
    assert np.allclose(krotations.quat_to_matrix(rotations[0]), rest[:, :3, :3], atol=1e-12)
    assert np.allclose(translations, rest[None, :, 3, :3])
    for f in (7, 24, 31, 48):
        local = sample_motion.local_transforms_at(f)
        assert np.allclose(krotations.quat_to_matrix(rotations[f]), local[:, :3, :3], atol=1e-12)
        assert np.allclose(translations[f], local[:, 3, :3])


def _arm_directions(frame):
    world = sample_motion.world_transforms(sample_motion.local_transforms_at(frame))
    p = world[:, 3, :3]
    upper = p[ROLE["UH"]] - p[ROLE["GH"]]
    fore = p[ROLE["RA"]] - p[ROLE["UH"]]
    return upper / np.linalg.norm(upper), fore / np.linalg.norm(fore), world


def test_full_flexion_frame_bends_the_elbow_130_degrees_forward():
    upper, fore, world = _arm_directions(sample_motion.FULL_FLEXION_FRAME)
    assert np.degrees(np.arccos(np.clip(upper @ fore, -1, 1))) == pytest.approx(130.0, abs=0.01)
    assert fore[2] > 0.7 and fore[1] > 0.5, "the forearm goes forward and up"
    assert np.allclose(upper, sample_skeleton.ARM_DISTAL), "the shoulder does not move while the elbow flexes"
    angles = sample_motion.joint_angles_at(sample_motion.FULL_FLEXION_FRAME)
    assert angles["elbow_flexion"] == pytest.approx(130.0) and 60.0 <= angles["pronation"] <= 80.0
    # pronation turns the palm (RA local +X, medial at bind) to face down in this pose
    assert world[ROLE["RA"], 0, 1] < -0.6


def test_full_abduction_frame_raises_the_arm_above_horizontal():
    """103 degrees from hanging (13 above horizontal), 73 from the A-pose bind."""
    upper, fore, world = _arm_directions(sample_motion.FULL_ABDUCTION_FRAME)
    bind_dir = sample_skeleton.ARM_DISTAL
    assert np.degrees(np.arccos(np.clip(upper @ bind_dir, -1, 1))) == pytest.approx(73.0, abs=0.5)
    assert np.degrees(np.arccos(np.clip(-upper[1], -1, 1))) == pytest.approx(103.0, abs=0.5)
    assert abs(upper[2]) < 1e-9, "abduction stays in the frontal plane"
    assert upper[0] > 0.9, "the arm points out to the left side"
    assert np.allclose(upper, fore), "the elbow is straight again"
    angles = sample_motion.joint_angles_at(sample_motion.FULL_ABDUCTION_FRAME)
    scapulothoracic = angles["sc_elevation"] + angles["st_upward_rotation"]
    # scapulohumeral rhythm 2:1
    assert angles["gh_abduction"] == pytest.approx(2.0 * scapulothoracic)
    assert world[ROLE["AC"], 3, 1] > sample_skeleton.bind_positions()[ROLE["AC"], 1] + 1.0, "the clavicle elevates"


def test_animation_eases_in_and_out():
    flex = [sample_motion.joint_angles_at(f)["elbow_flexion"] for f in np.arange(0.0, 48.01, 0.5)]
    assert np.all(np.diff(flex[:49]) >= 0) and np.all(np.diff(flex[48:]) <= 0)
    assert flex[1] - flex[0] < 0.2 and flex[48] - flex[47] < 0.2  # slow at the ends
    abd = [sample_motion.joint_angles_at(f)["gh_abduction"] for f in (0, 12, 24, 25, 36, 47.5, 48, 60)]
    assert abd[:3] == [0.0, 0.0, 0.0] and abd[-2] == abd[-1] == sample_motion.GH_ABDUCTION_DEG


def test_quaternions_mean_what_gf_means():
    Gf = pytest.importorskip("pxr.Gf")
    _, rotations, translations = sample_motion.animation()
    for f in (0, 13, 24, 40):
        local = sample_motion.local_transforms_at(f)
        for j in range(len(sample_skeleton.JOINTS)):
            w, x, y, z = rotations[f, j]
            m = Gf.Matrix4d()
            m.SetRotate(Gf.Quatd(w, Gf.Vec3d(x, y, z)))
            m.SetTranslateOnly(Gf.Vec3d(*translations[f, j]))
            assert np.allclose(np.array(m), local[j], atol=1e-9)


# ------------------------------------------------------------------------------ muscles

EXPECTED_ATTACHMENTS = {
    "bicepsBrachii": ("point", "ST", "UR"),
    "tricepsBrachii": ("point", "ST", "UH"),
    "brachialis": ("segment", "GH", "UH"),
    "brachioradialis": ("segment", "GH", "UR"),
    "deltoid": ("triangle", "AC", "GH"),
    "pectoralisMajor": ("triangle", "thorax", "GH"),
    "trapezius": ("triangle", "thorax", "AC"),
}
# true volumes inside the iso-surface (cm^3): adult, Holzbaur et al. 2007 where given (deltoid
# about 15% of the seven); a smooth sheet's is its paper formula's 2 A r plus its rim
EXPECTED_VOLUMES = {
    "bicepsBrachii": (130, 150),
    "tricepsBrachii": (350, 390),
    "brachialis": (80, 120),
    "brachioradialis": (50, 75),
    "deltoid": (200, 250),
    "pectoralisMajor": (280, 360),
    "trapezius": (160, 220),
}


def test_muscle_specs():
    assert [m.name for m in sample_muscles.MUSCLES] == list(EXPECTED_ATTACHMENTS)
    for m in sample_muscles.MUSCLES:
        kind, origin, insertion = EXPECTED_ATTACHMENTS[m.name]
        assert (m.spec.kind, m.origin_role, m.insertion_role) == (kind, origin, insertion)
        assert m.spec.origin_joint == sample_skeleton.JOINT_PATHS[ROLE[origin]]
        assert m.spec.insertion_joint == sample_skeleton.JOINT_PATHS[ROLE[insertion]]
        assert m.spec.field_function == "wyvill" and m.spec.threshold == 0.5
        assert m.spec.origin_point.shape == m.spec.insertion_point.shape == (3,)
        if kind == "point":
            a = m.spec.insertion_point - m.spec.origin_point
            assert abs(m.spec.b_direction @ a) < 1e-9 * np.linalg.norm(a)
            assert 0.0 < m.spec.center_fraction < 1.0 and np.all(m.spec.axes > 0)
            continue
        assert np.all(m.spec.radii > 0) and np.all(np.diff(m.t) >= 0) if kind == "segment" else True
        assert m.t.shape == (len(m.spec.points),) and m.t.min() == 0.0 and m.t.max() == 1.0
        if kind == "segment":
            assert len(m.spec.radii) == len(m.spec.points) - 1
            assert np.array_equal(m.spec.points[0], m.spec.origin_point)
            assert np.array_equal(m.spec.points[-1], m.spec.insertion_point)
        else:
            tris = m.spec.triangles
            # smooth sheets: one radius per vertex, thinner on the origin and insertion rows
            assert 10 <= len(tris) <= 40 and m.spec.radii is None
            assert m.spec.vertex_radii.shape == (len(m.spec.points),) and np.all(m.spec.vertex_radii > 0)
            ends = (m.t == 0.0) | (m.t == 1.0)
            assert m.spec.vertex_radii[ends].max() < m.spec.vertex_radii[~ends].min()
            assert tris.min() == 0 and tris.max() == len(m.spec.points) - 1
            corners = m.spec.points[tris]
            areas = 0.5 * np.linalg.norm(np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]), axis=1)
            assert areas.min() > 0.5
            # a coherent sheet: neighbouring triangles face the same way (each inner edge used
            # once in each direction)
            directed = np.concatenate([tris[:, [0, 1]], tris[:, [1, 2]], tris[:, [2, 0]]])
            assert len({tuple(e) for e in directed}) == len(directed)


def test_sheet_normals_face_the_skin(skin_trimesh):
    """Triangles of every sheet are wound counter-clockwise seen from outside: their normals point
    to the skin over them (the sign of a skin vertex's normal offset means the same everywhere)."""
    from scipy.spatial import cKDTree

    tree = cKDTree(skin_trimesh.vertices)
    for m in sample_muscles.MUSCLES:
        if m.spec.kind != "triangle":
            continue
        c = m.spec.points[m.spec.triangles]
        n = np.cross(c[:, 1] - c[:, 0], c[:, 2] - c[:, 0])
        _, nearest = tree.query(c.mean(axis=1))
        toward = skin_trimesh.vertices[nearest] - c.mean(axis=1)
        assert np.all(np.einsum("ij,ij->i", n, toward) > 0.0), m.name


def test_muscle_volumes_are_adult():
    from usdarm.kernels import muscles as km
    from usdarm.kernels import polygonize as kpolygonize

    true = {}
    for m in sample_muscles.MUSCLES:
        if m.spec.kind == "point":
            v = 4.0 / 3.0 * np.pi * np.prod(m.spec.axes)
            shape = km.EllipsoidShape(center=m.spec.origin_point, frame=np.eye(3), axes=m.spec.axes)
        elif m.spec.kind == "segment":
            v = np.pi * np.sum(m.spec.radii ** 2 * np.linalg.norm(np.diff(m.spec.points, axis=0), axis=1))
            shape = km.ChainShape(points=m.spec.points, radii=m.spec.radii)
        else:
            c = m.spec.points[m.spec.triangles]
            r = m.spec.vertex_radii[m.spec.triangles].mean(axis=1)
            v = np.sum(np.linalg.norm(np.cross(c[:, 1] - c[:, 0], c[:, 2] - c[:, 0]), axis=1) * r)
            shape = km.TriangleMeshShape(points=m.spec.points, triangles=m.spec.triangles,
                                         vertex_radii=m.spec.vertex_radii)
        assert v == pytest.approx(m.approx_volume)  # the paper's formula, as documented
        true[m.name] = kpolygonize.true_volume(shape, 64)
        lo, hi = EXPECTED_VOLUMES[m.name]
        assert lo <= true[m.name] <= hi, (m.name, true[m.name])
    assert 0.13 <= true["deltoid"] / sum(true.values()) <= 0.17


def _nominal_surface_samples(m):
    """The brief's sampling: (points, outward normals) on the ellipsoid, at distance r around the
    chain's segments and on both sides of the sheet's triangles (their nominal surfaces)."""
    rng = np.random.default_rng(0)
    if m.spec.kind == "point":
        center, frame, axes = _ellipsoid(m)
        d = rng.normal(size=(3000, 3))
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        local = d * axes
        grad = local / axes**2
        return center + local @ frame, (grad / np.linalg.norm(grad, axis=1, keepdims=True)) @ frame
    pts, nrm = [], []
    p, r = m.spec.points, m.spec.radii
    if m.spec.kind == "segment":
        for j in range(len(r)):
            axis = p[j + 1] - p[j]
            u = np.cross(axis, [0.3, 0.5, 0.8])
            u /= np.linalg.norm(u)
            v = np.cross(axis / np.linalg.norm(axis), u)
            for t in np.linspace(0.0, 1.0, 12):
                for phi in np.linspace(0, 2 * np.pi, 24, endpoint=False):
                    n = np.cos(phi) * u + np.sin(phi) * v
                    pts.append(p[j] + t * axis + r[j] * n)
                    nrm.append(n)
        return np.array(pts), np.array(nrm)
    from usdarm.kernels.primitives import shell_heights

    heights = shell_heights(p, m.spec.triangles)
    for k, (i0, i1, i2) in enumerate(m.spec.triangles):
        n = np.cross(p[i1] - p[i0], p[i2] - p[i0])
        n /= np.linalg.norm(n)
        for w in rng.dirichlet([1, 1, 1], 30):
            q = w @ p[[i0, i1, i2]]
            rk = r[k] if m.spec.vertex_radii is None else w @ m.spec.vertex_radii[[i0, i1, i2]]
            if m.spec.vertex_radii is not None:  # a smooth sheet's curved patch (primitives.py)
                la, lb, lc = w
                q = q + 4.0 * (heights[k, 0] * la * lb + heights[k, 1] * lb * lc + heights[k, 2] * lc * la) * n
            pts += [q + rk * n, q - rk * n]
            nrm += [n, -n]
    return np.array(pts), np.array(nrm)


def test_every_muscle_lies_inside_the_skin_nominal_surfaces(inside):
    """The brief's check: sampled nominal surfaces, pushed 3 mm outward, are inside the skin
    (a smooth sheet's nominal surface is its iso-surface: 1.5 mm, as the iso-surface test)."""
    for m in sample_muscles.MUSCLES:
        pts, nrm = _nominal_surface_samples(m)
        clearance = 0.15 if m.spec.vertex_radii is not None else 0.3
        inside_ = inside(pts + clearance * nrm)
        assert inside_.all(), f"{m.name}: {np.count_nonzero(~inside_)} samples within {clearance} cm of the skin"


def test_every_muscle_true_iso_surface_lies_inside_the_skin(inside):
    """The real surface f = T of the summed fields (chains and sheets bulge past r where their
    primitives meet) clears the skin: by 3 mm (ellipsoids, chains) and 1.5 mm (sheets)."""
    for m in sample_muscles.MUSCLES:
        verts, normals = _iso_surface(m)
        clearance = 0.15 if m.spec.kind == "triangle" else 0.3
        inside_ = inside(verts + clearance * normals)
        assert inside_.all(), f"{m.name}: {np.count_nonzero(~inside_)} iso points closer than {clearance} cm"


def test_muscles_do_not_run_through_the_long_bones():
    """The humerus and forearm axes (away from the muscles' own attachments) stay outside every
    muscle, with the bone's radius to spare for the humeral shaft."""
    p = sample_skeleton.bind_positions()
    t = np.linspace(0.0, 1.0, 200)[:, None]
    shaft = p[ROLE["GH"]] + 3.0 * sample_skeleton.ARM_DISTAL + t * (p[ROLE["UH"]] - p[ROLE["GH"]] - 4.0 * sample_skeleton.ARM_DISTAL)
    forearm = p[ROLE["UH"]] + t * (p[ROLE["RA"]] - p[ROLE["UH"]])
    for m in sample_muscles.MUSCLES:
        attach = [m.spec.origin_point, m.spec.insertion_point]
        if m.spec.kind != "point":
            attach += list(m.spec.points[(m.t == 0.0) | (m.t == 1.0)])
        for axis, radius in ((shaft, 0.8), (forearm, 0.0)):
            far = np.min([np.linalg.norm(axis - a, axis=1) for a in attach], axis=0) > 3.0
            samples = axis[far]
            if radius > 0:  # a ring of the bone's surface around the axis
                ring = [np.cos(f) * sample_skeleton.ARM_LATERAL + np.sin(f) * sample_skeleton.ANTERIOR for f in np.linspace(0, 2 * np.pi, 12)]
                samples = np.concatenate([samples + radius * r for r in ring])
            assert np.all(_field(m, samples) < m.spec.threshold), m.name


def test_alpha_binds_the_skin_over_the_arm_muscles(skin):
    """At ALPHA the skin over the biceps and triceps binds to them; nothing is inside a muscle."""
    points = skin[0]
    assert 0.0 < sample_muscles.ALPHA < 0.5 and 0.0 <= sample_muscles.BLEND_BAND <= sample_muscles.ALPHA
    s = _arm_coordinate(points)
    near = (s > 5.0) & (s < 30.0)
    fields = np.stack([_field(m, points[near]) for m in sample_muscles.MUSCLES], 1)
    assert fields.max() < 0.5, "a skin vertex lies inside a muscle"
    best = np.array([m.name for m in sample_muscles.MUSCLES])[fields.argmax(1)]
    bound = fields.max(1) > sample_muscles.ALPHA
    assert np.count_nonzero(bound & (best == "bicepsBrachii")) > 200
    assert np.count_nonzero(bound & (best == "tricepsBrachii")) > 500


# ------------------------------------------------------------------------------ binding


def _face_joints(points, tris, delta):
    """The paper's binding: argmin over joints of min(|fc - v|, |fc - c(v)|, |fc - l(v)| + delta)."""
    p = sample_skeleton.bind_positions()
    fc = points[tris].mean(axis=1)
    d = np.full((len(fc), len(p)), np.inf)
    for j in range(len(p)):
        d[:, j] = np.linalg.norm(fc - p[j], axis=1)
        for c in np.flatnonzero(sample_skeleton.PARENTS == j):
            d[:, j] = np.minimum(d[:, j], np.linalg.norm(fc - p[c], axis=1))
            d[:, j] = np.minimum(d[:, j], _segment_distance(fc, p[j], p[c]) + delta[j])
    return len(p) - 1 - np.argmin(d[:, ::-1], axis=1)  # ties to the deeper joint


def test_binding_offsets_keep_the_torso_on_the_thorax(skin):
    points, _, indices = skin
    tris = indices.reshape(-1, 3)
    delta = sample_skeleton.binding_offsets()
    assert delta.shape == (8,) and delta[ROLE["thorax"]] == sample_skeleton.BINDING_OFFSETS["thorax"]
    fc = points[tris].mean(axis=1)
    joint = _face_joints(points, tris, delta)
    s = _arm_coordinate(fc)
    q = fc - sample_skeleton.bind_positions()[ROLE["GH"]]
    off_axis = np.linalg.norm(q - s[:, None] * sample_skeleton.ARM_DISTAL, axis=1)
    # the side of the chest and the waist below the armpit, and the whole right half
    torso = ((np.abs(fc[:, 0]) < 15.0) & (fc[:, 1] < 128.0)) | (fc[:, 0] < -5.0)
    assert np.all(joint[torso] == ROLE["thorax"]), np.bincount(joint[torso], minlength=8)
    # the arm from 12 cm below the shoulder joint down binds to GH, UH, UR or RA
    arm = (s > 12.0) & (off_axis < 5.5)
    assert np.count_nonzero(arm) > 10_000 and np.all(joint[arm] >= ROLE["GH"])
    # without the offsets the underarm skin would bind to the humerus (the paper's example)
    plain = _face_joints(points, tris, np.zeros(8))
    assert np.count_nonzero(plain[torso] >= ROLE["GH"]) > 500


def test_data_modules_do_not_import_pxr():
    """The sample's data modules are pure numpy: only sample_arm.stage authors USD. The package's
    own __init__ registers the USD schema, so a bare stand-in package is used here."""
    package = Path(sample_skeleton.__file__).parents[1]
    code = (
        "import sys, types\n"
        f"pkg = types.ModuleType('usdarm'); pkg.__path__ = [{str(package)!r}]; sys.modules['usdarm'] = pkg\n"
        "from usdarm.sample_arm import motion, muscles, skeleton, skin\n"
        "muscles.MUSCLES; motion.animation(); skeleton.bind_transforms()\n"
        "assert 'pxr' not in sys.modules, 'pxr was imported'\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)
