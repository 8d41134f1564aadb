"""Pose tables stored by `usdarm bind` (its default): a bake of the bound layer interpolates them
(no tabulation), within the stored offsets' quantization of `bake --pose-tables`; a chunk of the
shot restores the same tables; an edited muscle's stored table goes stale (one warning, exact
hold)."""

import logging

import numpy as np
import pytest
from pxr import Sdf, Usd

from usdarm import bake, muscle_tables, tokens
from usdarm.rig import Rig

from small_rigs import make_tube_rig

FRAMES = 5
MUSCLES = ("Biceps", "Chain", "Sheet")
TABULATED = ("Chain", "Sheet")  # the ellipsoid's hold is analytic: no table


@pytest.fixture(scope="module")
def layers(tmp_path_factory):
    """(folder, tube rig, bound layer without tables, bound layer with them)."""
    folder = tmp_path_factory.mktemp("stored_tables")
    tube = folder / "tube.usda"
    make_tube_rig(tube, frames=FRAMES, flex_deg=90.0)
    plain, tabled = folder / "bound.usdc", folder / "bound_tables.usdc"
    bake.bind_file(tube, plain)
    bake.bind_file(tube, tabled, pose_tables=True)
    return folder, tube, plain, tabled


def _points(path, prim_path):
    """{time: (n, 3) float32 points} of a baked prim."""
    stage = Usd.Stage.Open(str(path))
    attribute = stage.GetPrimAtPath(prim_path).GetAttribute("points")
    return {t: np.asarray(attribute.Get(t), dtype=np.float32) for t in attribute.GetTimeSamples()}


def _offset_scale(path, name):
    layer = Sdf.Layer.FindOrOpen(str(path))
    return layer.GetAttributeAtPath(f"/Arm/Muscles/{name}.{tokens.POSE_TABLE_OFFSET_SCALE}").default


def test_quantized_offsets_lie_within_half_a_step():
    offsets = np.random.default_rng(3).normal(scale=0.02, size=(7, 50, 3)).astype(np.float32)
    steps, scale = muscle_tables.quantize_offsets(offsets)
    assert scale == pytest.approx(np.abs(offsets).max() / muscle_tables.OFFSET_LEVELS)
    assert np.abs(steps).max() == muscle_tables.OFFSET_LEVELS and steps.dtype == np.int32
    assert np.abs(steps * scale - offsets).max() <= 0.5 * scale * (1 + 1e-9)


def test_the_bound_layer_carries_a_table_per_chain_and_sheet(layers):
    _, _, plain, tabled = layers
    rig = Rig(Usd.Stage.Open(str(tabled)))
    stored = {m.spec.name: m.stored_pose_table for m in rig.muscles}
    assert stored["Biceps"] is None and all(stored[name] is not None for name in TABULATED)
    assert all(m.stored_pose_table is None for m in Rig(Usd.Stage.Open(str(plain))).muscles)


def test_a_bake_of_stored_tables_is_bake_pose_tables_within_the_quantization(layers, monkeypatch):
    """Every preview coordinate within (1 + sqrt 3) / 2 quantization steps (+ the float32 output's
    rounding) of `bake --pose-tables`'s: the interpolated offsets within half a step per
    coordinate, and the common distance preview.match_volume then offsets the points by within
    the volume that error changes over dV/dd, at most sqrt 3 / 2 steps; the skin the same (stored
    scales are doubles); and no tabulation."""
    folder, _, plain, tabled = layers
    per_run = folder / "per_run.usdc"
    bake.bake_file(plain, per_run, progress=False, pose_tables=True)

    def no_tabulation(*args, **kwargs):
        raise AssertionError("tabulated again")

    monkeypatch.setattr(muscle_tables, "tabulate", no_tabulation)
    stored = folder / "stored.usdc"
    bake.bake_file(tabled, stored, progress=False)
    for name in TABULATED:
        step = _offset_scale(tabled, name)
        ours, theirs = _points(stored, f"/Arm/MusclePreviews/{name}"), _points(per_run, f"/Arm/MusclePreviews/{name}")
        assert ours.keys() == theirs.keys() and len(ours) == FRAMES
        worst = 0.0
        for t in ours:
            rounding = np.spacing(np.maximum(np.abs(ours[t]), np.abs(theirs[t])))
            error = np.abs(ours[t].astype(np.float64) - theirs[t])
            assert np.all(error <= 0.5 * (1.0 + np.sqrt(3.0)) * step * 1.01 + rounding), (name, t)
            worst = max(worst, float(error.max()))
        assert worst > 0.0  # the quantization is there to bound
    exact = folder / "exact.usdc"
    bake.bake_file(plain, exact, progress=False)
    chain = _points(exact, "/Arm/MusclePreviews/Chain")
    assert any(not np.array_equal(chain[t], _points(stored, "/Arm/MusclePreviews/Chain")[t]) for t in chain)
    skin_ours, skin_theirs = _points(stored, "/Arm/Skin"), _points(per_run, "/Arm/Skin")
    assert all(np.array_equal(skin_ours[t], skin_theirs[t]) for t in skin_ours)


