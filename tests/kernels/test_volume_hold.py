"""Holding a muscle's rest volume by scaling its radii (usdarm.kernels.volume_hold).

Run as a script for the drift table at the design's resolution (120):
    python -m tests.kernels.test_volume_hold
"""

import numpy as np
import pytest

from usdarm.kernels.polygonize import true_volume
from usdarm.kernels.preview import make_preview, move_preview, preview_volume
from usdarm.kernels.volume_hold import HOLD_METHODS, hold_volume

from .shapes import MEASURE_RESOLUTION, PREVIEW_RESOLUTION, flexed_chain, stretched


def test_ellipsoid_paper_rule_is_exact():
    """The paper's rule maps the ellipsoid affinely with det 1: the preview keeps its volume to
    rounding and the true volume within the measurement error."""
    for factor in (0.7, 1.3):
        rest, now = stretched("ellipsoid", factor)
        preview = make_preview(rest, PREVIEW_RESOLUTION)
        _, volume = preview_volume(preview, rest, now)
        assert volume == pytest.approx(preview.rest_volume, rel=1e-9)
        drift = true_volume(now, MEASURE_RESOLUTION) / true_volume(rest, MEASURE_RESOLUTION) - 1
        assert abs(drift) < 0.005  # the measurement's own error at this resolution


FACTORS = (0.7, 0.85, 1.15, 1.3)


@pytest.mark.parametrize("method", HOLD_METHODS)
@pytest.mark.parametrize("kind", ["ellipsoid", "chain", "sheet"])
def test_hold_volume_under_stretch(kind, method):
    """Correction on: the TRUE volume (re-polygonized finer) stays within 1 % from 0.7x to 1.3x.
    The paper's rule alone drifts; for the blended kinds by more than 5 % at the extremes, so
    the test would catch a correction that does nothing."""
    rest, _ = stretched(kind, 1.0)
    preview = make_preview(rest, PREVIEW_RESOLUTION)
    rest_true = true_volume(rest, MEASURE_RESOLUTION)
    rows = []
    for factor in FACTORS:
        _, now = stretched(kind, factor)
        held = hold_volume(preview, rest, now, method=method)
        assert held.method == method
        assert held.converged
        if kind == "ellipsoid":
            assert held.scale == pytest.approx(1.0, abs=1e-12)  # analytic: the paper's rule
        else:
            assert abs(held.volume / preview.rest_volume - 1.0) <= 1e-3
        np.testing.assert_allclose(held.points, move_preview(preview, rest, held.shape))
        paper = true_volume(now, MEASURE_RESOLUTION) / rest_true - 1.0
        corrected = true_volume(held.shape, MEASURE_RESOLUTION) / rest_true - 1.0
        rows.append((factor, paper, corrected, held.scale, held.evaluations))
        assert abs(corrected) < 0.01, f"{kind} {factor}x: true volume drift {corrected:+.2%}"
        if kind != "ellipsoid" and factor in (0.7, 1.3):
            assert abs(paper) > 0.05, f"{kind} {factor}x: paper drift only {paper:+.2%}"
    print(f"\n{kind} ({method}): factor, paper-rule drift, corrected drift, scale, evaluations")
    for row in rows:
        factor, paper, corrected, scale, evaluations = row
        print(f"  {factor:.2f}x  {100 * paper:+7.2f}%  {100 * corrected:+6.3f}%  "
              f"s={scale:.4f}  {evaluations}")


def test_hold_volume_scales_the_right_sizes():
    for kind in ("ellipsoid", "chain", "sheet"):
        rest, now = stretched(kind, 0.75)
        held = hold_volume(make_preview(rest, 24), rest, now)
        if kind == "ellipsoid":
            np.testing.assert_allclose(held.shape.axes, now.axes * [1, held.scale, held.scale])
        else:
            np.testing.assert_allclose(held.shape.radii, now.radii * held.scale)
            assert held.scale < 0.97  # compressing a blended muscle inflates it: radii shrink
            assert held.paper_volume > 1.05 * make_preview(rest, 24).rest_volume


def test_hold_volume_on_a_flexed_chain():
    """A chain bent 90 degrees by its insertion joint (rigid blend): the default measure still
    holds the true volume within 1 % (the preview measure is off by about 3 % here: its
    constant topology folds inside the bend)."""
    rest, now = flexed_chain(90)
    preview = make_preview(rest, PREVIEW_RESOLUTION)
    held = hold_volume(preview, rest, now)
    rest_true = true_volume(rest, MEASURE_RESOLUTION)
    assert held.converged
    assert abs(true_volume(held.shape, MEASURE_RESOLUTION) / rest_true - 1.0) < 0.01


@pytest.mark.parametrize("method", HOLD_METHODS)
@pytest.mark.parametrize("kind", ["ellipsoid", "chain", "sheet"])
def test_hold_without_points_is_the_same_hold(kind, method):
    """with_points=False (a hold for the skin alone) gives the same shape, scale and volumes,
    and no preview points unless the measure moved the preview ("preview")."""
    rest, now = stretched(kind, 1.3)
    preview = make_preview(rest, 24)
    full = hold_volume(preview, rest, now, method=method)
    bare = hold_volume(preview, rest, now, method=method, with_points=False)
    assert (bare.scale, bare.volume, bare.paper_volume, bare.evaluations) == (
        full.scale, full.volume, full.paper_volume, full.evaluations)
    np.testing.assert_array_equal(bare.shape.radii if kind != "ellipsoid" else bare.shape.axes,
                                  full.shape.radii if kind != "ellipsoid" else full.shape.axes)
    if method == "preview":
        np.testing.assert_array_equal(bare.points, full.points)
    else:
        assert bare.points is None and full.points.shape == preview.rest_points.shape


if __name__ == "__main__":  # the drift tables at the design's resolution (120)
    import time

    def report(label, rest, now, preview, rest_true):
        paper = true_volume(now) / rest_true - 1.0
        cells = [f"{label:26s} paper rule {100 * paper:+8.3f}%"]
        for method in HOLD_METHODS:
            start = time.perf_counter()
            held = hold_volume(preview, rest, now, method=method)
            seconds = time.perf_counter() - start
            corrected = true_volume(held.shape) / rest_true - 1.0
            cells.append(f"{method}: {100 * corrected:+7.3f}% s={held.scale:.4f} "
                         f"n={held.evaluations} {1e3 * seconds:4.0f} ms")
        print("   ".join(cells))

    for kind, factors in (("ellipsoid", (0.7, 0.8, 1.3)), ("chain", (0.7, 0.85, 1.15, 1.3)),
                          ("sheet", (0.7, 0.75, 1.25, 1.3))):
        rest, _ = stretched(kind, 1.0)
        preview = make_preview(rest)
        rest_true = true_volume(rest)
        print(f"{kind}: {len(preview.rest_points)} preview vertices; true volume drift at 120")
        for factor in factors:
            report(f"  {factor:.2f}x origin->insertion", rest, stretched(kind, factor)[1], preview, rest_true)
    rest, _ = flexed_chain(0)
    preview = make_preview(rest)
    rest_true = true_volume(rest)
    print("chain flexed about its middle (rigidBlend)")
    for degrees in (30, 60, 90, 130):
        report(f"  {degrees:3d} degrees", rest, flexed_chain(degrees)[1], preview, rest_true)
