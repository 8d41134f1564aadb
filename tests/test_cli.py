"""The command line: --help with an example for every subcommand, a real run of each where it is
quick, and bad input as one line with exit code 2 and nothing written."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from usdarm import cli

from small_rigs import make_tube_rig, tube_mesh

SUBCOMMANDS = ["sample", "bind", "bake", "stitch", "check", "render", "demo", "rig", "import-scan", "schema-path", "activate"]


def test_the_list_is_every_subcommand():
    assert sorted(SUBCOMMANDS) == sorted(cli.COMMANDS)


@pytest.mark.parametrize("command", SUBCOMMANDS)
def test_every_subcommand_has_help_with_an_example(command, capsys):
    with pytest.raises(SystemExit) as info:
        cli.main([command, "--help"])
    assert info.value.code == 0
    out = capsys.readouterr().out
    assert "example:" in out and f"usdarm {command}" in out


def test_bad_arguments_exit_2_with_one_line(capsys):
    with pytest.raises(SystemExit) as info:
        cli.main(["bake"])
    assert info.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("usdarm: error:")


def test_missing_input_is_one_line_and_no_traceback(tmp_path):
    out = tmp_path / "out.usda"
    result = subprocess.run(
        [sys.executable, "-m", "usdarm", "bake", str(tmp_path / "nope.usda"), "-o", str(out)],
        capture_output=True, text=True,
    )
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "nope.usda" in lines[0] and "does not exist" in lines[0]
    assert "Traceback" not in result.stderr
    assert not out.exists()


def test_the_process_entry_exits_with_the_command_s_code_after_freezing_the_collector(tube, tmp_path):
    """cli.run (the `usdarm` script's and `python -m usdarm`'s entry): the command's exit status,
    its output complete, and every object alive at its end frozen (gc.freeze) before the
    interpreter's exit collections, which then walk none of them."""
    script = (
        "import atexit, gc, sys\n"
        "atexit.register(lambda: print('frozen', gc.get_freeze_count()))\n"
        "from usdarm import cli\n"
        "sys.argv = ['usdarm', *sys.argv[1:]]\n"
        "cli.run()\n"
    )
    out = tmp_path / "one.usda"
    done = subprocess.run([sys.executable, "-c", script, "bake", "-q", str(tube), "-o", str(out), "--start", "1",
                           "--end", "1"], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert out.is_file() and int(done.stdout.split("frozen")[-1]) > 10_000
    missing = subprocess.run([sys.executable, "-c", script, "bake", str(tmp_path / "nope.usda"), "-o", str(out)],
                             capture_output=True, text=True)
    assert missing.returncode == 2 and "nope.usda" in missing.stderr
    from importlib.metadata import entry_points

    assert [e.value for e in entry_points(group="console_scripts", name="usdarm")] == ["usdarm.cli:run"]


def test_a_command_s_imports_pause_the_collector_and_leave_it_as_it_was():
    import gc

    from usdarm.cli import _collector_paused

    for enabled in (True, False):
        (gc.enable if enabled else gc.disable)()
        try:
            with _collector_paused():
                assert not gc.isenabled()
            assert gc.isenabled() == enabled
        finally:
            gc.enable()


def _one_error_line(capsys, *words) -> None:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("usdarm: error:"), err
    for word in words:
        assert word in err[0], (word, err[0])


@pytest.fixture
def tube(tmp_path) -> Path:
    path = tmp_path / "tube.usda"
    make_tube_rig(path, frames=2)
    return path


@pytest.mark.parametrize("command", ["bind", "bake", "check", "rig"])
def test_input_commands_refuse_a_missing_input(command, tmp_path, capsys):
    args = [command, str(tmp_path / "nope.usda")] + ([] if command == "check" else ["-o", str(tmp_path / "o.usda")])
    assert cli.main(args + ["-q"]) == 2
    _one_error_line(capsys, "nope.usda", "does not exist")
    assert not (tmp_path / "o.usda").exists()


def test_bind_writes_a_layer_and_refuses_to_overwrite_its_input(tube, tmp_path, capsys):
    out = tmp_path / "bound.usda"
    assert cli.main(["bind", str(tube), "-o", str(out), "-q"]) == 0
    assert out.is_file() and capsys.readouterr().out == ""  # -q: only errors
    before = tube.read_bytes()
    assert cli.main(["bind", str(tube), "-o", str(tube), "-q"]) == 2
    _one_error_line(capsys, "never writes over its input")
    assert tube.read_bytes() == before


def test_bake_and_check_run_and_stitch_refuses_what_is_not_a_bake(tube, tmp_path, capsys):
    baked = tmp_path / "baked.usda"
    assert cli.main(["bake", str(tube), "-o", str(baked), "-q"]) == 0
    assert cli.main(["check", str(baked)]) == 0
    capsys.readouterr()
    assert cli.main(["stitch", str(tube), "-o", str(tmp_path / "shot.usda"), "-q"]) == 2
    _one_error_line(capsys, "tube.usda", "not a usdarm bake")
    assert not (tmp_path / "shot.usda").exists()


def test_sample_writes_the_sample_rig(tmp_path, capsys):
    out = tmp_path / "arm.usda"
    assert cli.main(["sample", "-o", str(out), "-q"]) == 0
    assert out.is_file() and "ArmPointMuscle" in out.read_text()
    assert cli.main(["sample", "-o", str(tmp_path / "arm.txt"), "-q"]) == 2
    _one_error_line(capsys, "arm.txt", "extension")


def test_render_refuses_an_unknown_picture_format(tube, tmp_path, capsys):
    assert cli.main(["render", str(tube), "-o", str(tmp_path / "arm.jpg"), "-q"]) == 2
    _one_error_line(capsys, "arm.jpg", ".png")
    assert not (tmp_path / "arm.jpg").exists()


def test_demo_refuses_a_file_as_its_folder(tmp_path, capsys):
    file = tmp_path / "demo"
    file.write_text("not a folder")
    assert cli.main(["demo", "-o", str(file), "-q"]) == 2
    _one_error_line(capsys, "not a folder")
    assert file.read_text() == "not a folder"


def test_rig_says_when_it_cannot_guess_the_joint_roles(tube, tmp_path, capsys):
    out = tmp_path / "rigged.usda"
    assert cli.main(["rig", str(tube), "-o", str(out), "-q"]) == 2
    _one_error_line(capsys, "cannot guess the joint roles", "--joint-map")
    assert not out.exists()
    bad_map = tmp_path / "map.json"
    bad_map.write_text("{not json")
    assert cli.main(["rig", str(tube), "-o", str(out), "--joint-map", str(bad_map), "-q"]) == 2
    _one_error_line(capsys, "map.json")
    assert not out.exists()


def test_import_scan_makes_a_closed_skin_from_a_mesh(tmp_path, capsys):
    points, triangles = tube_mesh(length=20.0, radius=3.0, sections=16, spacing=2.0, cap_rings=4)
    obj = tmp_path / "scan.obj"
    obj.write_text("".join(f"v {x} {y} {z}\n" for x, y, z in points)
                   + "".join(f"f {a + 1} {b + 1} {c + 1}\n" for a, b, c in triangles))
    out = tmp_path / "skin.usda"
    assert cli.main(["import-scan", str(obj), "-o", str(out), "--meters-per-unit", "0.01", "-q"]) == 0
    from pxr import Usd, UsdGeom

    stage = Usd.Stage.Open(str(out))
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath("/Scan/Skin"))
    assert len(mesh.GetPointsAttr().Get()) == len(points)
    assert UsdGeom.GetStageMetersPerUnit(stage) == 0.01
    assert np.all(np.array(mesh.GetFaceVertexCountsAttr().Get()) == 3)
    assert cli.main(["import-scan", str(tmp_path / "scan.abc"), "-o", str(tmp_path / "x.usda"), "-q"]) == 2
    _one_error_line(capsys, "scan.abc")
    assert not (tmp_path / "x.usda").exists()


