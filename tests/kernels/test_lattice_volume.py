"""The lattice volume measure V(s) (usdarm.kernels.lattice_volume)."""

import numpy as np
import pytest

from usdarm.kernels import lattice_volume as klattice
from usdarm.kernels.lattice_volume import LATTICE_REACH, LatticeVolume
from usdarm.kernels.preview import make_preview

from .shapes import folding_muscles


@pytest.mark.parametrize("kind", ["chain", "sheet"])
def test_lattice_volume_shared_crossings_equal_reference(kind):
    """Each lattice edge's crossing computed once and shared by its cut cells: the same volumes,
    bit for bit, as computing it in every cell, at any sequence of scales."""
    rest, now = folding_muscles()[kind]
    spacing = make_preview(rest, 32).lattice_spacing
    fast = LatticeVolume(now, spacing, LATTICE_REACH)
    reference = LatticeVolume(now, spacing, LATTICE_REACH, share_crossings=False)
    for s in (1.0, 0.9, 1.1, 0.97, 1.0, LATTICE_REACH):
        assert fast.volume(s) == reference.volume(s)


def test_lattice_cut_tables_equal_tet_inside():
    """_lattice_volume's per-pattern tables give _tet_inside's fractions bit for bit, for every
    above-pattern of a cell's corners."""
    rng = np.random.default_rng(3)
    te = rng.uniform(0.0, 1.0, len(klattice._KUHN_EDGES))
    for mask in range(256):
        above = np.array([(mask >> c) & 1 == 1 for c in range(8)])
        cut = {e for e, (a, b) in enumerate(klattice._KUHN_EDGES) if above[a] != above[b]}
        count = klattice._CUT_COUNT[mask]
        assert set(klattice._CUT_EDGES[mask, :count].tolist()) == cut
        assert all(above[a] and not above[b] for a, b in klattice._CUT_ENDS[mask, :count])
        for t, tet in enumerate(klattice._KUHN_TETS):
            expected = klattice._tet_inside(above, te, tet, klattice._EDGE_OF)
            kind, edges = klattice._TET_CASE[mask, t], te[klattice._TET_EDGES[mask, t]]
            if kind == 0:
                got = 0.0
            elif kind == 1:
                got = 1.0
            elif kind == 2:
                got = edges[0] * edges[1] * edges[2]
            elif kind == 3:
                got = 1.0 - ((1.0 - edges[0]) * (1.0 - edges[1]) * (1.0 - edges[2]))
            else:
                p1, p2, q1, q2 = edges
                got = p1 * p2 * (1.0 - q2) + p1 * q2 * (1.0 - q1) + q1 * q2
            assert got == expected


def test_lattice_volumes_share_work_arrays():
    """Lattices share their thread's work arrays: interleaved evaluations of two lattices (a
    large one first, so the arrays are bigger than the small one needs) give each one's numbers
    bit for bit as a lattice built and evaluated alone."""
    shapes = folding_muscles()
    chain, sheet = shapes["chain"][1], shapes["sheet"][1]
    spacing = {"chain": make_preview(shapes["chain"][0], 32).lattice_spacing,
               "sheet": make_preview(shapes["sheet"][0], 32).lattice_spacing}
    scales = (1.0, 0.93, 1.1)
    alone = {}
    for name, shape in (("sheet", sheet), ("chain", chain)):
        alone[name] = [LatticeVolume(shape, spacing[name], LATTICE_REACH).volume(s) for s in scales]
    big = LatticeVolume(sheet, spacing["sheet"] / 2.0, LATTICE_REACH)  # grows the work arrays
    big.volume(1.0)
    a = LatticeVolume(sheet, spacing["sheet"], LATTICE_REACH)
    b = LatticeVolume(chain, spacing["chain"], LATTICE_REACH)
    for k, s in enumerate(scales):
        assert b.volume(s) == alone["chain"][k]
        assert a.volume(s) == alone["sheet"][k]
