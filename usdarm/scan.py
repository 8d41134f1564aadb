"""Skins from 3-D scans: point clouds reconstructed, meshes cleaned, an arm skeleton fitted.

``usdarm import-scan`` (import_scan):

* **Read** (read_scan): point clouds from .xyz / .pts / .txt (the first three numbers of each
  line; a leading count line is skipped) and .ply without faces; meshes from .obj, .ply, .stl,
  .off, .glb / .gltf through trimesh with ``process=False`` (scenes are flattened).
* **Reconstruct** (reconstruct_surface), for point clouds: normals from local planes (PCA of the
  k nearest points), oriented consistently by propagation over a minimum spanning tree of the
  neighbour graph (Hoppe et al. 1992) starting outward at an extreme point; then a signed
  distance on a grid, (x - p) . n averaged over the nearest points with Gaussian weights, in a
  band around the points; outside the band the sign comes from connectivity (grid cells connected
  to the grid's border are outside); marching cubes; the largest closed component is kept.
  Measured on points sampled from known meshes (tests/test_scan.py), the two-sided Hausdorff
  distance to the true surface is below 1.5 grid cells (about 1 % of the bounding-box diagonal at
  the default resolution).
* **Clean** (clean_mesh), for meshes: merge coincident vertices, drop degenerate and duplicate
  faces and unused vertices, keep the components that hold the bulk of the area, fill holes,
  make the winding consistent and outward. What could not be closed is reported.
* **Write**: a Mesh with ``subdivisionScheme = "none"``, extent, upAxis and metersPerUnit.
* **Fit and rig** (with landmarks): the humerus and forearm axes through the centroids of the
  skin's cross-sections between the shoulder, elbow and wrist landmarks (bone lengths from the
  skin, as the paper does); the girdle joints (thorax, SC, AC, ST) where the sample has them,
  scaled by the humerus length; joint frames and the sample motion as in the built-in sample;
  then ``usdarm rig``'s template fit on the result (usdarm.fit.writer.rig_stage).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import UsdArmError

log = logging.getLogger("usdarm")

POINT_SUFFIXES = (".xyz", ".pts", ".txt", ".asc", ".csv")
MESH_SUFFIXES = (".obj", ".ply", ".stl", ".off", ".glb", ".gltf")
#: Default reconstruction grid: cells along the longest side, bounded by the point spacing.
DEFAULT_CELLS = 96
MAX_CELLS = 200


@dataclass
class ScanReport:
    source: str
    kind: str  # "points" or "mesh"
    vertices: int
    faces: int
    closed: bool
    notes: list[str] = field(default_factory=list)
    rig_lines: list[str] = field(default_factory=list)

    def lines(self) -> list[str]:
        out = [f"{self.source}: {self.kind} -> skin of {self.vertices} vertices, {self.faces} triangles, "
               f"{'a closed manifold' if self.closed else 'NOT closed'}"]
        out += [f"  {n}" for n in self.notes]
        return out + self.rig_lines


# --------------------------------------------------------------------------- reading


def _read_text_points(path: Path) -> np.ndarray:
    rows = []
    for line in path.read_text(errors="replace").splitlines():
        parts = line.replace(",", " ").split()
        if len(parts) < 3:
            continue
        try:
            rows.append([float(parts[0]), float(parts[1]), float(parts[2])])
        except ValueError:
            continue
    return np.array(rows, dtype=np.float64).reshape(-1, 3)


def read_scan(path: Path) -> tuple[np.ndarray, np.ndarray | None]:
    """(points (n, 3) float64, faces (f, 3) int64 or None for a point cloud)."""
    path = Path(path)
    if not path.exists():
        raise UsdArmError("", "", "does not exist", file=str(path))
    suffix = path.suffix.lower()
    if suffix in POINT_SUFFIXES:
        points = _read_text_points(path)
        faces = None
    elif suffix in MESH_SUFFIXES:
        import trimesh

        try:
            loaded = trimesh.load(str(path), process=False, force=None)
        except Exception as exc:  # trimesh raises many kinds
            raise UsdArmError("", "", f"cannot be read ({type(exc).__name__}: {' '.join(str(exc).split())[:120]})",
                              file=str(path)) from None
        if isinstance(loaded, trimesh.Scene):
            geoms = [g for g in loaded.dump() if hasattr(g, "vertices")] if hasattr(loaded, "dump") else []
            meshes = [g for g in geoms if isinstance(g, trimesh.Trimesh) and len(g.faces)]
            if meshes:
                loaded = trimesh.util.concatenate(meshes)
            elif geoms:
                loaded = trimesh.PointCloud(np.vstack([g.vertices for g in geoms]))
        if isinstance(loaded, trimesh.Trimesh) and len(loaded.faces):
            points, faces = np.asarray(loaded.vertices, dtype=np.float64), np.asarray(loaded.faces, dtype=np.int64)
        elif hasattr(loaded, "vertices"):
            points, faces = np.asarray(loaded.vertices, dtype=np.float64), None
        else:
            raise UsdArmError("", "", "holds no points or faces", file=str(path))
    else:
        raise UsdArmError("", "", f"has extension {suffix or '(none)'!r}; point clouds: {', '.join(POINT_SUFFIXES)}; "
                          f"meshes: {', '.join(MESH_SUFFIXES)}", file=str(path))
    if len(points) < (4 if faces is not None else 50):
        raise UsdArmError("", "", f"holds {len(points)} points; too few for a skin", file=str(path))
    if not np.all(np.isfinite(points)):
        raise UsdArmError("", "", "holds a point that is not finite", file=str(path))
    return points, faces


# --------------------------------------------------------------------------- reconstruction


def estimate_normals(points: np.ndarray, k: int = 16) -> np.ndarray:
    """(n, 3) unit normals, consistently oriented (outward for a closed sampling)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import breadth_first_order, minimum_spanning_tree
    from scipy.spatial import cKDTree

    n = len(points)
    k = min(k, n - 1)
    tree = cKDTree(points)
    _, nbr = tree.query(points, k=k + 1)
    nb = points[nbr]  # (n, k+1, 3)
    centered = nb - nb.mean(axis=1, keepdims=True)
    cov = np.einsum("nki,nkj->nij", centered, centered)
    _, vecs = np.linalg.eigh(cov)
    normals = vecs[:, :, 0]
    # propagation over the MST of the neighbour graph, weights 1 - |n_i . n_j|
    kk = min(8, k)
    rows = np.repeat(np.arange(n), kk)
    cols = nbr[:, 1:kk + 1].reshape(-1)
    w = 1.0 - np.abs((normals[rows] * normals[cols]).sum(axis=1)) + 1e-6
    graph = coo_matrix((w, (rows, cols)), shape=(n, n)).tocsr()
    graph = graph.maximum(graph.T)
    mst = minimum_spanning_tree(graph)
    mst = mst.maximum(mst.T)
    oriented = np.zeros(n, dtype=bool)
    centroid = points.mean(axis=0)
    while not oriented.all():
        free = np.flatnonzero(~oriented)
        seed = free[np.argmax(np.linalg.norm(points[free] - centroid, axis=1))]
        if normals[seed] @ (points[seed] - centroid) < 0:
            normals[seed] = -normals[seed]
        order, pred = breadth_first_order(mst, seed, directed=False, return_predecessors=True)
        for v in order[1:]:
            if normals[v] @ normals[pred[v]] < 0:
                normals[v] = -normals[v]
        oriented[order] = True
    return normals


