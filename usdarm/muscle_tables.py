"""Muscle states tabulated over a range of motion once, interpolated at every frame.

A chain's or sheet's state (the radius scale that holds its true volume, its preview points)
is a function of its insertion joint's transform relative to its origin joint, D (see
evaluate.Evaluator.muscle_state); computing it exactly costs a lattice volume build, a few
volume measures, a projection of the preview onto f = T and a fold relaxation, per frame.
``tabulate_muscles`` computes it instead at the nodes of a regular grid over the poses a set of
times spans (kernels/pose_table.PoseGrid over D's six coordinates), once, held to NODE_RTOL of
the rest volume (a frame's exact hold stops at 1e-4), and stores per node:

    scale          the radius scale s of the held shape (deform_muscle(...).scaled(s))
    volume         the hold's measured volume, and paper_volume the paper rule's alone
    offsets        (v, 3) the exact preview points minus the preview rebuilt from its rest
                   parameters on the held shape (parameterize.reconstruct), in the origin's frame

A frame whose D lies in the grid's range interpolates them multilinearly: the paper's rule at
its own D, scaled by the interpolated s; the preview rebuilt on that shape plus the interpolated
offsets, then offset along its normals to the interpolated held volume (preview.match_volume:
between two nodes where the preview folds, the blend of two relaxed folds need not enclose what
either does; a Newton step back onto f = T instead measured no closer to the exact preview on a
hinge). The shapes are exact at the nodes, the previews the exact ones offset to the held
volume; between them the error is what tests/test_muscle_tables.py pins. Outside the range, or
off the grid's subspace, the Evaluator computes the state exactly. The table is a function of
the rig and the times it was built from only, so frames stay independent and deterministic. A
table holds the states of a muscle shaped by its joints alone: at a non-zero arm:activation the
Evaluator computes the state exactly. ``tabulate`` returns a new BoundRig whose BoundMuscles
carry their tables (BoundMuscle.table); the BoundRig it is given is unchanged.

``usdarm bind`` (unless --no-pose-tables) builds the tables over every time the stage animates
and stores each on its muscle prim (bake.write_pose_table, rig.read_stored_pose_table), keyed by
``table_key``, a digest of everything a table depends on: the muscle's rest shape and preview,
its attachment points and interpolation, the volume mode, the relative transforms D of the
poses it covers, the grid's spacing, node limit and hold tolerance, and TABLE_FORMAT. A bake of that layer
(and every chunk of a farm bake) restores them (``restore``) while the key matches, instead
of tabulating again. The stored preview offsets are quantized (``quantize_offsets``): int
steps of one scale per muscle, max |offset| / OFFSET_LEVELS, so that a restored table's preview
points lie within half a step per coordinate of the unquantized table's (the interpolation
weights are >= 0 and sum to 1); its scales are stored as doubles, so its shapes and the skin
are the unquantized table's exactly.
"""

from __future__ import annotations

import dataclasses
import hashlib
import logging
from dataclasses import dataclass

import numpy as np

from .kernels import muscles as kmuscles
from .kernels import preview as kpreview
from .kernels.delta_mush import rigid_transforms
from .kernels.parameterize import reconstruct
from .kernels.pose_table import PoseGrid, add_quantized, pose_coordinates, relative_from_coordinates

__all__ = ["MAX_NODES", "NODE_RTOL", "NODE_SPACING", "OFFSET_LEVELS", "TABLE_FORMAT", "MuscleTable", "quantize_offsets",
           "restore", "restore_table", "table_key", "tabulate", "tabulate_muscles"]

log = logging.getLogger("usdarm")

#: Version of what table_key digests and how a stored table reads: a change to the tabulation
#: or the stored layout bumps it, so that tables stored before it go stale.
TABLE_FORMAT = 2
#: The hold's tolerance at a node (hold_volume's rtol; a frame's exact hold stops at
#: tolerances.VOLUME_RTOL, 1e-4): a node is computed once, and the few more lattice measures it
#: costs keep the hold's stopping point out of the interpolated scales.
NODE_RTOL = 1e-6
#: Quantization steps on either side of zero of the stored preview offsets (int16's range).
OFFSET_LEVELS = 32767

#: Grid step along each principal axis of the poses (pose coordinate units: radians, and the
#: pivot's displacement over the muscle's length), and nodes per muscle at most (the step widens
#: until the grid fits; each node costs one exact state). On the sample's animation, true volume
#: drift with the tables against the exact hold's: deltoid -0.167 % (-0.168 %), pectoralis
#: +0.107 % (+0.118 %), the elbow chains -0.053 to +0.054 % (-0.078 to -0.061 %).
NODE_SPACING = 0.08
MAX_NODES = 160


