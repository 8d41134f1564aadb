"""The ``usdarm`` command: parses, calls the library, prints, sets exit codes.

Exit codes: 0 success; 1 ``check`` found errors (or an internal error);
2 bad input or bad arguments (one line naming the file, prim and attribute;
``--debug`` adds the traceback and keeps the exit code); 130 interrupted
(Ctrl-C or SIGTERM). Nothing is written when a command fails.

Every command ends with one closing line on stdout saying what it did
(``check``: ``clean: 0 errors, 0 warnings`` or the counts); warnings go to
stderr as ``usdarm: ...`` lines; ``-q`` leaves only the errors.
"""

from __future__ import annotations

import argparse
import contextlib
import logging
import sys
import textwrap
import traceback
from pathlib import Path

from .errors import UsdArmError

EXIT_OK = 0
EXIT_FINDINGS = 1
EXIT_BAD_INPUT = 2

log = logging.getLogger("usdarm")


class _Parser(argparse.ArgumentParser):
    """argparse that exits 2 with one line (its default also exits 2, but prints usage)."""

    def error(self, message):  # noqa: D401 - argparse's API
        self.print_usage(sys.stderr)
        self.exit(EXIT_BAD_INPUT, f"usdarm: error: {message}\n")


def _sub(subparsers, name: str, help_text: str, example: str, description: str = "") -> argparse.ArgumentParser:
    parser = subparsers.add_parser(
        name,
        help=help_text,
        description=(description or help_text),
        epilog="example:\n" + textwrap.indent(example, "  "),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--debug", action="store_true", help="show a traceback on errors")
    parser.add_argument("-q", "--quiet", action="store_true",
                        help="print only errors: no progress bar, warnings or closing line")
    return parser


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="usdarm",
        description="Anatomically based arm rig for USD: bind, bake, check and render a skeleton, "
        "soft-object muscles and skin (Min et al. 2000).",
        epilog="Run `usdarm demo -o demo` for the whole flow on the built-in sample.",
    )
    parser.add_argument("--version", action="version", version=f"usdarm {__import__('usdarm').__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True

    p = _sub(sub, "sample", "write the built-in sample arm rig", "usdarm sample -o arm.usda")
    p.add_argument("-o", "--output", required=True, type=Path, help="layer to write (.usda or .usdc)")
    p.add_argument("--flex", action="store_true",
                   help="the flex variant: the elbow held at 90 degrees while the biceps's arm:activation "
                        "goes 0 -> 1 -> 0 (frames 6, 24, 42)")

    p = _sub(
        sub, "bind", "bind the skin to joints and muscles, as a layer over the input",
        "usdarm bind arm.usda -o arm_bound.usdc\nusdarm bind arm.usda -o arm_bound.usdc --rebind\n"
        "usdarm bind arm.usda -o arm_bound.usda --no-pose-tables",
        "Author UsdSkel jointIndices/jointWeights (the paper's face-to-joint binding) and the skin's "
        "muscle binding primvars in a new layer that sublayers INPUT; INPUT is never modified.",
    )
    p.add_argument("input", type=Path, help="input stage")
    p.add_argument("-o", "--output", required=True, type=Path, help="layer to write (.usda or .usdc)")
    p.add_argument("--rebind", action="store_true", help="replace existing UsdSkel weights with the paper's binding")
    p.add_argument("--pose-tables", action=argparse.BooleanOptionalAction, default=True,
                   help="tabulate every chain's and sheet's state over the stage's animation and store the tables "
                        "with the binding, so that a bake (and every farm chunk) of OUTPUT interpolates them "
                        "instead of holding each frame exactly (default; several MB: write OUTPUT as .usdc); "
                        "--no-pose-tables: the binding alone, and a bake holds every frame exactly")

    p = _sub(
        sub, "bake", "bake time-sampled skin and muscle points into a layer over the input",
        "usdarm bake arm.usda -o arm_baked.usdc\nusdarm bake arm.usda -o shot.usda --start 0 --end 24",
        "Evaluate every time sample in range (authored animation samples and whole frames) and write "
        "the skin's points and extent, muscle preview meshes and muscle volumes into a new layer that "
        "sublayers INPUT. The write is atomic and INPUT is never modified.",
    )
    p.add_argument("input", type=Path, help="input stage (bound or not: unbound skins are bound on the fly)")
    p.add_argument("-o", "--output", required=True, type=Path, help="layer to write (.usda or .usdc)")
    p.add_argument("--start", type=float, default=None, help="first time code (default: the stage's start)")
    p.add_argument("--end", type=float, default=None, help="last time code (default: the stage's end)")
    p.add_argument(
        "--volume-mode", choices=["auto", "trueVolume", "paperRule"], default="auto",
        help="override every muscle's arm:volumeMode (default: as authored)",
    )
    p.add_argument("--previews", choices=["animated", "rest", "none"], default="animated",
                   help="muscle preview meshes: moved with the muscles, carried at rest by their origin joint, "
                        "or none written (no volumes either); the skin is the same in each")
    p.add_argument("--pose-tables", action="store_true",
                   help="tabulate the muscles' states over the baked poses before the first frame and interpolate "
                        "them (what a bake of a layer `usdarm bind` wrote does with its stored tables)")
    p.add_argument("--chunk-frames", type=int, default=None, metavar="N",
                   help="bake in chunks of N frames on Dask and stitch them with value clips: OUTPUT is a "
                        "small stage whose value clips point at OUTPUT's folder OUTPUT_STEM.chunks/ "
                        "(one layer per chunk, kept beside OUTPUT)")
    p.add_argument("--workers", type=int, default=None, metavar="K",
                   help="local Dask workers for --chunk-frames (default 2; needs --chunk-frames)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS", help="a running Dask scheduler for --chunk-frames")

    p = _sub(
        sub, "stitch", "stitch chunk layers baked separately into one stage (USD value clips)",
        "usdarm bake arm.usda -o chunk_000.usdc --start 0 --end 23\n"
        "usdarm bake arm.usda -o chunk_001.usdc --start 24 --end 48\n"
        "usdarm stitch chunk_000.usdc chunk_001.usdc -o shot.usda",
    )
    p.add_argument("chunks", nargs="+", type=Path, help="chunk layers from `usdarm bake --start --end`")
    p.add_argument("-o", "--output", required=True, type=Path, help="stitched layer to write")

    p = _sub(
        sub, "check", "validate a stage: usd-core's validators plus usdarm's own",
        "usdarm check arm.usda",
        "Print one line per finding, `SEVERITY prim-path[.attribute]: message`. Exit 0 when clean, "
        "1 when errors were found, 2 when the input cannot be read.",
    )
    p.add_argument("input", type=Path, help="stage to check")

    p = _sub(
        sub, "render", "render a stage (baked or not) to PNG, GIF or MP4",
        "usdarm render arm.usda -o rest.png\nusdarm render arm_baked.usdc -o flex.png --frame 24\n"
        "usdarm render arm_baked.usdc -o arm.gif",
    )
    p.add_argument("input", type=Path, help="stage to render")
    p.add_argument("-o", "--output", required=True, type=Path, help=".png (one frame), .gif or .mp4 (the range)")
    p.add_argument("--frame", type=float, default=None, help="time code for a .png (default: the start)")
    p.add_argument("--view", choices=["front", "side", "three-quarter"], default="front", help="camera")
    p.add_argument("--size", type=int, default=800, help="image size in pixels (square)")

    p = _sub(
        sub, "demo", "the whole flow on the built-in sample: sample, bind, bake, check, render",
        "usdarm demo -o demo",
    )
    p.add_argument("-o", "--output", type=Path, default=Path("usdarm_demo"), help="folder to write into")
    p.add_argument("--frames", type=int, default=None, help="bake N frames spread over the whole motion, first and last included (quick look)")

    p = _sub(
        sub, "rig", "fit the sample's muscles to any UsdSkel body, as a layer over the input",
        "usdarm rig body.usda -o body_rigged.usda            # roles guessed from the joint names\n"
        "usdarm rig body.usdc --joint-map map.json --side R -o body_rigged.usda\n"
        "usdarm bake body_rigged.usda -o body_baked.usdc\n"
        'map.json: {"thorax": "Hips/Spine/Chest", "SC": ".../LeftShoulder", "AC": ".../LeftShoulder",\n'
        '           "ST": ".../LeftShoulder", "GH": ".../LeftArm", "UH": ".../LeftForeArm",\n'
        '           "UR": ".../LeftForeArm", "RA": ".../LeftHand"}',
        "Transfer the built-in sample's seven muscles (biceps, triceps: ellipsoids; brachialis, "
        "brachioradialis: linked segments; deltoid, pectoralis major, trapezius: sheets) to INPUT's "
        "skeleton and skin: attachments at landmarks along its bones, sizes from its skin's cross-sections, "
        "every muscle inside the skin at rest. Writes a new layer that sublayers INPUT with the muscles, "
        "the ArmSkeletonAPI roles and the skin's bindings; INPUT's UsdSkel weights stay (--rebind: the "
        "paper's binding) and only the chosen arm's side binds to muscles. Without --joint-map the roles are "
        "guessed from MakeHuman, Mixamo/HumanIK, Rigify or Unreal names; the guess is printed, and an unsure "
        "guess stops with exit code 2.",
    )
    p.add_argument("input", type=Path, help="UsdSkel stage: SkelRoot, Skeleton, skinned Mesh (any units, Y- or Z-up)")
    p.add_argument("-o", "--output", required=True, type=Path, help="layer to write (.usda or .usdc)")
    p.add_argument("--joint-map", type=Path, default=None, metavar="MAP.json",
                   help="JSON object from the roles thorax, SC, AC, ST, GH, UH, UR, RA to joint paths")
    p.add_argument("--side", choices=["L", "R", "l", "r"], default=None,
                   help="which arm of the character (default: from the map's joint names, else L)")
    p.add_argument("--rebind", action="store_true", help="replace existing UsdSkel weights with the paper's binding")
    p.add_argument("--pose-tables", action="store_true",
                   help="also tabulate every muscle's state over the stage's animation and store the tables "
                        "with the binding, so that a bake (and every farm chunk) of OUTPUT interpolates them "
                        "instead of holding each frame exactly (tens of MB: write OUTPUT as .usdc)")

    p = _sub(
        sub, "import-scan", "make a skin from a 3-D scan (point cloud or mesh), optionally fitted and rigged",
        "usdarm import-scan arm_points.ply -o skin.usda\n"
        "usdarm import-scan scan.obj -o arm.usda --landmarks landmarks.json --meters-per-unit 0.01\n"
        'landmarks.json: {"shoulder": [18, 141, 0], "elbow": [25, 112, 0], "wrist": [31, 88, 0], "side": "L"}',
        "Point clouds (.ply without faces, .xyz, .pts, .txt) are reconstructed into a closed surface "
        "(normals by local planes, oriented by propagation, a signed distance on a grid, marching cubes); "
        "meshes (.obj, .ply, .stl, .glb, .gltf, .off) are read with trimesh (process=False) and cleaned to "
        "a closed manifold where possible. The skin is written with subdivisionScheme = none. With "
        "--landmarks (shoulder, elbow, wrist positions) a skeleton of the paper's joints is fitted to the "
        "skin (bone lengths and axes from the skin's cross-sections), the sample motion is attached, and "
        "the result is rigged as by `usdarm rig`.",
    )
    p.add_argument("scan", type=Path, help="point cloud or mesh file")
    p.add_argument("-o", "--output", required=True, type=Path, help="layer to write (.usda or .usdc)")
    p.add_argument("--landmarks", type=Path, default=None, metavar="JSON",
                   help='{"shoulder": [x,y,z], "elbow": [x,y,z], "wrist": [x,y,z], "side": "L"|"R"} in scan units')
    p.add_argument("--up-axis", choices=["Y", "Z"], default="Y", help="the scan's up axis (default Y)")
    p.add_argument("--meters-per-unit", type=float, default=None,
                   help="scan units (default: guessed from its size: m, cm or mm)")
    p.add_argument("--resolution", type=int, default=None, metavar="N",
                   help="point clouds: grid cells along the longest side (default: from the point spacing)")

    p = _sub(sub, "schema-path", "print the folder to add to PXR_PLUGINPATH_NAME",
             'export PXR_PLUGINPATH_NAME="$(usdarm schema-path)${PXR_PLUGINPATH_NAME:+:$PXR_PLUGINPATH_NAME}"\nusdview arm_baked.usdc')

    _add_activate_parser(sub)
    return parser


# ---------------------------------------------------------------- usdarm activate

def _add_activate_parser(sub) -> None:
    from .activate_model import __doc__ as model, DEFAULT_BODY_MASS, EXTENSION_STRENGTH, FLEXION_STRENGTH

    p = _sub(sub, "activate", "elbow muscle activation curves from the skeleton's motion, as a layer over the input",
             "usdarm activate arm.usda -o arm_active.usda\nusdarm bake arm_active.usda -o arm_baked.usdc",
             model.split("\n", 1)[1])
    p.add_argument("input", type=Path, help="a rigged stage with an animated skeleton")
    p.add_argument("-o", "--output", required=True, type=Path, help="layer to write over the input")
    p.add_argument("--body-mass", type=float, default=DEFAULT_BODY_MASS, metavar="KG",
                   help=f"body mass for the segment masses (default {DEFAULT_BODY_MASS:g} kg)")
    p.add_argument("--hand-load", type=float, default=0.0, metavar="KG", help="a weight held at the wrist (default 0)")
    p.add_argument("--flexion-strength", type=float, default=FLEXION_STRENGTH, metavar="NM",
                   help=f"the flexors' maximal torque (default {FLEXION_STRENGTH:g} N m)")
    p.add_argument("--extension-strength", type=float, default=EXTENSION_STRENGTH, metavar="NM",
                   help=f"the extensor's maximal torque (default {EXTENSION_STRENGTH:g} N m)")


def _cmd_activate(args) -> int:
    from .activate import activate_file

    for name in ("body_mass", "flexion_strength", "extension_strength"):
        if not getattr(args, name) > 0:
            raise UsdArmError("", "", f"--{name.replace('_', '-')} must be > 0")
    if not args.hand_load >= 0:
        raise UsdArmError("", "", "--hand-load must be >= 0")
    activate_file(args.input, args.output, body_mass=args.body_mass, hand_load=args.hand_load,
                  flexion_strength=args.flexion_strength, extension_strength=args.extension_strength)
    _done(args, f"wrote {args.output}: elbow muscle activation curves from {args.input}'s motion")
    return EXIT_OK



# --------------------------------------------------------------------------- commands


def _done(args, line: str) -> None:
    """The command's one closing line (none with -q)."""
    if not args.quiet:
        print(line)


def _cmd_sample(args) -> int:
    from . import files
    from .sample_arm import stage as sample

    with files.atomic_output(args.output, inputs=[]) as tmp:
        if args.flex:
            from .sample_arm import flex as sample_flex

            sample_flex.write_flex_sample(tmp)
        else:
            sample.write_sample(tmp)
    _done(args, f"wrote {args.output}: the sample arm rig" + (" held at 90 degrees, the biceps flexing" if args.flex else ""))
    return EXIT_OK


def _cmd_bind(args) -> int:
    with _collector_paused():
        from . import bake

    bake.bind_file(args.input, args.output, rebind=args.rebind, pose_tables=args.pose_tables)
    _done(args, f"wrote {args.output}: {args.input}'s skin bindings")
    return EXIT_OK


def _cmd_bake(args) -> int:
    with _collector_paused():
        from . import bake

    volume_mode = None if args.volume_mode == "auto" else args.volume_mode
    if args.chunk_frames is None and (args.workers is not None or args.scheduler is not None):
        option = "--workers" if args.workers is not None else "--scheduler"
        raise UsdArmError("", "", f"{option} needs --chunk-frames (a plain bake runs in this process)")
    if args.chunk_frames is not None:
        from . import farm

        if args.previews != "animated":
            raise UsdArmError("", "", "--previews applies to a bake without --chunk-frames")

        if args.chunk_frames < 1:
            raise UsdArmError("", "", f"--chunk-frames must be >= 1, got {args.chunk_frames}")
        if args.workers is not None and args.workers < 1:
            raise UsdArmError("", "", f"--workers must be >= 1, got {args.workers}")
        farm_report = farm.bake_chunked(
            args.input, args.output, start=args.start, end=args.end, chunk_frames=args.chunk_frames,
            workers=2 if args.workers is None else args.workers, scheduler=args.scheduler,
            volume_mode=volume_mode, progress=not args.quiet, pose_tables=args.pose_tables)
        _done(args, f"wrote {args.output} and its chunk layers in {farm.chunk_folder(args.output).name}/: "
                    f"{farm_report.summary_lines()[0]}")
        return EXIT_OK
    else:
        # A bake of a sub-range carries that range, so its layer is a self-describing
        # chunk for `usdarm stitch` (UsdUtils.StitchClips reads each chunk's range).
        partial = args.start is not None or args.end is not None
        report = bake.bake_file(args.input, args.output, start=args.start, end=args.end,
                                volume_mode=volume_mode, progress=not args.quiet, clip_range=partial,
                                previews=args.previews, pose_tables=args.pose_tables)
        for line in report.summary_lines()[1:]:
            log.info(line)
        _done(args, f"wrote {args.output}: {report.summary_lines()[0]}")
    return EXIT_OK


def _cmd_stitch(args) -> int:
    from . import farm

    farm.stitch(args.chunks, args.output)
    _done(args, f"wrote {args.output}: {len(args.chunks)} chunks stitched as value clips")
    return EXIT_OK


def _cmd_check(args) -> int:
    from . import check

    findings = check.check_file(args.input)
    errors = sum(f.severity == "ERROR" for f in findings)
    warnings = len(findings) - errors
    for finding in findings:
        if finding.severity == "ERROR" or not args.quiet:
            print(finding.text(str(args.input)))
    verdict = "clean" if not errors else "not clean"
    _done(args, f"{verdict}: {errors} error{'s' * (errors != 1)}, {warnings} warning{'s' * (warnings != 1)}"
                f" in {args.input}")
    return EXIT_FINDINGS if errors else EXIT_OK


def _cmd_render(args) -> int:
    from . import show

    show.render_file(args.input, args.output, frame=args.frame, view=args.view,
                     size=args.size, progress=not args.quiet)
    _done(args, f"wrote {args.output}")
    return EXIT_OK


def _cmd_demo(args) -> int:
    from . import demo

    written = 0
    for path in demo.run_demo(args.output, frames=args.frames, progress=not args.quiet):
        log.info("wrote %s", path)  # as each is written
        written += 1
    _done(args, f"wrote {written} files into {args.output}")
    return EXIT_OK


def _cmd_rig(args) -> int:
    from . import fit

    def show_guess(roles, side, notes):
        print(f"guessed joint roles (side {side}):")
        for role in fit.ROLES:
            print(f"  {role:6s} {roles[role]}")
        for note in notes:
            print(f"  note: {note}")

    report = fit.rig_file(args.input, args.output, joint_map=args.joint_map, side=args.side,
                          rebind=args.rebind, print_guess=None if args.quiet else show_guess)
    for line in report.muscle_lines():
        log.info(line)
    _done(args, f"wrote {args.output}: {len(report.muscles)} muscles fitted to {args.input}")
    return EXIT_OK


def _cmd_import_scan(args) -> int:
    from . import scan

    report = scan.import_scan(args.scan, args.output, landmarks=args.landmarks, up_axis=args.up_axis,
                              meters_per_unit=args.meters_per_unit, resolution=args.resolution)
    for line in report.lines():
        log.info(line)
    _done(args, f"wrote {args.output}: a skin from {args.scan}")
    return EXIT_OK


def _cmd_schema_path(args) -> int:
    from . import schema_path

    print(schema_path())
    return EXIT_OK


COMMANDS = {
    "sample": _cmd_sample,
    "bind": _cmd_bind,
    "bake": _cmd_bake,
    "stitch": _cmd_stitch,
    "check": _cmd_check,
    "render": _cmd_render,
    "demo": _cmd_demo,
    "schema-path": _cmd_schema_path,
    "rig": _cmd_rig,
    "import-scan": _cmd_import_scan,
    "activate": _cmd_activate,
}


@contextlib.contextmanager
def _collector_paused():
    """No garbage collection within the block (gc.disable; enabled after it unless it was off
    already), for a command's imports: they allocate ~100,000 objects that all stay alive
    (numba, scipy, USD, the kernels), so the ~200 collections they set off find nothing to free
    (0.1-0.2 s of a bake's start-up)."""
    import gc

    enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if enabled:
            gc.enable()


class _StderrHandler(logging.StreamHandler):
    """Writes to whatever ``sys.stderr`` is at the time of the record (tests replace it)."""

    def __init__(self):
        super().__init__(sys.stderr)

    @property
    def stream(self):
        return sys.stderr

    @stream.setter
    def stream(self, value):
        pass


def _log_to_stderr(level: int) -> None:
    """``usdarm: message`` lines on stderr at ``level`` (set on every call: tests call main often)."""
    logger = logging.getLogger("usdarm")
    logger.setLevel(level)
    if not any(isinstance(h, _StderrHandler) for h in logger.handlers):
        handler = _StderrHandler()
        handler.setFormatter(logging.Formatter("usdarm: %(message)s"))
        logger.addHandler(handler)


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    _log_to_stderr(logging.ERROR if args.quiet else logging.INFO)
    from .files import terminate_as_interrupt

    try:
        # every command, not only bake: a farm stops any job with SIGTERM -> exit 130, one line
        return terminate_as_interrupt(COMMANDS[args.command])(args)
    except UsdArmError as exc:
        if args.debug:
            traceback.print_exc()
        print(f"usdarm: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        if args.debug:
            traceback.print_exc()
        print("usdarm: interrupted; nothing was written", file=sys.stderr)
        return 130
    except Exception as exc:  # an internal error: still one line unless --debug
        if args.debug:
            traceback.print_exc()
        text = " ".join(str(exc).split())[:300]
        print(f"usdarm: internal error: {type(exc).__name__}: {text} (rerun with --debug for a traceback)",
              file=sys.stderr)
        return EXIT_FINDINGS


def run() -> None:
    """The process entry point (the ``usdarm`` script, ``python -m usdarm``): main's exit status,
    and a cheap exit. The objects alive when the command is done (numba's and USD's Python
    objects, ~130,000 after a bake) are moved out of the garbage collector's reach first
    (gc.freeze), so the collections the interpreter runs as it exits do not walk them: a
    one-frame bake of the sample spends 0.3 s in them otherwise. The process frees them as it
    ends; every output is complete and closed by then."""
    code = main()
    import gc

    gc.freeze()
    sys.exit(code)


if __name__ == "__main__":  # pragma: no cover
    run()
