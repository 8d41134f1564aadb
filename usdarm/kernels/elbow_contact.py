"""Contact at a flexed elbow: the forearm's skin gives way outside the upper arm's current surface.

At deep flexion skinning swings the forearm's skin into the upper arm: on the flexion side the
forearm's faces pass through the biceps side's, and the skin crosses itself. ``ElbowContact``
leaves the upper arm's skin where the passes before it put it (its bulge included) and moves
the forearm's skin out of it, along one direction per frame, into a thin layer just outside
it; a contact that only one side gives way to, so the biceps side keeps its bulge.

Everything happens in the humerus's rest frame (the current points carried back by the GH
joint's skinning transform). The push direction n is the forearm's direction (UH -> RA) less
its part along the humerus: the way the forearm comes at the upper arm's front. The upper
arm's current surface is a pair of height fields over the plane across n: the "wall"
vertices (weighted less than 1/2 to the joints that move with the forearm and at least 1/2 to
the limb, within WALL_ENDS of the humerus's span) fall into square cells (CELL_EDGES median arm
edges on a side, along the axis and across it), and a cell's front (back) is the largest
(smallest) height along n of the wall vertices in it and its 8 neighbours, so that a face
between wall vertices lies within them. Between cell centres the fields are bilinear; where a
corner cell holds no wall vertex there is no contact.

Each forearm vertex (weighted at least 1/2 to the forearm's joints, within REACH humerus
lengths of the elbow) has a clearance s = h - front over the front field (h its height
along n). Its threshold tau is its rest clearance (the same fields and direction on the rest
pose) capped at the layer's depth (WIDTH_RADII times the upper arm's median radius), and no
more than a neighbour's (within the layer's depth at rest) plus THRESHOLD_SLOPE times their
rest distance, so that thresholds change gradually over the skin; a vertex off the rest
fields' cells has the full depth. A vertex below its rest cell's front at rest (the weights'
blend band) measures its clearance from that rest depth (and its threshold is 0). A vertex
closer than its threshold (or inside, s < 0) moves along n to

    s' = g + (tau - g) exp((s - tau) / (tau - g)),    g = GAP_EDGES median edges * tau / depth,

1:1 and smooth in s (slope 1 at s = tau, where the vertex is left alone): every depth inside
the upper arm is put into the thin layer (g, tau] outside it, in the same order along n (the
vertices with the full depth share one map), so the compressed skin does not fold along the
push. The move s' - s is scaled by the contact's engagement e in [0, 1], a smoothstep in the
elbow's bend from rest (the angle between the forearm's rest and current directions) from
ENGAGE_FROM to ENGAGE_FULL degrees: barely bent, the crease's skin is one surface that the
front field's 3 x 3 cells place in front of itself, and the full move would stretch its edges
where skinning does not. (1 - e) s + e s' still keeps the order along n. Only the forearm's side that meets the front takes part: a vertex in front of the wall's
middle (halfway between its front and back), or on the humerus's side of the forearm's line
now or at rest (the flexion side), and not behind the wall's back; a vertex of the rest
fields behind their middle at rest (the back of the elbow) never does.

Exactness: at rest and under a rigid motion of the whole skeleton every forearm vertex is at
its threshold or beyond it (to round-off, below TOLERANCE times the skeleton's size), nothing
moves and the input array is returned; so does a forearm within FOLDED_SINE of the humerus's
line or bent less than ENGAGE_FROM from rest. The result depends on this frame's points and joints only.

numpy and scipy.spatial (bind time) only; no USD.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

#: Forearm vertices within this many humerus lengths of the elbow (rest) take part (the whole
#: forearm: at full flexion its far end lies against the upper arm's front).
REACH = 1.2
#: The layer's depth (times the upper arm's median radius) into which the depth inside the
#: upper arm is put (on the sample at full flexion, crossing faces 54 / 46 / 43 with 0.9 / 1.2 /
#: 1.5, where LBS has 238; the worst stretch 3.1x / 3.4x / 3.4x, LBS 3.5x) ...
WIDTH_RADII = 1.2
#: ... and the clearance (median rest arm edges) it keeps from the front field at the full
#: depth (less in proportion to a smaller threshold), more than a face's sag across a cell.
GAP_EDGES = 0.5
#: The height field's cells (median rest arm edges on a side).
CELL_EDGES = 1.0
#: A forearm vertex's threshold rises by at most this much per unit rest distance from its
#: neighbours' (0: each its own rest clearance alone).
THRESHOLD_SLOPE = 1.0
#: Round-off allowance (times the skeleton's size) of the clearance test under rigid motion.
TOLERANCE = 1e-9
#: No push direction where the forearm lies within this sine of the humerus's line.
FOLDED_SINE = 0.05
#: Wall vertices within this many humerus lengths of the GH-UH segment's ends (along it).
WALL_ENDS = 0.25
#: The contact engages with the elbow's bend from rest (degrees between the forearm's rest and
#: current directions in the humerus's frame): no move below ENGAGE_FROM, the full move from
#: ENGAGE_FULL, smoothly between. Barely bent, the crease's skin is one surface the front
#: field's cells overstate (MakeHuman's default body 6 degrees past rest: worst edge stretch
#: 1.15x with the full move where LBS has 1.08x); skinning crosses faces from about 40 degrees.
ENGAGE_FROM = 10.0
ENGAGE_FULL = 40.0


class ElbowContact:
    """The elbow's contact for one skin (module doc).

    rest_points (n, 3); edges (e, 2) unique undirected; shoulder, elbow, wrist (3,): the GH,
    UH and RA joints' rest positions; child_weight (n,): each vertex's skinning weight on the
    joints that move with the forearm; limb_weight (n,): its weight on GH and every joint below
    it. ``rows``: the forearm vertices that may take part (empty: apply returns its input).
    """

    def __init__(self, rest_points: np.ndarray, edges: np.ndarray, shoulder: np.ndarray, elbow: np.ndarray,
                 wrist: np.ndarray, child_weight: np.ndarray, limb_weight: np.ndarray, *, reach: float = REACH,
                 width_radii: float = WIDTH_RADII, gap_edges: float = GAP_EDGES, cell_edges: float = CELL_EDGES,
                 threshold_slope: float = THRESHOLD_SLOPE):
        rest = np.asarray(rest_points, dtype=np.float64).reshape(-1, 3)
        self.rest = rest
        shoulder, elbow, wrist = (np.asarray(x, dtype=np.float64) for x in (shoulder, elbow, wrist))
        child_weight = np.asarray(child_weight, dtype=np.float64)
        limb_weight = np.asarray(limb_weight, dtype=np.float64)
        self.origin, self.elbow, self.wrist = shoulder, elbow, wrist
        self.length = float(np.linalg.norm(elbow - shoulder))
        self.axis = (elbow - shoulder) / self.length
        self.tolerance = TOLERANCE * max(1.0, float(np.abs(np.stack([shoulder, elbow, wrist])).max()))
        along = (rest - shoulder) @ self.axis / self.length
        wall = (child_weight < 0.5) & (limb_weight >= 0.5) & (along > -WALL_ENDS) & (along < 1.0 + WALL_ENDS)
        edges = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
        near_elbow = np.linalg.norm(rest - elbow, axis=1) < reach * self.length
        arm = (wall | near_elbow)[edges].all(axis=1)
        edge = float(np.median(np.linalg.norm(rest[edges[arm, 0]] - rest[edges[arm, 1]], axis=1))) if arm.any() else 0.0
        self.wall = np.flatnonzero(wall)
        self.rows = np.flatnonzero((child_weight >= 0.5) & near_elbow)
        if self.wall.size == 0 or self.rows.size == 0 or edge <= 0.0:
            self.rows = np.zeros(0, dtype=np.int64)
            return
        self.edge = edge
        radial = (rest[self.wall] - shoulder) - np.outer((rest[self.wall] - shoulder) @ self.axis, self.axis)
        distance = np.linalg.norm(radial, axis=1)
        self.width = width_radii * float(np.median(distance))
        if not 0.0 <= gap_edges * edge < self.width:
            raise ValueError(f"gap_edges {gap_edges} must lie in [0, the layer's depth / the median edge)")
        self.gap_share = gap_edges * edge / self.width
        self.cell = cell = cell_edges * edge
        self.u_low = float(along[self.wall].min()) * self.length
        self.u_cells = max(2, int(np.ceil((float(along[self.wall].max()) * self.length - self.u_low) / cell)) + 1)
        # the forearm vertices whose rest clearance may be small (within the wall's extent along
        # the axis) and, for each forearm vertex, those within the layer's depth (over
        # THRESHOLD_SLOPE) of it: its threshold is at most theirs plus THRESHOLD_SLOPE times the
        # distance, so that neighbours' thresholds differ by at most that much
        rest_u = along[self.rows]
        self.band = np.flatnonzero(rest_u < float(along[self.wall].max()) + edge / self.length)
        # the pairs grouped by row: pair_rows[k]'s band partners are pair_band[pair_starts[k]:
        # pair_starts[k + 1]] (int32: a band index), at pair_distance (times the slope; float32,
        # a bound on how fast thresholds may change, far coarser than its rounding); a skin
        # subdivided twice has millions of pairs, so no per-pair row index is kept
        self.pair_rows = self.pair_starts = np.zeros(0, dtype=np.int64)
        self.pair_band = np.zeros(0, dtype=np.int32)
        self.pair_distance = np.zeros(0, dtype=np.float32)
        if self.band.size and threshold_slope > 0.0:
            pairs = cKDTree(rest[self.rows]).sparse_distance_matrix(
                cKDTree(rest[self.rows[self.band]]), self.width / threshold_slope, output_type="coo_matrix")
            order = np.argsort(pairs.row, kind="stable")
            pair_row = pairs.row[order]
            if pair_row.size:
                self.pair_starts = np.flatnonzero(np.r_[True, pair_row[1:] != pair_row[:-1]])
                self.pair_rows = pair_row[self.pair_starts].astype(np.int64)
            self.pair_band = pairs.col[order].astype(np.int32)
            self.pair_distance = (threshold_slope * pairs.data[order]).astype(np.float32)
            del pairs, pair_row, order
        radius = float(distance.max())
        self.v_low = -radius - cell
        self.v_cells = max(2, int(np.ceil(2.0 * (radius + cell) / cell)) + 1)

    def engagement(self, wrist_now: np.ndarray) -> float:
        """The share in [0, 1] of the contact's move at the elbow's bend from rest (ENGAGE_FROM,
        ENGAGE_FULL), wrist_now (3,) in the humerus's rest frame: a smoothstep in the angle."""
        now, rest = wrist_now - self.elbow, self.wrist - self.elbow
        cosine = float(now @ rest) / float(np.linalg.norm(now) * np.linalg.norm(rest))
        bend = float(np.degrees(np.arccos(np.clip(cosine, -1.0, 1.0))))
        x = min(max((bend - ENGAGE_FROM) / (ENGAGE_FULL - ENGAGE_FROM), 0.0), 1.0)
        return x * x * (3.0 - 2.0 * x)

    def direction(self, wrist_now: np.ndarray) -> np.ndarray | None:
        """(3,) unit push direction in the humerus's rest frame: the forearm's direction (UH ->
        RA, wrist_now carried into that frame) less its part along the humerus; None where the
        forearm lies within FOLDED_SINE of the humerus's line."""
        forearm = wrist_now - self.elbow
        n = forearm - (forearm @ self.axis) * self.axis
        length = float(np.linalg.norm(n))
        if length <= FOLDED_SINE * float(np.linalg.norm(forearm)):
            return None
        return n / length

    def _grid(self, points: np.ndarray, lateral: np.ndarray, normal: np.ndarray):
        """(u, v, h) of (k, 3) humerus-rest-frame points: along the axis, across it (lateral), along n."""
        d = points - self.origin
        return d @ self.axis - self.u_low, d @ lateral - self.v_low, d @ normal

    def _heights(self, u, v, h):
        """(front, back) (u_cells, v_cells) height fields of wall points: each cell's largest
        (smallest) h over it and its 8 neighbours; -inf (+inf) where none."""
        i = np.clip(np.floor(u / self.cell).astype(np.int64), 0, self.u_cells - 1)
        j = np.clip(np.floor(v / self.cell).astype(np.int64), 0, self.v_cells - 1)
        flat = i * self.v_cells + j
        out = []
        for sign in (1.0, -1.0):
            cells = np.full(self.u_cells * self.v_cells, -np.inf)
            np.maximum.at(cells, flat, sign * h)
            cells = cells.reshape(self.u_cells, self.v_cells)
            rows = cells.copy()
            rows[1:] = np.maximum(rows[1:], cells[:-1])
            rows[:-1] = np.maximum(rows[:-1], cells[1:])
            full = rows.copy()
            full[:, 1:] = np.maximum(full[:, 1:], rows[:, :-1])
            full[:, :-1] = np.maximum(full[:, :-1], rows[:, 1:])
            out.append(sign * full)
        return out[0], out[1]

    def _at(self, cells: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Bilinear value between cell centres at (u, v); not finite where a corner cell is empty
        or off the grid."""
        a = u / self.cell - 0.5
        b = v / self.cell - 0.5
        i0 = np.floor(a).astype(np.int64)
        j0 = np.floor(b).astype(np.int64)
        fa, fb = a - i0, b - j0
        inside = (i0 >= 0) & (i0 + 1 < self.u_cells) & (j0 >= 0) & (j0 + 1 < self.v_cells)
        i0 = np.clip(i0, 0, self.u_cells - 2)
        j0 = np.clip(j0, 0, self.v_cells - 2)
        with np.errstate(invalid="ignore"):
            value = ((1 - fa) * ((1 - fb) * cells[i0, j0] + fb * cells[i0, j0 + 1])
                     + fa * ((1 - fb) * cells[i0 + 1, j0] + fb * cells[i0 + 1, j0 + 1]))
        return np.where(inside, value, np.nan)

    def apply(self, points: np.ndarray, humerus: np.ndarray, forearm: np.ndarray, wrist_now: np.ndarray) -> np.ndarray:
        """(n, 3) points with the forearm's skin outside the upper arm's front (module doc);
        humerus (4, 4): the GH joint's skinning transform this frame (row vectors: rest @
        M[:3, :3] + M[3, :3]); wrist_now (3,): the RA joint's position now, in the points' space.
        Returns ``points`` itself when no forearm vertex is closer than its threshold."""
        if self.rows.size == 0:
            return points
        rotation, translation = humerus[:3, :3], humerus[3, :3]
        inverse = np.linalg.inv(rotation)
        wrist = (np.asarray(wrist_now, dtype=np.float64) - translation) @ inverse
        normal = self.direction(wrist)
        share = self.engagement(wrist)
        if normal is None or share <= 0.0:
            return points
        lateral = np.cross(self.axis, normal)
        along_now = (wrist - self.elbow) / np.linalg.norm(wrist - self.elbow)
        # the rest pose's clearances along this frame's direction: the thresholds
        wall_rest = self._grid(self.rest[self.wall], lateral, normal)
        u, v, h = self._grid(self.rest[self.rows], lateral, normal)
        # behind the rest fields' middle at rest (the back of the elbow): never this contact's
        front, back = self._heights(*wall_rest)
        top, bottom = self._at(front, u, v), self._at(back, u, v)
        with np.errstate(invalid="ignore"):
            taking = ~np.isfinite(top) | (h > 0.5 * (top + bottom))
        clearance = h - top
        covered = np.isfinite(clearance)
        offset = np.where(covered, np.minimum(clearance, 0.0), 0.0)
        threshold = np.where(covered, np.clip(clearance - offset, 0.0, self.width), self.width)
        if self.pair_rows.size:
            candidate = threshold[self.band][self.pair_band] + self.pair_distance
            lowest = np.minimum.reduceat(candidate, self.pair_starts)
            threshold[self.pair_rows] = np.minimum(threshold[self.pair_rows], lowest)
        wall = (points[self.wall] - translation) @ inverse
        front, back = self._heights(*self._grid(wall, lateral, normal))
        local = (points[self.rows] - translation) @ inverse
        u, v, h = self._grid(local, lateral, normal)
        top, bottom = self._at(front, u, v), self._at(back, u, v)
        # the side that meets the front: the humerus's side of the forearm's line, now or in
        # the forearm's rest frame (skin that skinning folded past the line counts on the side
        # it came from), or in front of the wall's middle
        toward = -self.axis - (-self.axis @ along_now) * along_now
        facing = (local - self.elbow) @ toward > 0.0
        toward = (toward @ rotation) @ np.linalg.inv(np.asarray(forearm, dtype=np.float64)[:3, :3])
        facing |= (self.rest[self.rows] - self.elbow) @ toward > 0.0
        with np.errstate(invalid="ignore"):
            s = h - top - offset
            facing |= h > 0.5 * (top + bottom)
            near = np.flatnonzero(taking & facing & (s < threshold - self.tolerance) & (h > bottom))
        if near.size == 0:
            return points
        tau = threshold[near]
        g, s = self.gap_share * tau, s[near]
        mapped = g.copy()
        layer = tau > g  # (a vertex with no rest clearance is held at its rest depth)
        mapped[layer] += (tau - g)[layer] * np.exp((s - tau)[layer] / (tau - g)[layer])
        moved = local[near] + np.outer(share * (mapped - s), normal)
        out = np.array(points, dtype=np.float64, copy=True)
        out[self.rows[near]] = moved @ rotation + translation
        return out