@dataclass(eq=False)
class MuscleTable:
    """One muscle's states at the nodes of a PoseGrid (module doc); arrays (nodes,) and offsets
    (nodes, v, 3): float32 stage units, or with offset_scale the stored integer steps of
    offset_scale stage units (restore_table; node_offsets gives either as float32).
    volume_mode: the arm:volumeMode the states were held with. key: table_key of what it was
    built from ("" where not known)."""

    grid: PoseGrid
    pivot: np.ndarray
    length: float
    volume_mode: str
    scales: np.ndarray
    volumes: np.ndarray
    paper_volumes: np.ndarray
    offsets: np.ndarray
    key: str = ""
    offset_scale: float | None = None

    def node_offsets(self, node: int) -> np.ndarray:
        """(v, 3) float32 preview offsets of one node, stage units (stored steps times
        offset_scale in doubles, rounded to float32 once)."""
        if self.offset_scale is None:
            return self.offsets[node]
        return np.multiply(self.offsets[node], self.offset_scale, dtype=np.float64).astype(np.float32)

    def coordinates(self, relative: np.ndarray) -> np.ndarray:
        return pose_coordinates(relative, self.pivot, self.length)

    def state(self, muscle, relative: np.ndarray, *, with_points: bool = True):
        """(shape, preview points (v, 3), volume, paper volume, scale) of a BoundMuscle in its
        origin's frame at the relative transform D (4, 4), interpolated; None outside the table
        (compute it exactly). with_points=False: points None (the skin needs the shape alone)."""
        cell = self.grid.cell(self.coordinates(relative))
        if cell is None:
            return None
        nodes, weights = cell
        scale = float(weights @ self.scales[nodes])
        spec = muscle.spec
        paper = kmuscles.deform_muscle(
            muscle.shape, spec.origin_point, spec.insertion_point, np.eye(4), relative,
            mode=spec.interpolation, fractions=muscle.fractions,
        )
        shape = paper.scaled(scale) if scale != 1.0 else paper
        volume = float(weights @ self.volumes[nodes])
        paper_volume = float(weights @ self.paper_volumes[nodes])
        if not with_points:
            return shape, None, volume, paper_volume, scale
        points = reconstruct(muscle.shape, shape, muscle.preview.element, muscle.preview.coords)
        if self.offset_scale is None:
            for node, weight in zip(nodes, weights):
                if weight != 0.0:
                    points += weight * self.offsets[node]
        else:  # node_offsets' values, blended in one pass
            add_quantized(points, self.offsets, nodes, weights, self.offset_scale)
        # the interpolated offsets of a preview that folds (the inside of a bend) blend two
        # relaxed folds, which need not enclose what either does: the mesh is offset along its
        # normals to the held volume (reported volumes are the rest preview's times the ratio held)
        points = kpreview.match_volume(points, muscle.preview.faces, volume)
        return shape, points, volume, paper_volume, scale

    @property
    def nbytes(self) -> int:
        return int(self.scales.nbytes + self.volumes.nbytes + self.paper_volumes.nbytes + self.offsets.nbytes)


def _relative(skinning: np.ndarray, muscle) -> np.ndarray | None:
    """D = M_i M_o^-1 of a muscle in one pose, None where its origin transform is not rigid (the
    Evaluator computes such states in place; evaluate.Evaluator.PROJECTIVE_TOLERANCE)."""
    m_origin = skinning[muscle.origin_joint]
    if not (np.array_equal(m_origin[:3, 3], [0.0, 0.0, 0.0]) and abs(m_origin[3, 3] - 1.0) <= 1e-12
            and bool(rigid_transforms(m_origin)[0])):
        return None
    rotation = m_origin[:3, :3]
    inverse = np.eye(4)
    inverse[:3, :3] = rotation.T
    inverse[3, :3] = -m_origin[3, :3] @ rotation.T
    return skinning[muscle.insertion_joint] @ inverse


def fitted_pivot(relatives: list[np.ndarray], near: np.ndarray) -> np.ndarray:
    """The point (3,) that the relative transforms (4, 4) move least (least squares), nearest
    ``near`` where many do (a hinge's axis): the centre of a joint the muscle spans, so that
    the poses of a hinge have zero displacement coordinates and its grid one axis."""
    # displacement of c + near: (c + near) A + t with A = R - I; minimize the sum of squares over c
    a = np.concatenate([r[:3, :3] - np.eye(3) for r in relatives], axis=1)  # (3, 3n)
    b = -np.concatenate([near @ r[:3, :3] + r[3, :3] - near for r in relatives])  # (3n,)
    offset, *_ = np.linalg.lstsq(a.T, b, rcond=1e-9)
    return near + offset


