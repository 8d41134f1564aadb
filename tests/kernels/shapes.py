"""Test muscles and motions shared by the kernel tests: the design's ellipsoid, chain and sheet."""

import numpy as np
import trimesh

from usdarm.kernels.meshes import closed_mesh_volume, is_closed_manifold
from usdarm.kernels.muscles import ChainShape, EllipsoidShape, TriangleMeshShape, deform_muscle

#: resolutions used by the tests (modest, for speed; test_volume_hold.py's script uses 120)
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
    """The design's test muscles (docs/DESIGN.md §3), each with origin and insertion:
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


def assert_closed_manifold(verts, faces):
    """Every edge in two faces of opposite winding, one fan per vertex, facing outward."""
    check = is_closed_manifold(np.full(len(faces), 3), faces.reshape(-1))
    assert check.ok, check.reason
    assert trimesh.Trimesh(verts, faces, process=False).is_watertight
    assert closed_mesh_volume(verts, faces) > 0.0


def turned(degrees, pivot):
    """Skinning transform turning about z through ``pivot`` (row vectors)."""
    angle = np.radians(degrees)
    turn = np.array([[np.cos(angle), np.sin(angle), 0], [-np.sin(angle), np.cos(angle), 0], [0, 0, 1]])
    m = np.eye(4)
    m[:3, :3] = turn
    m[3, :3] = pivot - pivot @ turn
    return m


def folding_muscles():
    """(rest, deformed by the paper's rule) pairs whose previews fold: a 3-segment chain flexed
    130 degrees about its middle, and a 2x2-quad sheet whose insertion edge turns 100 degrees."""
    muscles = design_muscles()
    chain, o, i = muscles["chain"]
    sheet, so, si = muscles["sheet"]
    return {
        "chain": (chain, deform_muscle(chain, o, i, np.eye(4), turned(130, np.array([1.5, 0, 0])))),
        "sheet": (sheet, deform_muscle(sheet, so, si, np.eye(4), turned(100, np.array([1.0, 1.0, 0])))),
    }


#: The arm tube's humerus and forearm lengths and its radius (cm).
TUBE_UPPER, TUBE_FORE, TUBE_RADIUS = 30.0, 25.0, 4.5


def arm_tube(rings_per_cm=1.0, sections=32, *, blend_from=0.6, blend_width=0.5):
    """A tube along -y with closed-looking ends (rings from 3 above GH): GH at the origin, UH
    TUBE_UPPER below, a TUBE_FORE-long forearm, radius TUBE_RADIUS (4 at the wrist). Returns
    points, triangles, (n, 2) joint indices and weights (GH, UH), weighted like a rig's: all upper
    arm down to ``blend_from`` of the humerus, then fading to the forearm over ``blend_width``
    humerus lengths (the crease half-weighted to the forearm)."""
    y = -np.linspace(-3.0, TUBE_UPPER + TUBE_FORE, int((TUBE_UPPER + TUBE_FORE + 3.0) * rings_per_cm) + 1)
    angle = np.linspace(0.0, 2.0 * np.pi, sections, endpoint=False)
    radius = np.interp(-y, [0.0, TUBE_UPPER, TUBE_UPPER + TUBE_FORE], [TUBE_RADIUS, TUBE_RADIUS, 4.0])
    points = np.stack([np.outer(radius, np.cos(angle)).ravel(), np.repeat(y, sections),
                       np.outer(radius, np.sin(angle)).ravel()], axis=1)
    idx = np.arange(points.shape[0]).reshape(len(y), sections)
    tris = []
    for i in range(len(y) - 1):
        for j in range(sections):
            a, b, c, d = idx[i, j], idx[i, (j + 1) % sections], idx[i + 1, j], idx[i + 1, (j + 1) % sections]
            tris += [[a, c, b], [b, c, d]]
    s = -points[:, 1] / TUBE_UPPER
    forearm = np.clip((s - blend_from) / blend_width, 0.0, 1.0)
    indices = np.tile([0, 1], (points.shape[0], 1))
    weights = np.stack([1.0 - forearm, forearm], axis=1)
    return points, np.array(tris), indices, weights


def elbow_flexion(degrees):
    """(2, 4, 4) skinning transforms of arm_tube: GH still, the forearm flexed about the elbow's
    x axis (towards +z, the front)."""
    a = -np.radians(degrees)  # about +x, the forearm swings to +z
    rot = np.array([[1.0, 0.0, 0.0], [0.0, np.cos(a), np.sin(a)], [0.0, -np.sin(a), np.cos(a)]])
    elbow = np.array([0.0, -TUBE_UPPER, 0.0])
    m = np.eye(4)
    m[:3, :3] = rot
    m[3, :3] = elbow - elbow @ rot
    return np.stack([np.eye(4), m])
