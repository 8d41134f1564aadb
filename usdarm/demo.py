"""`usdarm demo`: the whole flow on the built-in sample, printing each file it writes.

sample -> bind -> bake -> check -> render (rest and full-flexion PNGs, a GIF of
the bake, the muscle-volume plot), then the flex variant (`usdarm sample --flex`):
the elbow held at 90 degrees, the biceps relaxed beside fully active. Every step is the same library call the
matching subcommand makes, so the demo is also a smoke test of the pipeline.
"""

from __future__ import annotations

import logging
from pathlib import Path

from . import bake, check, files, show
from .sample_arm import motion as sample_motion, stage as sample
from .errors import UsdArmError

log = logging.getLogger("usdarm")


def demo_times(frames: int | None) -> list[float] | None:
    """None (every frame), or ``frames`` whole frames spread over the whole motion, first and last included."""
    if frames is None:
        return None
    first, last = sample_motion.FIRST_FRAME, sample_motion.LAST_FRAME
    if frames < 1:
        raise UsdArmError("", "", f"--frames must be >= 1, got {frames}")
    if frames == 1:
        return [float(first)]
    return sorted({float(round(first + (last - first) * i / (frames - 1))) for i in range(frames)})


def _nearest(times: list[float], wanted: float) -> float:
    return min(times, key=lambda t: (abs(t - wanted), t))


def _written_and_bound(folder: Path, stem: str, write):
    """Write ``stem``.usda with ``write(path)`` and bind it to ``stem``_bound.usda; yields each
    path as it is written and returns both."""
    rig_path = folder / f"{stem}.usda"
    with files.atomic_output(rig_path, inputs=[]) as tmp:
        write(tmp)
    yield rig_path
    bound_path = folder / f"{stem}_bound.usda"
    bake.bind_file(rig_path, bound_path)
    yield bound_path
    return rig_path, bound_path


def run_demo(folder: Path, *, frames: int | None = None, progress: bool = True):
    """Run the demo into ``folder``; yields each path as it is written."""
    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise UsdArmError("", "", "exists and is not a folder", file=str(folder))
    folder.mkdir(parents=True, exist_ok=True)

    rig_path, bound_path = yield from _written_and_bound(folder, "arm", sample.write_sample)

    baked_path = folder / "arm_baked.usdc"
    report = bake.bake_file(bound_path, baked_path, times=demo_times(frames), progress=progress)
    for line in report.summary_lines():
        log.info(line)
    yield baked_path

    findings = check.check_file(baked_path)
    errors = [f for f in findings if f.severity == "ERROR"]
    for finding in findings:
        log.info("check: %s", finding)
    if errors:
        raise UsdArmError("", "", f"usdarm check found {len(errors)} errors in the bake; first: {errors[0]}",
                          file=str(baked_path))
    log.info("check: %s is clean (%d warnings)", baked_path.name, len(findings))

    rest_png = folder / "arm_rest.png"
    show.render_file(baked_path, rest_png, frame=sample_motion.FIRST_FRAME, view="three-quarter", progress=False)
    yield rest_png
    last = report.times[-1]
    flex_time = _nearest(report.times, sample_motion.FULL_FLEXION_FRAME)
    flex_png = folder / "arm_flexion.png"
    show.render_file(baked_path, flex_png, frame=flex_time, view="three-quarter", progress=False)
    yield flex_png
    if sample_motion.FULL_ABDUCTION_FRAME <= last:
        abduction_png = folder / "arm_abduction.png"
        show.render_file(baked_path, abduction_png, frame=float(sample_motion.FULL_ABDUCTION_FRAME), view="front",
                         progress=False)
        yield abduction_png
    gif = folder / "arm.gif"
    show.render_file(baked_path, gif, view="three-quarter", size=480, progress=progress)
    yield gif

    from . import render

    plot = folder / "muscle_volumes.png"
    rest = dict(zip(report.muscle_names, report.rest_volumes))
    volumes = {name: report.volumes[:, m] for m, name in enumerate(report.muscle_names)}
    render.plot_volumes(report.times, volumes, plot, rest=rest, title="muscle volume drift from rest (true volume held)")
    yield plot
    if report.paper_volumes is not None:
        paper_plot = folder / "muscle_volumes_paper_rule.png"
        paper = {name: report.paper_volumes[:, m] for m, name in enumerate(report.muscle_names)}
        render.plot_volumes(report.times, paper, paper_plot, rest=rest,
                            title="muscle volume drift from rest (the paper's rule alone)")
        yield paper_plot
    yield from _flex_demo(folder)


def _flex_demo(folder: Path):
    """The flex variant: written, bound, and drawn relaxed beside fully active."""
    from . import flex
    from .sample_arm import flex as sample_flex

    _, bound_path = yield from _written_and_bound(folder, "arm_flex", sample_flex.write_flex_sample)
    png = folder / "arm_flex.png"
    flex.render_flex(bound_path, png, (flex.RISE[0], flex.RISE[1]),
                     titles=("biceps relaxed (activation 0)", "biceps flexed (activation 1)"))
    yield png