def reconstruct_surface(points: np.ndarray, *, resolution: int | None = None, normals: np.ndarray | None = None):
    """A closed triangle surface through a point cloud: (verts (v, 3), faces (f, 3) int64, spacing h)."""
    from scipy import ndimage
    from scipy.spatial import cKDTree
    from skimage.measure import marching_cubes

    points = np.unique(np.asarray(points, dtype=np.float64), axis=0)
    tree = cKDTree(points)
    spacing = float(np.median(tree.query(points, k=2)[0][:, 1]))
    lo, hi = points.min(axis=0), points.max(axis=0)
    size = float((hi - lo).max())
    if resolution is None:
        resolution = int(np.clip(size / (1.5 * spacing), 24, DEFAULT_CELLS))
    resolution = int(np.clip(resolution, 8, MAX_CELLS))
    h = size / resolution
    if normals is None:
        normals = estimate_normals(points)
    pad = 4
    origin = lo - pad * h
    dims = np.ceil((hi - lo) / h).astype(int) + 2 * pad + 1
    # band: cells within 2.5 h of a point
    band_radius = max(2.5 * h, 2.0 * spacing)
    idx = np.floor((points - origin) / h).astype(int)
    occupied = np.zeros(dims, dtype=bool)
    occupied[tuple(idx.T)] = True
    reach = int(np.ceil(band_radius / h)) + 1
    band = ndimage.binary_dilation(occupied, iterations=reach)
    nodes = np.argwhere(band)
    x = origin + nodes * h
    kq = min(6, len(points))
    dist, nbr = tree.query(x, k=kq)
    sigma = max(h, spacing)
    weight = np.exp(-(dist / sigma) ** 2) + 1e-12
    signed = (((x[:, None, :] - points[nbr]) * normals[nbr]).sum(axis=2) * weight).sum(axis=1) / weight.sum(axis=1)
    big = 3.0 * h
    values = np.full(dims, big)
    # sign away from the band: regions not connected to the border are inside
    labels, _ = ndimage.label(~band)
    border = set(np.unique(np.concatenate([labels[0].ravel(), labels[-1].ravel(), labels[:, 0].ravel(),
                                           labels[:, -1].ravel(), labels[:, :, 0].ravel(), labels[:, :, -1].ravel()])))
    inside = (~band) & ~np.isin(labels, list(border))
    values[inside] = -big
    values[tuple(nodes.T)] = np.clip(signed, -big, big)
    if values.min() >= 0 or values.max() <= 0:
        raise UsdArmError("", "", "the point cloud does not enclose a volume (no inside found)")
    verts, faces, _, _ = marching_cubes(values, level=0.0, spacing=(h, h, h))
    verts = verts + origin
    faces = faces.astype(np.int64)
    verts, faces = _largest_component(verts, faces)
    from .kernels.meshes import closed_mesh_volume

    if closed_mesh_volume(verts, faces) < 0:
        faces = faces[:, ::-1].copy()
    return verts, faces, h


