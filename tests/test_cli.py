"""The command line: --help with an example everywhere, one-line errors with exit code 2."""

import subprocess
import sys

import pytest

from usdarm import cli

SUBCOMMANDS = ["sample", "bind", "bake", "stitch", "check", "render", "demo", "schema-path"]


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


def test_schema_path_prints_the_plugin_folder(capsys):
    assert cli.main(["schema-path"]) == 0
    from pathlib import Path

    assert (Path(capsys.readouterr().out.strip()) / "plugInfo.json").is_file()