def _digest_array(digest, array) -> None:
    array = np.asarray(array)
    array = array.astype(np.int64 if array.dtype.kind in "biu" else np.float64)
    digest.update(repr(array.shape).encode())
    digest.update(np.ascontiguousarray(array).tobytes())


def table_key(muscle, relatives: list[np.ndarray], volume_mode: str, spacing: float = NODE_SPACING,
              max_nodes: int = MAX_NODES) -> str:
    """A hex digest of everything tabulate_muscles' table of a BoundMuscle depends on: its rest
    shape and preview (kernels.preview.preview_key and the preview's arrays and measures), its
    attachment points and interpolation, the volume mode it is held with, the relative
    transforms D (4, 4) of the poses it covers, the grid's spacing and node limit, NODE_RTOL and
    TABLE_FORMAT. Equal keys: tabulating again gives the same table."""
    from .binding import preview_resolution_for
    from .kernels.preview import preview_key

    spec = muscle.spec
    preview = muscle.preview
    digest = hashlib.sha256(f"{TABLE_FORMAT} {volume_mode} {spec.interpolation} {float(spacing)!r} "
                            f"{int(max_nodes)} {NODE_RTOL!r}".encode())
    digest.update(preview_key(muscle.shape, preview_resolution_for(muscle.shape)).encode())
    for array in (spec.origin_point, spec.insertion_point, preview.faces, preview.rest_points, preview.element,
                  preview.coords, [preview.spacing, preview.rest_volume, preview.lattice_spacing,
                                   preview.lattice_volume, preview.volume_exponent],
                  np.zeros(0) if muscle.fractions is None else muscle.fractions):
        _digest_array(digest, array)
    digest.update(repr(len(relatives)).encode())
    for relative in relatives:
        _digest_array(digest, relative)
    return digest.hexdigest()


def _tabulated(muscle) -> bool:
    """Whether tabulate_muscles considers a BoundMuscle (chains and sheets following their joints)."""
    return not isinstance(muscle.shape, kmuscles.EllipsoidShape) and muscle.spec.interpolation in ("rigidBlend",
                                                                                                   "translate")


def tabulate_muscles(bound, times, state_at, *, volume_mode: str | None = None,
                     spacing: float = NODE_SPACING, max_nodes: int = MAX_NODES,
                     threads: int = 1) -> dict[int, MuscleTable]:
    """A MuscleTable per chain and sheet muscle of a BoundRig over the poses of ``times``,
    keyed by the muscle's index; state_at(muscle, m_origin, m_insertion) is the exact state
    (evaluate.exact_muscle_state's). Ellipsoids (analytic already), muscles not following their
    joints rigidly, and muscles whose poses span more than pose_table.MAX_AXES axes get none.
    ``threads`` nodes are computed at once (each node's state is a function of its pose alone,
    so the tables are the same for any number)."""
    plans = []  # (muscle index, grid, pivot, length, mode, key)
    poses = [bound.rig.skinning_transforms(t) for t in times]
    for index, muscle in enumerate(bound.muscles):
        spec = muscle.spec
        if not _tabulated(muscle):
            continue
        mode = volume_mode or spec.volume_mode
        relatives = [_relative(p, muscle) for p in poses]
        relatives = [r for r in relatives if r is not None]
        length = float(np.linalg.norm(spec.insertion_point - spec.origin_point))
        if not relatives or not length > 0.0:
            continue
        pivot = fitted_pivot(relatives, np.asarray(spec.insertion_point, dtype=np.float64))
        coordinates = np.array([pose_coordinates(r, pivot, length) for r in relatives])
        grid = PoseGrid.covering(coordinates, spacing, max_nodes)
        if grid is None:
            continue
        plans.append((index, grid, pivot, length, mode, table_key(muscle, relatives, mode, spacing, max_nodes)))

    def node_state(job):
        index, pivot, length, q = job
        muscle = bound.muscles[index]
        shape, points, volume, paper_volume, scale = state_at(
            muscle, np.eye(4), relative_from_coordinates(q, pivot, length))
        rebuilt = reconstruct(muscle.shape, shape, muscle.preview.element, muscle.preview.coords)
        return scale, volume, paper_volume, (points - rebuilt).astype(np.float32)

    jobs = [(index, pivot, length, q) for index, grid, pivot, length, _, _ in plans for q in grid.node_coordinates()]
    if threads > 1 and len(jobs) > 1:
        from concurrent.futures import ThreadPoolExecutor

        with ThreadPoolExecutor(max_workers=threads, thread_name_prefix="usdarm-tabulate") as pool:
            states = list(pool.map(node_state, jobs))
    else:
        states = [node_state(job) for job in jobs]
    tables: dict[int, MuscleTable] = {}
    start = 0
    for index, grid, pivot, length, mode, key in plans:
        scales, volumes, paper_volumes, offsets = zip(*states[start:start + grid.nodes])
        start += grid.nodes
        tables[index] = MuscleTable(grid, pivot, length, mode, np.array(scales), np.array(volumes),
                                    np.array(paper_volumes), np.stack(offsets), key=key)
    return tables


