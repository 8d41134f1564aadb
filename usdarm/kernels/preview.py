"""A muscle's preview mesh: polygonized once at rest, carried onto each deformed shape.

``make_preview``   polygonize the rest shape, parameterize the vertices on it, and measure the
                   rest volumes volume_hold compares against.
``move_preview``   the preview's vertices on a deformed shape: reconstructed from their rest
                   coordinates, projected onto f = T, and relaxed where that folded the mesh
                   (fold_relax.FoldRelax). The topology never changes, so a viewer can play it.
``preview_volume`` the moved vertices and their closed mesh volume.
``match_volume``   the vertices moved along their normals so that the mesh encloses a given
                   volume (the tabulated states' preview, muscle_tables).
``preview_key``    a digest of what ``make_preview`` builds from (the rest shape, the resolution,
                   PREVIEW_FORMAT), so that a stored preview is reused only for the shape it was
                   built for; ``restore_preview`` rebuilds a PreviewMesh from stored arrays.
"""

from __future__ import annotations

import dataclasses
import hashlib
from dataclasses import dataclass

import numba
import numpy as np

from .fold_relax import FoldRelax
from .lattice_volume import LATTICE_REACH, LatticeVolume, lattice_spacing
from .meshes import closed_mesh_volume
from .muscles import EllipsoidShape, MuscleShape
from .parameterize import parameterize, project_to_level, reconstruct
from .polygonize import grid_spacing, polygonize

__all__ = [
    "PREVIEW_RESOLUTION",
    "PreviewMesh",
    "PREVIEW_FORMAT",
    "make_preview",
    "match_volume",
    "move_preview",
    "preview_key",
    "preview_volume",
    "restore_preview",
]

#: Grid cells along the longest side of the rest solid's bounding box (make_preview's default).
PREVIEW_RESOLUTION = 40
#: The version of what make_preview computes (polygonizing, parameterizing, the lattice measure),
#: part of preview_key: a change to those makes every stored preview stale.
PREVIEW_FORMAT = 2


@dataclass(eq=False)
class PreviewMesh:
    """A muscle's constant-topology preview mesh, parameterized on its rest shape.

    faces : (f, 3) int64.   rest_points : (v, 3) on the rest iso-surface.
    element : (v,) int64 and coords : (v, 3), from parameterize(rest_shape, rest_points).
    spacing : the grid cell size it was polygonized with (stage units).
    rest_volume : meshes.closed_mesh_volume(rest_points, faces) (stage units cubed), which is
        also the polygonized rest volume at that spacing.
    lattice_spacing, lattice_volume : the "lattice" hold measure's cell size
        (lattice_volume.lattice_spacing) and its rest volume (chains and meshes; nan for an
        ellipsoid).
    volume_exponent : d log V / d log s of that measure at rest (the radii scaled by s), the
        first secant step of volume_hold.hold_volume.
    relax : the fold_relax.FoldRelax that untangles the moved mesh where it folds (None: off).
    """

    faces: np.ndarray
    rest_points: np.ndarray
    element: np.ndarray
    coords: np.ndarray
    spacing: float
    rest_volume: float
    lattice_spacing: float = float("nan")
    lattice_volume: float = float("nan")
    volume_exponent: float = float("nan")
    relax: FoldRelax | None = None


def make_preview(rest_shape: MuscleShape, resolution: int = PREVIEW_RESOLUTION) -> PreviewMesh:
    """Polygonize the rest shape at ``resolution`` and parameterize its vertices on it; measure
    its rest volume for the "lattice" hold (chains and meshes) and build its FoldRelax."""
    spacing = grid_spacing(rest_shape, resolution)
    points, faces = polygonize(rest_shape, spacing=spacing)
    element, coords = parameterize(rest_shape, points)
    h = lattice_spacing(rest_shape)
    rest_lattice, exponent = float("nan"), float("nan")
    if not isinstance(rest_shape, EllipsoidShape):
        lattice = LatticeVolume(rest_shape, h, LATTICE_REACH)
        rest_lattice = lattice.volume(1.0)
        # d log V / d log s at rest: hold_volume's first step
        exponent = np.log(lattice.volume(1.05) / lattice.volume(1.0 / 1.05)) / (2.0 * np.log(1.05))
    return PreviewMesh(
        faces, points, element, coords, spacing, closed_mesh_volume(points, faces), h, rest_lattice,
        float(exponent), FoldRelax(points, faces),
    )


def move_preview(
    preview: PreviewMesh, rest_shape: MuscleShape, shape_now: MuscleShape
) -> np.ndarray:
    """Preview vertices (v, 3) on a deformed shape: reconstructed, projected onto f = T, and
    relaxed over f = T where that folded the mesh (preview.relax; the rest pose is untouched)."""
    points = reconstruct(rest_shape, shape_now, preview.element, preview.coords)
    points = project_to_level(shape_now, points, shape_now.threshold)
    if preview.relax is not None:
        points = preview.relax.apply(shape_now, points)
    return points


def preview_volume(
    preview: PreviewMesh, rest_shape: MuscleShape, shape_now: MuscleShape
) -> tuple[np.ndarray, float]:
    """(moved preview vertices (v, 3), their mesh volume) on shape_now."""
    points = move_preview(preview, rest_shape, shape_now)
    return points, closed_mesh_volume(points, preview.faces)