def test_schema_path_prints_the_plugin_folder(capsys):
    assert cli.main(["schema-path"]) == 0
    assert (Path(capsys.readouterr().out.strip()) / "plugInfo.json").is_file()


# ----------------------------------------------------------------------------- no silent surprises


def test_every_command_ends_with_one_closing_line_and_q_silences_it(tube, tmp_path, capsys):
    out = tmp_path / "bound.usda"
    assert cli.main(["bind", str(tube), "-o", str(out)]) == 0
    captured = capsys.readouterr()
    assert captured.out.splitlines() == [f"wrote {out}: {tube}'s skin bindings"]
    assert captured.err == ""
    assert cli.main(["check", str(tube)]) == 0
    assert capsys.readouterr().out.splitlines() == [f"clean: 0 errors, 0 warnings in {tube}"]
    assert cli.main(["check", str(tube), "-q"]) == 0
    assert capsys.readouterr().out == ""


def test_a_range_outside_the_animation_warns_in_one_line(tube, tmp_path, capsys):
    out = tmp_path / "late.usda"
    assert cli.main(["bake", str(tube), "-o", str(out), "--start", "100", "--end", "100"]) == 0
    captured = capsys.readouterr()
    warnings = [line for line in captured.err.splitlines() if "outside the animation" in line]
    assert warnings == [f"usdarm: {tube}: range 100-100 lies outside the animation (0-1): "
                        "every frame holds the pose at 1"], captured.err
    assert captured.out.splitlines()[-1].startswith(f"wrote {out}: baked 1 time samples")
    assert out.is_file()