def test_a_chunk_restores_the_shots_tables(layers):
    """A chunk of frames (as a farm bake's) bakes what the whole bake does at those frames."""
    folder, _, _, tabled = layers
    whole, chunk = folder / "whole.usdc", folder / "chunk.usdc"
    bake.bake_file(tabled, whole, progress=False)
    bake.bake_file(tabled, chunk, progress=False, start=2, end=3)
    for name in MUSCLES:
        ours, theirs = _points(chunk, f"/Arm/MusclePreviews/{name}"), _points(whole, f"/Arm/MusclePreviews/{name}")
        assert sorted(ours) == [2.0, 3.0]
        assert all(np.array_equal(ours[t], theirs[t]) for t in ours)


def test_an_edited_muscle_s_table_goes_stale(layers, caplog):
    folder, _, _, tabled = layers
    edited = folder / "edited.usda"
    layer = Sdf.Layer.CreateNew(str(edited))
    layer.subLayerPaths.append(tabled.name)
    layer.Save()
    stage = Usd.Stage.Open(str(edited))
    stage.GetPrimAtPath("/Arm/Muscles/Chain").GetAttribute(tokens.RADII).Set([1.2, 1.5, 1.0])
    stage.GetRootLayer().Save()
    from usdarm import binding

    with caplog.at_level(logging.WARNING, logger="usdarm"):
        restored = muscle_tables.restore(binding.bind(Rig(Usd.Stage.Open(str(edited)))))
    tables = {m.spec.name: m.table for m in restored.muscles}
    assert tables["Chain"] is None and tables["Sheet"] is not None
    stale = [r for r in caplog.records if "stored pose table" in r.getMessage()]
    assert len(stale) == 1 and "/Arm/Muscles/Chain" in stale[0].getMessage()
    # another animation: every table stale
    unedited = binding.bind(Rig(Usd.Stage.Open(str(tabled))))
    times = unedited.rig.time_codes()
    assert all(m.table is not None for m in muscle_tables.restore(unedited).muscles if m.spec.name in TABULATED)
    assert all(m.table is None for m in muscle_tables.restore(unedited, times[:-1]).muscles)
    assert all(m.table is None for m in muscle_tables.restore(unedited, volume_mode="paperRule").muscles)


def test_usdarm_bind_stores_tables_unless_told_not_to(layers):
    """`usdarm bind` stores the tables by default (the layer bind_file(pose_tables=True) writes);
    --no-pose-tables writes the binding alone (bind_file's default)."""
    from usdarm import cli

    folder, tube, plain, tabled = layers
    default, without = folder / "cli_default.usdc", folder / "cli_without.usdc"
    assert cli.main(["bind", str(tube), "-o", str(default), "-q"]) == 0
    assert cli.main(["bind", str(tube), "-o", str(without), "-q", "--no-pose-tables"]) == 0
    for path, expected in ((default, tabled), (without, plain)):
        ours = {m.spec.name: m.stored_pose_table for m in Rig(Usd.Stage.Open(str(path))).muscles}
        theirs = {m.spec.name: m.stored_pose_table for m in Rig(Usd.Stage.Open(str(expected))).muscles}
        assert ours.keys() == theirs.keys()
        for name in ours:
            assert (ours[name] is None) == (theirs[name] is None), (path.name, name)
            if ours[name] is not None:
                assert ours[name].key == theirs[name].key
                assert np.array_equal(ours[name].offsets, theirs[name].offsets)
                assert np.array_equal(ours[name].scales, theirs[name].scales)


def test_a_restored_table_keeps_the_stored_steps_once(layers):
    """A restored table holds its preview offsets once, as the stored int16 steps (no float copy
    beside them, half the authored int32), and blends a node's offsets as steps * offsetScale
    rounded to float32."""
    from usdarm import binding

    _, _, _, tabled = layers
    restored = muscle_tables.restore(binding.bind(Rig(Usd.Stage.Open(str(tabled)))))
    for muscle in restored.muscles:
        if muscle.spec.name not in TABULATED:
            continue
        table, stored = muscle.table, muscle.muscle.stored_pose_table
        assert table.offsets.dtype == np.int16 and stored.offsets.dtype == np.int16
        assert np.shares_memory(table.offsets, stored.offsets)
        assert table.nbytes == (table.scales.nbytes + table.volumes.nbytes + table.paper_volumes.nbytes
                                + 2 * 3 * table.grid.nodes * len(muscle.preview.rest_points))
        scale = _offset_scale(tabled, muscle.spec.name)
        assert table.offset_scale == scale
        largest = int(np.argmax(np.abs(table.offsets).reshape(table.grid.nodes, -1).max(axis=1)))
        assert np.abs(table.offsets[largest]).max() == muscle_tables.OFFSET_LEVELS
        for node in (0, largest):
            expected = (table.offsets[node].astype(np.float64) * scale).astype(np.float32)
            offsets = table.node_offsets(node)
            assert offsets.dtype == np.float32 and np.array_equal(offsets, expected)