def match_volume(points: np.ndarray, faces: np.ndarray, volume: float, steps: int = 2) -> np.ndarray:
    """Vertices (v, 3) moved by one common distance d along their unit normals so that the closed
    mesh (faces (f, 3), outward winding) encloses ``volume`` (stage units cubed): Newton steps on d,
    dV/dd = sum_i |dV/dp_i| (dV/dp_i = 1/6 of the sum of the cross products of the faces around
    vertex i, the area-weighted normal). A uniform normal offset changes the mesh's volume and
    leaves its shape: a 1 % volume change moves a preview of radius r by about r / 200. Vertices
    whose faces cancel (a flat fold) stay. A new array; ``points`` is not modified."""
    out = np.array(points, dtype=np.float64, copy=True).reshape(-1, 3)
    _match_volume(out, np.ascontiguousarray(faces, dtype=np.int64).reshape(-1, 3), float(volume), int(steps))
    return out


@numba.njit(cache=True, nogil=True)
def _match_volume(points, faces, volume, steps):
    """match_volume in place on points (v, 3) float64."""
    n = points.shape[0]
    gradient = np.empty((n, 3))
    for _ in range(steps):
        gradient[:] = 0.0
        centre = np.zeros(3)
        for i in range(n):
            for k in range(3):
                centre[k] += points[i, k]
        centre /= max(n, 1)
        now = 0.0
        for f in range(faces.shape[0]):
            i0, i1, i2 = faces[f, 0], faces[f, 1], faces[f, 2]
            ax, ay, az = points[i0, 0] - centre[0], points[i0, 1] - centre[1], points[i0, 2] - centre[2]
            bx, by, bz = points[i1, 0] - centre[0], points[i1, 1] - centre[1], points[i1, 2] - centre[2]
            cx, cy, cz = points[i2, 0] - centre[0], points[i2, 1] - centre[1], points[i2, 2] - centre[2]
            now += ax * (by * cz - bz * cy) + ay * (bz * cx - bx * cz) + az * (bx * cy - by * cx)
            ux, uy, uz = bx - ax, by - ay, bz - az
            vx, vy, vz = cx - ax, cy - ay, cz - az
            nx, ny, nz = uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx
            for i in (i0, i1, i2):
                gradient[i, 0] += nx
                gradient[i, 1] += ny
                gradient[i, 2] += nz
        now /= 6.0
        rate = 0.0
        for i in range(n):
            rate += np.sqrt(gradient[i, 0] ** 2 + gradient[i, 1] ** 2 + gradient[i, 2] ** 2)
        rate /= 6.0  # dV/dd
        if not rate > 0.0:
            break
        d = (volume - now) / rate
        if d == 0.0:
            break
        for i in range(n):
            length = np.sqrt(gradient[i, 0] ** 2 + gradient[i, 1] ** 2 + gradient[i, 2] ** 2)
            if length > 0.0:
                for k in range(3):
                    points[i, k] += d * gradient[i, k] / length


def preview_key(rest_shape: MuscleShape, resolution: int) -> str:
    """A hex digest of everything make_preview(rest_shape, resolution) depends on: the shape's
    kind and every field's value (bytes of its float64 / int64 array), the resolution and
    PREVIEW_FORMAT. Equal keys: make_preview gives the same preview."""
    digest = hashlib.sha256(f"{PREVIEW_FORMAT} {type(rest_shape).__name__} {int(resolution)}".encode())
    for item in dataclasses.fields(rest_shape):
        value = getattr(rest_shape, item.name)
        digest.update(item.name.encode())
        if value is None or isinstance(value, str):
            digest.update(repr(value).encode())
        else:
            array = np.asarray(value)
            array = array.astype(np.int64 if array.dtype.kind in "biu" else np.float64)
            digest.update(repr(array.shape).encode())
            digest.update(np.ascontiguousarray(array).tobytes())
    return digest.hexdigest()


def restore_preview(faces: np.ndarray, rest_points: np.ndarray, element: np.ndarray, coords: np.ndarray,
                    spacing: float, rest_volume: float, lattice_spacing: float = float("nan"),
                    lattice_volume: float = float("nan"), volume_exponent: float = float("nan")) -> PreviewMesh:
    """The PreviewMesh make_preview built, from its stored arrays (faces (f, 3), rest_points (v, 3),
    element (v,), coords (v, 3)) and measures; its FoldRelax is rebuilt from the rest mesh
    (a function of rest_points and faces alone)."""
    faces = np.ascontiguousarray(faces, dtype=np.int64).reshape(-1, 3)
    rest_points = np.ascontiguousarray(rest_points, dtype=np.float64).reshape(-1, 3)
    return PreviewMesh(
        faces, rest_points, np.ascontiguousarray(element, dtype=np.int64).reshape(-1),
        np.ascontiguousarray(coords, dtype=np.float64).reshape(-1, 3), float(spacing), float(rest_volume),
        float(lattice_spacing), float(lattice_volume), float(volume_exponent), FoldRelax(rest_points, faces),
    )