def _largest_component(verts, faces):
    import trimesh

    mesh = trimesh.Trimesh(verts, faces, process=False)
    mesh.merge_vertices()
    parts = mesh.split(only_watertight=False)
    if len(parts) > 1:
        mesh = max(parts, key=lambda m: abs(m.area))
    mesh.remove_unreferenced_vertices()
    return np.asarray(mesh.vertices, dtype=np.float64), np.asarray(mesh.faces, dtype=np.int64)


def clean_mesh(verts: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """A scanned mesh made a closed, consistently outward manifold where possible: (verts, faces, notes)."""
    import trimesh

    notes = []
    mesh = trimesh.Trimesh(np.asarray(verts, dtype=np.float64), np.asarray(faces, dtype=np.int64), process=False)
    n_v, n_f = len(mesh.vertices), len(mesh.faces)
    mesh.merge_vertices()
    mesh.update_faces(mesh.nondegenerate_faces())
    mesh.update_faces(mesh.unique_faces())
    mesh.remove_unreferenced_vertices()
    parts = mesh.split(only_watertight=False)
    if len(parts) > 1:
        total = sum(p.area for p in parts)
        keep = [p for p in parts if p.area >= 0.01 * total]
        if len(keep) < len(parts):
            notes.append(f"dropped {len(parts) - len(keep)} small pieces (< 1% of the area each)")
        mesh = trimesh.util.concatenate(keep)
    if not mesh.is_watertight:
        trimesh.repair.fix_winding(mesh)
        v, f, filled = fill_holes(np.asarray(mesh.vertices), np.asarray(mesh.faces))
        if filled:
            notes.append(f"filled {filled} holes")
            mesh = trimesh.Trimesh(v, f, process=False)
    trimesh.repair.fix_winding(mesh)
    trimesh.repair.fix_inversion(mesh)
    if (len(mesh.vertices), len(mesh.faces)) != (n_v, n_f):
        notes.append(f"cleaned {n_v} -> {len(mesh.vertices)} vertices, {n_f} -> {len(mesh.faces)} faces")
    if not mesh.is_watertight:
        notes.append("still open after filling holes (a skin with holes binds and bakes, but volumes are approximate)")
    return np.asarray(mesh.vertices, dtype=np.float64), np.asarray(mesh.faces, dtype=np.int64), notes


def fill_holes(verts: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
    """Close every simple boundary loop by a fan from a new vertex at its centroid (winding kept)."""
    faces = np.asarray(faces, dtype=np.int64)
    directed = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    key = {tuple(e) for e in directed.tolist()}
    boundary = [e for e in directed.tolist() if (e[1], e[0]) not in key]
    outgoing: dict[int, list[int]] = {}
    for a, b in boundary:
        outgoing.setdefault(a, []).append(b)
    verts = [np.asarray(verts, dtype=np.float64)]
    new_faces = [faces]
    count, base = 0, len(verts[0])
    for start in list(outgoing):
        while outgoing.get(start):
            loop, v = [start], outgoing[start].pop()
            while v != start and outgoing.get(v) and len(loop) <= len(boundary):
                loop.append(v)
                v = outgoing[v].pop()
            if v != start or len(loop) < 3:
                continue
            center = verts[0][loop].mean(axis=0)
            c = base + count
            verts.append(center[None])
            # boundary edges run a -> b along the existing faces; the patch runs b -> a
            new_faces.append(np.array([[loop[(i + 1) % len(loop)], loop[i], c] for i in range(len(loop))]))
            count += 1
    return np.vstack(verts), np.vstack(new_faces), count


def hausdorff(verts_a, faces_a, verts_b, faces_b, *, samples: int = 20000, seed: int = 0) -> float:
    """Two-sided Hausdorff distance between two triangle surfaces, by dense sampling of both."""
    import trimesh

    a = trimesh.Trimesh(verts_a, faces_a, process=False)
    b = trimesh.Trimesh(verts_b, faces_b, process=False)
    pa = np.vstack([trimesh.sample.sample_surface(a, samples, seed=seed)[0], a.vertices])
    pb = np.vstack([trimesh.sample.sample_surface(b, samples, seed=seed + 1)[0], b.vertices])
    d_ab = trimesh.proximity.closest_point(b, pa)[1].max()
    d_ba = trimesh.proximity.closest_point(a, pb)[1].max()
    return float(max(d_ab, d_ba))


def is_closed(faces: np.ndarray) -> bool:
    from .kernels import meshes as kmeshes

    faces = np.asarray(faces)
    return bool(kmeshes.is_closed_manifold(np.full(len(faces), 3), faces.reshape(-1)).ok)


# --------------------------------------------------------------------------- skeleton fit


def _section_centroid(mesh, point, normal, radius):
    """Centroid of the skin's cross-section loop nearest ``point`` in the plane (point, normal)."""
    import trimesh

    segments = trimesh.intersections.mesh_plane(mesh, normal, point)
    if len(segments) == 0:
        return None
    mids = segments.mean(axis=1)
    lengths = np.linalg.norm(segments[:, 1] - segments[:, 0], axis=1)
    r = np.linalg.norm(mids - point, axis=1)
    inner = np.sort(r)[: max(1, len(r) // 4)]
    near = (r < radius) & (r < 1.6 * np.median(inner))  # the loop around the bone, not the torso beside it
    if lengths[near].sum() <= 0:
        return None
    return (mids[near] * lengths[near, None]).sum(axis=0) / lengths[near].sum()


def _axis_through_sections(mesh, a, b, fractions=(0.2, 0.35, 0.5, 0.65, 0.8)):
    """(point on axis, unit direction) of the line fitted through cross-section centroids between a and b."""
    d = (b - a) / np.linalg.norm(b - a)
    radius = 0.4 * np.linalg.norm(b - a)
    cs = [c for f in fractions if (c := _section_centroid(mesh, a + f * (b - a), d, radius)) is not None]
    if len(cs) < 2:
        return a, d
    cs = np.array(cs)
    center = cs.mean(axis=0)
    _, _, vt = np.linalg.svd(cs - center)
    direction = vt[0] if vt[0] @ d > 0 else -vt[0]
    return center, direction


def _project(p, center, direction):
    return center + ((p - center) @ direction) * direction


def fit_arm_skeleton(verts, faces, landmarks: dict, up: np.ndarray, side: str) -> np.ndarray:
    """(8, 3) bind positions of the paper's joints (sample order) fitted to a skin and landmarks."""
    import trimesh

    from .sample_arm import skeleton as sample_skeleton

    mesh = trimesh.Trimesh(verts, faces, process=False)
    shoulder, elbow, wrist = (np.asarray(landmarks[k], dtype=np.float64) for k in ("shoulder", "elbow", "wrist"))
    # the upper quarter of the arm blends with the shoulder and the armpit: sections below it only
    c1, d1 = _axis_through_sections(mesh, shoulder, elbow, fractions=(0.35, 0.5, 0.65, 0.8))
    c2, d2 = _axis_through_sections(mesh, elbow, wrist)
    gh = _project(shoulder, c1, d1)
    uh = 0.5 * (_project(elbow, c1, d1) + _project(elbow, c2, d2))
    ra = _project(wrist, c2, d2)
    ur = uh + (sample_skeleton.bind_positions()[6] - sample_skeleton.bind_positions()[5]) @ sample_skeleton.ARM_DISTAL \
        / sample_skeleton.FOREARM_LENGTH * np.linalg.norm(ra - uh) * (ra - uh) / np.linalg.norm(ra - uh)
    k = np.linalg.norm(uh - gh) / sample_skeleton.HUMERUS_LENGTH
    frame = body_frame(verts, gh, uh, up, side)
    s_pos = sample_skeleton.bind_positions()
    s_gh = s_pos[4]
    out = np.zeros((8, 3))
    for j in range(4):  # thorax, SC, AC, ST: the sample's offsets from GH, scaled and mirrored
        rel = s_pos[j] - s_gh
        out[j] = gh + k * (rel[0] * frame["lateral"] + rel[1] * frame["up"] + rel[2] * frame["anterior"])
    out[4], out[5], out[6], out[7] = gh, uh, ur, ra
    return out


def body_frame(verts, gh, uh, up, side):
    """Body directions: up (given), lateral (towards the arm's side), anterior (right-handed per side)."""
    up = up / np.linalg.norm(up)
    centroid = verts.mean(axis=0)
    lat = (gh - centroid) - ((gh - centroid) @ up) * up
    arm = (uh - gh) - ((uh - gh) @ up) * up
    if np.linalg.norm(lat) < 0.1 * np.linalg.norm(uh - gh):
        lat = arm if np.linalg.norm(arm) > 0.05 * np.linalg.norm(uh - gh) else None
    if lat is None:
        lat = np.array([1.0, 0.0, 0.0]) if side == "L" else np.array([-1.0, 0.0, 0.0])
        lat = lat - (lat @ up) * up
    lat = lat / np.linalg.norm(lat)
    anterior = np.cross(lat, up) if side == "L" else np.cross(up, lat)
    return {"up": up, "lateral": lat, "anterior": anterior / np.linalg.norm(anterior)}


def arm_bind_transforms(positions: np.ndarray, frame: dict, side: str) -> np.ndarray:
    """(8, 4, 4) bind matrices with the sample's joint axes (girdle: body-aligned; arm: +Y distal, +Z anterior)."""
    left = frame["lateral"] if side == "L" else -frame["lateral"]
    body = np.stack([left, frame["up"], frame["anterior"]])
    out = np.zeros((8, 4, 4))
    for j in range(8):
        if j < 4:
            rot = body
        else:
            child = positions[7] if j == 7 else positions[j + 1]
            if j == 7:
                y = positions[7] - positions[5]
            elif j == 5:
                y = positions[7] - positions[5]
            else:
                y = child - positions[j]
            y = y / np.linalg.norm(y)
            z = frame["anterior"] - (frame["anterior"] @ y) * y
            z = z / np.linalg.norm(z)
            rot = np.stack([np.cross(y, z), y, z])
        out[j, :3, :3] = rot
        out[j, 3, :3] = positions[j]
        out[j, 3, 3] = 1.0
    return out


def motion_on_joints(bind: np.ndarray, parents: np.ndarray, side: str, frames: range):
    """(times, rotations (F, 8, 4) quats w,x,y,z, translations (8, 3)) of the sample motion on these joints."""
    from .kernels.rotations import matrix_to_quat
    from .sample_arm import motion as sample_motion

    local = bind.copy()
    for j, p in enumerate(parents):
        if p >= 0:
            local[j] = bind[j] @ np.linalg.inv(bind[p])
    mirror = -1.0 if side == "R" else 1.0
    rots = []
    for f in frames:
        d = sample_motion.local_rotation_deltas(f, mirror)
        rots.append(matrix_to_quat(np.stack([d[j] @ local[j, :3, :3] for j in range(8)])))
    return np.array(list(frames), dtype=np.float64), np.array(rots), local[:, 3, :3].copy()


# --------------------------------------------------------------------------- the command


def _guess_units(verts: np.ndarray) -> float:
    size = float((verts.max(axis=0) - verts.min(axis=0)).max())
    if size > 300.0:
        return 0.001
    if size > 3.0:
        return 0.01
    return 1.0


def read_landmarks(path: Path) -> dict:
    from .fit.joint_map import read_json_object

    data = read_json_object(path, holds="with shoulder, elbow and wrist")
    for key in ("shoulder", "elbow", "wrist"):
        value = data.get(key)
        ok = isinstance(value, list) and len(value) == 3 and all(isinstance(v, (int, float)) for v in value)
        if not ok or not np.all(np.isfinite(value)):
            raise UsdArmError("", "", f"{key} must be 3 finite numbers, got {value!r}", file=str(path))
    side = str(data.get("side", "L")).upper()
    if side not in ("L", "R"):
        raise UsdArmError("", "", f"side must be L or R, got {data.get('side')!r}", file=str(path))
    data["side"] = side
    return data


def import_scan(scan: Path, output: Path, *, landmarks: Path | None = None, up_axis: str = "Y",
                meters_per_unit: float | None = None, resolution: int | None = None) -> ScanReport:
    """``usdarm import-scan``: a skin (and with landmarks a fitted, rigged arm) from a scan."""
    from pxr import Gf, Sdf, Usd, UsdGeom, UsdSkel, Vt

    from . import authoring
    from .sample_arm import motion as sample_motion
    from .sample_arm import skeleton as sample_skeleton
    from .files import atomic_output, check_output, stamp_creator

    check_output(output, [Path(scan).resolve()])
    if meters_per_unit is not None and not (np.isfinite(meters_per_unit) and meters_per_unit > 0):
        raise UsdArmError("", "", f"--meters-per-unit must be > 0, got {meters_per_unit}")
    marks = read_landmarks(landmarks) if landmarks is not None else None
    points, faces = read_scan(scan)
    notes = []
    if faces is None:
        verts, tris, h = reconstruct_surface(points, resolution=resolution)
        kind = "points"
        notes.append(f"reconstructed from {len(points)} points on a grid of spacing {h:.4g}")
    else:
        verts, tris, notes = clean_mesh(points, faces)
        kind = "mesh"
    closed = is_closed(tris)
    mpu = meters_per_unit or _guess_units(verts)
    if meters_per_unit is None:
        notes.append(f"metersPerUnit {mpu:g} (guessed from the size; set --meters-per-unit)")
    up = np.array([0.0, 0.0, 1.0]) if up_axis.upper() == "Z" else np.array([0.0, 1.0, 0.0])
    report = ScanReport(str(scan), kind, len(verts), len(tris), closed, notes)

    with atomic_output(output, inputs=[Path(scan).resolve()]) as tmp:
        layer = Sdf.Layer.CreateNew(str(tmp))
        stage = Usd.Stage.Open(layer)
        UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z if up_axis.upper() == "Z" else UsdGeom.Tokens.y)
        UsdGeom.SetStageMetersPerUnit(stage, mpu)
        layer.comment = f"usdarm import-scan of {Path(scan).name}"
        stamp_creator(layer)
        root_path = "/Arm" if marks else "/Scan"
        root = UsdSkel.Root.Define(stage, root_path) if marks else UsdGeom.Xform.Define(stage, root_path)
        stage.SetDefaultPrim(root.GetPrim())
        mesh = UsdGeom.Mesh.Define(stage, f"{root_path}/Skin")
        mesh.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(verts.astype(np.float32)))
        mesh.GetFaceVertexCountsAttr().Set(Vt.IntArray.FromNumpy(np.full(len(tris), 3, dtype=np.int32)))
        mesh.GetFaceVertexIndicesAttr().Set(Vt.IntArray.FromNumpy(tris.reshape(-1).astype(np.int32)))
        mesh.GetSubdivisionSchemeAttr().Set(UsdGeom.Tokens.none)
        mesh.GetOrientationAttr().Set(UsdGeom.Tokens.rightHanded)
        p32 = verts.astype(np.float32)
        mesh.GetExtentAttr().Set(Vt.Vec3fArray.FromNumpy(np.stack([p32.min(axis=0), p32.max(axis=0)])))
        if marks:
            side = marks["side"]
            positions = fit_arm_skeleton(verts, tris, marks, up, side)
            frame = body_frame(verts, positions[4], positions[5], up, side)
            bind = arm_bind_transforms(positions, frame, side)
            parents = sample_skeleton.PARENTS
            frames = range(sample_motion.FIRST_FRAME, sample_motion.LAST_FRAME + 1)
            times, rotations, translations = motion_on_joints(bind, parents, side, frames)
            stage.SetTimeCodesPerSecond(sample_motion.FPS)
            stage.SetFramesPerSecond(sample_motion.FPS)
            stage.SetStartTimeCode(float(times[0]))
            stage.SetEndTimeCode(float(times[-1]))
            skel = UsdSkel.Skeleton.Define(stage, f"{root_path}/Skeleton")
            skel.GetJointsAttr().Set(Vt.TokenArray(sample_skeleton.JOINT_PATHS))
            skel.GetBindTransformsAttr().Set(Vt.Matrix4dArray.FromNumpy(bind))
            local = bind.copy()
            for j, p in enumerate(parents):
                if p >= 0:
                    local[j] = bind[j] @ np.linalg.inv(bind[p])
            skel.GetRestTransformsAttr().Set(Vt.Matrix4dArray.FromNumpy(local))
            anim = UsdSkel.Animation.Define(stage, f"{root_path}/Skeleton/Motion")
            anim.GetJointsAttr().Set(Vt.TokenArray(sample_skeleton.JOINT_PATHS))
            anim.GetTranslationsAttr().Set(Vt.Vec3fArray.FromNumpy(translations.astype(np.float32)))
            anim.GetScalesAttr().Set(Vt.Vec3hArray([Gf.Vec3h(1, 1, 1)] * 8))
            attr = anim.GetRotationsAttr()
            for t, q in zip(times, rotations):
                attr.Set(Vt.QuatfArray([Gf.Quatf(float(r[0]), Gf.Vec3f(*map(float, r[1:]))) for r in q]), Usd.TimeCode(t))
            UsdSkel.BindingAPI.Apply(skel.GetPrim()).CreateAnimationSourceRel().SetTargets([anim.GetPath()])
            UsdSkel.BindingAPI.Apply(mesh.GetPrim()).CreateSkeletonRel().SetTargets([skel.GetPath()])
            roles = {role: path for path, role in sample_skeleton.JOINTS}
            authoring.apply_skeleton_settings(skel.GetPrim(), roles=roles)
            from . import fit

            rig_report = fit.rig_stage(stage, layer, roles=roles, side=side, file=str(scan))
            report.rig_lines = rig_report.muscle_lines()
        layer.Save()
    return report