@pytest.mark.parametrize("option", [["--workers", "2"], ["--scheduler", "tcp://127.0.0.1:1"]])
def test_farm_options_without_chunks_exit_2(option, tube, tmp_path, capsys):
    out = tmp_path / "out.usda"
    assert cli.main(["bake", str(tube), "-o", str(out), *option]) == 2
    _one_error_line(capsys, option[0], "needs --chunk-frames")
    assert list(tmp_path.iterdir()) == [tube]


def test_debug_shows_the_traceback_and_keeps_exit_code_2(tmp_path, capsys):
    assert cli.main(["bind", str(tmp_path / "nope.usda"), "-o", str(tmp_path / "o.usda"), "--debug"]) == 2
    err = capsys.readouterr().err
    assert "Traceback" in err and err.splitlines()[-1].startswith("usdarm: error: ")
    assert "nope.usda: does not exist" in err.splitlines()[-1]


def test_an_error_about_the_file_names_the_file(tube, tmp_path, capsys):
    from pxr import Usd

    stage = Usd.Stage.Open(str(tube))
    stage.SetStartTimeCode(10)
    stage.SetEndTimeCode(5)
    stage.Save()
    assert cli.main(["bind", str(tube), "-o", str(tmp_path / "o.usda")]) == 2
    err = capsys.readouterr().err.splitlines()
    assert err == [f"usdarm: error: {tube}: startTimeCode 10 is after endTimeCode 5: the stage's time range is empty"]
    assert cli.main(["check", str(tube)]) == 1
    assert f"ERROR {tube}: startTimeCode 10" in capsys.readouterr().out


def test_an_open_skin_is_one_verdict_a_warning_everywhere(tube, tmp_path, capsys):
    from pxr import Usd, UsdGeom, Vt

    stage = Usd.Stage.Open(str(tube))
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath("/Arm/Skin"))  # drop one triangle: a hole
    counts = list(mesh.GetFaceVertexCountsAttr().Get())
    mesh.GetFaceVertexCountsAttr().Set(Vt.IntArray(counts[:-1]))
    mesh.GetFaceVertexIndicesAttr().Set(Vt.IntArray(list(mesh.GetFaceVertexIndicesAttr().Get())[:-3]))
    stage.Save()
    assert cli.main(["check", str(tube)]) == 0
    out = capsys.readouterr().out.splitlines()
    warning = [line for line in out if line.startswith("WARNING /Arm/Skin.faceVertexIndices: ")]
    assert len(warning) == 1 and "not a closed manifold" in warning[0], out
    assert out[-1] == f"clean: 0 errors, 1 warning in {tube}"
    bound = tmp_path / "bound.usda"
    assert cli.main(["bind", str(tube), "-o", str(bound)]) == 0
    err = capsys.readouterr().err.splitlines()
    assert err == [f"usdarm: {warning[0]}"]
    assert bound.is_file()
    assert cli.main(["bind", str(tube), "-o", str(tmp_path / "quiet.usda"), "-q"]) == 0
    assert capsys.readouterr().err == ""


def test_numbers_are_printed_to_the_digits_that_matter():
    from usdarm.errors import number

    assert number(float(np.float32(-1.45))) == "-1.45"
    assert number(3e19) == "3e+19"
    assert number(50.0) == "50"