def tabulate(bound, times=None, *, volume_mode: str | None = None, spacing: float = NODE_SPACING,
             max_nodes: int = MAX_NODES, threads: int | None = None):
    """A new BoundRig whose muscles carry tabulate_muscles' tables over ``times`` (default: every
    time the rig's animation authors) with the exact states of evaluate.exact_muscle_state
    (BoundMuscle.table, where the Evaluator finds it; None for a muscle that gets none), their
    nodes computed by ``threads`` threads at once (default bake.bake_threads()). The given
    BoundRig is not modified."""
    from .bake import bake_threads
    from .evaluate import exact_muscle_state

    times = bound.rig.time_codes() if times is None else list(times)
    tables = tabulate_muscles(
        bound, times, lambda m, o, i: exact_muscle_state(m, o, i, volume_mode, rtol=NODE_RTOL), volume_mode=volume_mode,
        spacing=spacing, max_nodes=max_nodes, threads=bake_threads() if threads is None else threads,
    )
    muscles = tuple(dataclasses.replace(m, table=tables.get(index)) for index, m in enumerate(bound.muscles))
    return dataclasses.replace(bound, muscles=muscles)


def quantize_offsets(offsets: np.ndarray) -> tuple[np.ndarray, float]:
    """(steps (same shape) int32 in [-OFFSET_LEVELS, OFFSET_LEVELS], scale): offsets (stage
    units) as whole steps of scale = max |offset| / OFFSET_LEVELS (1.0 for all-zero offsets),
    so that steps * scale lies within scale / 2 of every offset."""
    offsets = np.asarray(offsets, dtype=np.float64)
    largest = float(np.abs(offsets).max()) if offsets.size else 0.0
    scale = largest / OFFSET_LEVELS if largest > 0.0 else 1.0
    steps = np.clip(np.rint(offsets / scale), -OFFSET_LEVELS, OFFSET_LEVELS).astype(np.int32)
    return steps, scale


def restore_table(stored, vertices: int) -> MuscleTable | None:
    """The MuscleTable of a rig.StoredPoseTable for a preview of ``vertices`` points, None where
    its offsets are not (nodes, vertices, 3). The table keeps the stored integer steps (a view,
    no copy) and dequantizes a node's offsets where a frame blends it (MuscleTable.node_offsets):
    a float32 copy of them would double the table's memory for the whole bake."""
    grid = stored.grid
    if stored.offsets.size != grid.nodes * vertices * 3:
        return None
    steps = stored.offsets.reshape(grid.nodes, vertices, 3)
    return MuscleTable(grid, stored.pivot, stored.length, stored.volume_mode, stored.scales,
                       stored.volumes.astype(np.float64), stored.paper_volumes.astype(np.float64),
                       steps, key=stored.key, offset_scale=float(stored.offset_scale))


def restore(bound, times=None, *, volume_mode: str | None = None):
    """A new BoundRig whose muscles carry the pose tables their prims store (Muscle.stored_pose_table)
    where the stored key is table_key over the poses of ``times`` (default: every time the rig's
    animation authors, the times `usdarm bind` tabulates) with ``volume_mode``;
    the others keep what they carry. One warning names the muscles whose stored table is stale
    (built for another shape, animation or volume mode): they are held exactly. The given
    BoundRig is not modified."""
    stored = [m.muscle.stored_pose_table for m in bound.muscles]
    if not any(s is not None for s in stored):
        return bound
    times = bound.rig.time_codes() if times is None else list(times)
    poses = [bound.rig.skinning_transforms(t) for t in times]
    muscles, stale = [], []
    for muscle, table in zip(bound.muscles, stored):
        if table is not None and _tabulated(muscle):
            relatives = [r for r in (_relative(p, muscle) for p in poses) if r is not None]
            mode = volume_mode or muscle.spec.volume_mode
            restored = None
            if table.key == table_key(muscle, relatives, mode):
                restored = restore_table(table, len(muscle.preview.rest_points))
            if restored is None:
                stale.append(muscle.spec.path)
            else:
                muscle = dataclasses.replace(muscle, table=restored)
        elif table is not None:
            stale.append(muscle.spec.path)
        muscles.append(muscle)
    if stale:
        log.warning("%s: stored pose table%s built for another shape, animation or volume mode; held exactly "
                    "(run `usdarm bind` again to store new ones)", ", ".join(stale),
                    "s" if len(stale) > 1 else "")
    return dataclasses.replace(bound, muscles=tuple(muscles))
