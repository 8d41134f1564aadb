"""Every malformed input of tests/malformed.py: bake, bind and rig refuse it in one line, check reports it.

`usdarm bake CASE -o OUT` runs as a real subprocess for every case (exit 2,
one stderr line naming the file, prim and attribute, no traceback, no OUT and
no temporary file left). The subprocesses run a few at a time in one
module-scoped fixture. `usdarm bind` and `usdarm rig` run in-process through
usdarm.cli.main (the same checks). `usdarm check CASE` runs in-process for
most cases and as a subprocess for a handful; its ERROR lines hold the bake's
message (one verdict).
"""

from __future__ import annotations

import os
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import pytest

from malformed import CASES, CASES_BY_NAME, Case
from usdarm import cli

#: Cases whose `usdarm check` also runs as a real subprocess (the others run through cli.main).
CHECKED_IN_SUBPROCESS = ("garbage_bytes", "missing_file", "usda_syntax_error", "missing_skeleton",
                         "muscle_radii_nan", "degenerate_triangle", "empty_time_range_on_stage")


@dataclass
class Ran:
    path: Path
    out_dir: Path
    out: Path
    bake: subprocess.CompletedProcess
    check: subprocess.CompletedProcess | None = None


def _usdarm(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "usdarm", *args], capture_output=True, text=True, timeout=120)


@pytest.fixture(scope="module")
def ran(tmp_path_factory) -> dict[str, Ran]:
    """Write every case, then run its bake (and some checks) in subprocesses, a few at a time."""
    root = tmp_path_factory.mktemp("malformed")
    cases = {}
    for case in CASES:
        folder = root / case.name
        folder.mkdir()
        out_dir = root / f"{case.name}_out"
        out_dir.mkdir()
        cases[case.name] = (case.write(folder), out_dir)

    def run(case: Case) -> Ran:
        path, out_dir = cases[case.name]
        out = out_dir / "baked.usda"
        result = Ran(path, out_dir, out, _usdarm("bake", str(path), "-o", str(out), *case.bake_args))
        if case.name in CHECKED_IN_SUBPROCESS:
            result.check = _usdarm("check", str(path))
        return result

    with ThreadPoolExecutor(max_workers=max(2, min(4, os.cpu_count() or 2))) as pool:
        return dict(zip([c.name for c in CASES], pool.map(run, CASES)))


def test_the_corpus_is_large_and_named():
    assert len(CASES) >= 60
    assert set(CHECKED_IN_SUBPROCESS) <= set(CASES_BY_NAME)


@pytest.mark.parametrize("case", CASES, ids=lambda c: c.name)
def test_bake_refuses_in_one_line(case, ran):
    result = ran[case.name]
    bake = result.bake
    assert bake.returncode == 2, bake.stderr
    assert "Traceback" not in bake.stderr
    lines = bake.stderr.splitlines()
    assert len(lines) == 1, bake.stderr
    line = lines[0]
    assert line.startswith("usdarm: error: "), line
    assert str(result.path) in line
    if case.where:
        assert f" {case.where}: " in line, line
    assert bake.stdout == ""
    assert not result.out.exists()
    assert list(result.out_dir.iterdir()) == []  # no temporary file either


@pytest.mark.parametrize("command", ["bind", "rig"])
@pytest.mark.parametrize("case", [c for c in CASES if not c.file_is_valid], ids=lambda c: c.name)
def test_bind_and_rig_refuse_in_one_line(case, command, tmp_path, capsys):
    folder = tmp_path / "in"
    folder.mkdir()
    path = case.write(folder)
    out_dir = tmp_path / "out"
    out_dir.mkdir()
    code = cli.main([command, str(path), "-o", str(out_dir / "out.usda")])
    captured = capsys.readouterr()
    assert code == 2, captured.out + captured.err
    lines = captured.err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("usdarm: error: "), captured.err
    assert str(path) in lines[0]
    if case.where:
        assert f" {case.where}: " in lines[0], lines[0]
    assert captured.out == ""
    assert list(out_dir.iterdir()) == []


def _check_in_process(path: Path, capsys) -> tuple[int, str, str]:
    code = cli.main(["check", str(path)])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


@pytest.mark.parametrize("case", CASES, ids=lambda c: c.name)
def test_check_reports(case, ran, capsys):
    result = ran[case.name]
    if result.check is not None:
        code, out, err = result.check.returncode, result.check.stdout, result.check.stderr
    else:
        code, out, err = _check_in_process(result.path, capsys)
    assert "Traceback" not in err
    if case.unreadable:
        assert code == 2, out + err
        assert out == ""
        lines = err.splitlines()
        assert len(lines) == 1 and str(result.path) in lines[0], err
        return
    if case.file_is_valid:
        assert code == 0, out
        assert not [line for line in out.splitlines() if line.startswith("ERROR")]
        return
    assert code == 1, out + err
    where = case.where or str(result.path)
    errors = [line for line in out.splitlines() if line.startswith("ERROR ")]
    assert any(line.startswith(f"ERROR {where}: ") for line in errors), out
    # one verdict: the line the bake refused with is one of check's errors
    refusal = result.bake.stderr.strip().removeprefix(f"usdarm: error: {result.path}: ")
    assert f"ERROR {refusal}" in errors or f"ERROR {result.path}: {refusal}" in errors, (refusal, out)
    assert out.splitlines()[-1].startswith("not clean: "), out


def test_check_of_an_unreadable_file_raises_one_error():
    from usdarm.check import check_file
    from usdarm.errors import UsdArmError

    with pytest.raises(UsdArmError, match="does not exist"):
        check_file(Path("/nonexistent/rig.usda"))
