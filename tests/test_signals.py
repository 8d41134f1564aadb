"""A bake stopped by SIGINT, SIGTERM or SIGKILL never leaves a half-written output; -o never names an input.

Every run is a real ``usdarm bake`` subprocess on a tube rig of many frames, stopped at a moment it
demonstrably reached (no sleeps guessed at):

- *computing*: the bake's progress bar (drawn because stderr is a pseudo-terminal) shows frames
  done; nothing is on disk yet.
- *writing*: the output layer exists as a hidden temporary file and its time samples are being
  authored; *renaming*: the temporary file is complete and about to be renamed onto the output.
  These two moments last microseconds in a real bake, so the subprocess runs the same ``usdarm``
  entry point (usdarm.cli.main) through a small driver that announces the moment on stdout and
  holds it until the signal arrives.

Then: SIGINT and SIGTERM exit 130 with one line and no traceback, leave no output (or the
previous output byte-identical) and no temporary file; SIGKILL leaves no output (or the previous
one intact) and at most a hidden ``.NAME.tmp*`` file, never a partial file under the output's
name. The input's bytes never change.
"""

from __future__ import annotations

import hashlib
import os
import re
import select
import signal
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import pytest
from pxr import Sdf

from usdarm import cli, files

from small_rigs import make_tube_rig

pytestmark = pytest.mark.skipif(sys.platform == "win32", reason="POSIX signals and pseudo-terminals")

FRAMES = 400  # about 10 s of frames: every signal arrives long before the bake could finish
DEADLINE = 120.0  # seconds to reach a moment (a cold numba cache compiles the kernels first)
PREVIOUS = b"#usda 1.0\n(\n    doc = \"a previous bake that must survive\"\n)\n"
OUTPUT = "baked.usda"

#: The driver for the moments a real bake passes through too fast to hit: it wraps one step of
#: usdarm.bake, announces the moment and waits there (time.sleep returns early on any signal
#: that raises, SIGINT and, through usdarm's handler, SIGTERM).
DRIVER = r"""
import os, sys, time
from usdarm import bake, cli

moment = sys.argv[1]

def hold(what):
    print(f"usdarm-test: {what}", flush=True)
    time.sleep(600)

if moment == "writing":  # time samples authored into the temporary layer, not yet saved
    write_bake = bake.write_bake
    def slow_write_bake(*args, **kwargs):
        write_bake(*args, **kwargs)
        hold("writing")
    bake.write_bake = slow_write_bake
elif moment == "renaming":  # the temporary file is complete, the rename onto the output is next
    replace = os.replace
    def slow_replace(src, dst, *args, **kwargs):
        name = os.path.basename(str(src))
        if name.startswith(".") and ".tmp" in name:  # usdarm's own temporary, nobody else's
            hold("renaming")
        return replace(src, dst, *args, **kwargs)
    os.replace = slow_replace
sys.exit(cli.main(sys.argv[2:]))
"""

SIGNALS = {"SIGINT": signal.SIGINT, "SIGTERM": signal.SIGTERM, "SIGKILL": getattr(signal, "SIGKILL", None)}


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


@dataclass(frozen=True)
class Scenario:
    moment: str  # computing, writing or renaming
    signal: str
    previous: bool  # an earlier output exists under the output's name

    @property
    def name(self) -> str:
        return f"{self.signal}-while-{self.moment}" + ("-over-a-previous-bake" if self.previous else "")


SCENARIOS = [
    Scenario(moment, sig, previous)
    for moment in ("computing", "writing", "renaming")
    for sig in SIGNALS
    for previous in (False, True)
    if previous or moment != "renaming"  # renaming over nothing is writing's case once more
]


@dataclass
class Stopped:
    scenario: Scenario
    returncode: int
    terminal: str  # everything the bake wrote on its pseudo-terminal (stderr)
    stdout: str
    folder: Path  # the output folder, after the run
    reached: bool  # the moment was seen before the signal was sent


def _read_available(fd: int, timeout: float) -> bytes:
    ready, _, _ = select.select([fd], [], [], timeout)
    if not ready:
        return b""
    try:
        return os.read(fd, 65536)
    except OSError:  # EIO: the child closed its end
        return b""


def _frames_done(text: bytes) -> int:
    found = re.findall(rb" (\d+)/\d+ ", text)
    return int(found[-1]) if found else 0


def _stop(scenario: Scenario, rig: Path, driver: Path, root: Path) -> Stopped:
    import pty

    folder = root / scenario.name
    folder.mkdir()
    out = folder / OUTPUT
    if scenario.previous:
        out.write_bytes(PREVIOUS)
    bake_args = ["bake", str(rig), "-o", str(out)]
    if scenario.moment == "computing":
        command = [sys.executable, "-m", "usdarm", *bake_args]
    else:  # a short range: the frames are done in a moment, the write is where it stops
        command = [sys.executable, str(driver), scenario.moment, *bake_args, "--start", "0", "--end", "2"]
    master, slave = pty.openpty()
    process = subprocess.Popen(command, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=slave,
                               start_new_session=True)
    os.close(slave)
    terminal, reached = b"", False
    try:
        deadline = time.monotonic() + DEADLINE
        while time.monotonic() < deadline and process.poll() is None:
            if scenario.moment == "computing":
                terminal += _read_available(master, 0.05)
                reached = _frames_done(terminal) >= 2
            else:
                ready, _, _ = select.select([process.stdout], [], [], 0.05)
                reached = bool(ready) and process.stdout.readline().startswith(b"usdarm-test: ")
                terminal += _read_available(master, 0)
            if reached:
                break
        if reached:
            process.send_signal(SIGNALS[scenario.signal])
        returncode = process.wait(timeout=DEADLINE)
        while chunk := _read_available(master, 0.2):
            terminal += chunk
        stdout = process.stdout.read().decode(errors="replace")
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()
        process.stdout.close()
        os.close(master)
    return Stopped(scenario, returncode, terminal.decode(errors="replace"), stdout, folder, reached)


@pytest.fixture(scope="module")
def rig(tmp_path_factory) -> tuple[Path, str]:
    path = tmp_path_factory.mktemp("rig") / "tube.usda"
    make_tube_rig(path, frames=FRAMES, flex_deg=140)
    return path, _digest(path)


@pytest.fixture(scope="module")
def stopped(rig, tmp_path_factory) -> dict[str, Stopped]:
    """Every scenario, a few at a time (each waits for its moment, so load only slows it down)."""
    path, _ = rig
    root = tmp_path_factory.mktemp("stopped")
    driver = root / "driver.py"
    driver.write_text(DRIVER)
    with ThreadPoolExecutor(max_workers=3) as pool:
        runs = pool.map(lambda s: _stop(s, path, driver, root), SCENARIOS)
        return {run.scenario.name: run for run in runs}


@pytest.mark.parametrize("scenario", SCENARIOS, ids=lambda s: s.name)
def test_a_stopped_bake_leaves_no_partial_output(scenario, stopped, rig):
    run = stopped[scenario.name]
    assert run.reached, f"the bake never reached {scenario.moment!r}: {run.terminal[-500:]}"
    path, digest = rig
    assert _digest(path) == digest, "the input's bytes must never change"
    out = run.folder / OUTPUT
    if scenario.previous:
        assert out.read_bytes() == PREVIOUS, "the previous output must stay as it was"
    else:
        assert not out.exists(), "no output from a stopped bake"
    left = sorted(p.name for p in run.folder.iterdir() if p.name != OUTPUT)
    if scenario.signal == "SIGKILL":
        assert run.returncode == -signal.SIGKILL
        assert all(name.startswith(f".{Path(OUTPUT).stem}.tmp") for name in left), left
    else:
        assert run.returncode == 130, (run.returncode, run.terminal[-500:])
        assert left == [], "SIGINT and SIGTERM remove the temporary file"
        assert "Traceback" not in run.terminal
        assert "usdarm: interrupted; nothing was written" in run.terminal
        assert run.stdout == ""


def test_a_bake_killed_while_renaming_left_a_complete_layer_beside_the_output(stopped):
    """What SIGKILL can leave is only ever the hidden, complete temporary layer: a renderer never
    reads it under the output's name, and a re-bake replaces the output all the same."""
    run = stopped[Scenario("renaming", "SIGKILL", True).name]
    temporaries = [p for p in run.folder.iterdir() if p.name.startswith(".")]
    assert len(temporaries) == 1
    layer = Sdf.Layer.FindOrOpen(str(temporaries[0]))
    assert layer is not None and layer.customLayerData["creator"].startswith("usdarm")


def _raise_wrapped(inner: BaseException):
    """What numba does when a signal handler raises while a kernel calls back into Python."""
    try:
        raise inner
    except BaseException as exc:
        raise SystemError("CPUDispatcher(<function kernel>) returned a result with an exception set") from exc


@pytest.mark.parametrize("inner", [KeyboardInterrupt(), files.Terminated()], ids=["SIGINT", "SIGTERM"])
def test_a_signal_wrapped_by_a_compiled_kernel_is_still_an_interrupt(inner):
    """The deterministic stand-in for a race the subprocesses above hit about once in fifteen runs:
    without it the command reported an internal error and exited 1 instead of 130."""
    with pytest.raises(KeyboardInterrupt):
        files.terminate_as_interrupt(_raise_wrapped)(inner)
    with pytest.raises(SystemError):  # a real SystemError stays one
        files.terminate_as_interrupt(_raise_wrapped)(ValueError("not a signal"))


# --------------------------------------------------------------------------- -o never names an input


@pytest.fixture(scope="module")
def shot(tmp_path_factory) -> Path:
    """shot.usda sublayers rig.usda and references props.usda: three layers in one stack."""
    folder = tmp_path_factory.mktemp("shot")
    make_tube_rig(folder / "rig.usda", frames=3)
    props = Sdf.Layer.CreateNew(str(folder / "props.usda"))
    Sdf.CreatePrimInLayer(props, "/Props").specifier = Sdf.SpecifierDef
    props.defaultPrim = "Props"
    props.Save()
    shot = Sdf.Layer.CreateNew(str(folder / "shot.usda"))
    shot.subLayerPaths.append("rig.usda")
    prop = Sdf.CreatePrimInLayer(shot, "/Set")
    prop.specifier = Sdf.SpecifierDef
    prop.referenceList.Prepend(Sdf.Reference("props.usda"))
    shot.Save()
    (folder / "sub").mkdir()
    os.symlink(folder / "rig.usda", folder / "link_to_rig.usda")
    return folder


def _layers(folder: Path) -> dict[str, str]:
    return {p.name: _digest(p) for p in folder.iterdir() if p.is_file()}


@pytest.mark.parametrize("command", ["bake", "bind", "bake --chunk-frames 1"])
@pytest.mark.parametrize("target", ["shot.usda", "rig.usda", "props.usda", "sub/../rig.usda", "link_to_rig.usda"])
def test_output_that_is_any_layer_of_the_input_is_refused(shot, command, target, capsys):
    before = _layers(shot)
    name, *options = command.split()
    code = cli.main([name, str(shot / "shot.usda"), "-o", str(shot / target), "-q", *options])
    err = capsys.readouterr().err
    assert code == 2, err
    assert "is a layer of the input; usdarm never writes over its input" in err
    assert len(err.strip().splitlines()) == 1
    assert _layers(shot) == before, "nothing written, nothing changed"
    assert sorted(p.name for p in shot.iterdir()) == ["link_to_rig.usda", "props.usda", "rig.usda", "shot.usda",
                                                      "sub"]


def test_the_command_refuses_a_sublayer_as_output_in_one_line(shot):
    before = _layers(shot)
    result = subprocess.run([sys.executable, "-m", "usdarm", "bake", str(shot / "shot.usda"), "-o",
                             str(shot / "rig.usda")], capture_output=True, text=True, timeout=120)
    assert result.returncode == 2, result.stderr
    assert result.stderr.startswith("usdarm: error: ") and len(result.stderr.splitlines()) == 1
    assert "rig.usda" in result.stderr and "Traceback" not in result.stderr
    assert _layers(shot) == before


# ----------------------------------------------------------------------------- a chunked bake on Dask

#: What must never reach the terminal of an interrupted chunked bake.
DASK_NOISE = ("Traceback", "Worker process still alive", "distributed.", "KeyboardInterrupt")


@pytest.mark.parametrize("sig", ["SIGINT", "SIGTERM"])
def test_a_stopped_chunked_bake_exits_130_in_one_line_and_leaves_nothing(sig, rig, tmp_path):
    """Ctrl-C reaches the whole process group (the workers too): one line, no worker noise, no
    output, no chunk folder, no Dask scratch space (TMPDIR and the working folder stay empty)."""
    import pty

    path, digest = rig
    folder, scratch = tmp_path / "out", tmp_path / "tmp"
    folder.mkdir()
    scratch.mkdir()
    out = folder / OUTPUT
    master, slave = pty.openpty()
    process = subprocess.Popen(
        [sys.executable, "-m", "usdarm", "bake", str(path), "-o", str(out), "--chunk-frames", "25"],
        stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=slave, cwd=folder, start_new_session=True,
        env={**os.environ, "TMPDIR": str(scratch)})
    os.close(slave)
    terminal, reached = b"", False
    try:
        deadline = time.monotonic() + 10 * DEADLINE  # a guard against a hung child, not a timing
        while time.monotonic() < deadline and process.poll() is None and not reached:
            terminal += _read_available(master, 0.05)
            reached = b"chunks [" in terminal  # the cluster is up and the chunks are submitted
        assert reached, terminal.decode(errors="replace")[-500:]
        os.killpg(process.pid, SIGNALS[sig])
        returncode = process.wait(timeout=10 * DEADLINE)
        while chunk := _read_available(master, 0.2):
            terminal += chunk
        stdout = process.stdout.read().decode(errors="replace")
    finally:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGKILL)
            process.wait()
        process.stdout.close()
        os.close(master)
    text = terminal.decode(errors="replace")
    lines = [line.split("\r")[-1].strip() for line in text.replace("\r\n", "\n").split("\n")]
    lines = [line for line in lines if line and not line.startswith("chunks [")]
    assert returncode == 130, (returncode, text[-800:])
    assert lines == ["usdarm: interrupted; nothing was written"], text[-800:]
    assert not any(noise in text for noise in DASK_NOISE), text[-800:]
    assert stdout == ""
    assert list(folder.iterdir()) == [], "no output, no chunk folder, no hidden work folder, no scratch space"
    assert list(scratch.iterdir()) == [], "the workers' scratch space is removed"
    assert _digest(path) == digest


# ----------------------------------------------------------------------------- render, rig, import-scan

#: Holds a command inside its write: the named function runs, then the moment is announced and held
#: until the signal arrives (the temporary output exists; the rename onto the output is still ahead).
HOLD_DRIVER = r"""
import importlib, sys, time
from usdarm import cli

module_name, _, attribute = sys.argv[1].partition(":")
owner = importlib.import_module(module_name)
*parents, name = attribute.split(".")
for parent in parents:
    owner = getattr(owner, parent)
original = getattr(owner, name)

def held(*args, **kwargs):
    result = original(*args, **kwargs)
    print("usdarm-test: writing", flush=True)
    time.sleep(600)
    return result

setattr(owner, name, held)
sys.exit(cli.main(sys.argv[2:]))
"""


def _scan_file(folder: Path) -> Path:
    from small_rigs import tube_mesh

    points, triangles = tube_mesh(length=20.0, radius=3.0, sections=16, spacing=2.0, cap_rings=4)
    path = folder / "scan.obj"
    path.write_text("".join(f"v {x} {y} {z}\n" for x, y, z in points)
                    + "".join(f"f {a + 1} {b + 1} {c + 1}\n" for a, b, c in triangles))
    return path


def _body_file(folder: Path) -> Path:
    sys.path.insert(0, str(Path(__file__).parent / "assets"))
    import humanoid

    path = folder / "humanoid.usda"
    humanoid.build(path, cell=0.03, side="R", frames=3)
    return path


#: command -> (the function the driver holds in, its input, the output's name, extra arguments)
HELD_COMMANDS = {
    "render": ("usdarm.render:iio.imwrite", lambda folder, rig: rig, "picture.png", ["--size", "64"]),
    "rig": ("usdarm.fit.writer:rig_stage", lambda folder, rig: _body_file(folder), "rigged.usda", ["--side", "R"]),
    "import-scan": ("usdarm.files:stamp_creator", lambda folder, rig: _scan_file(folder), "skin.usda",
                    ["--meters-per-unit", "0.01"]),
}


@pytest.mark.parametrize("sig", ["SIGINT", "SIGTERM"])
@pytest.mark.parametrize("command", sorted(HELD_COMMANDS))
def test_a_stopped_command_exits_130_in_one_line_and_leaves_nothing(command, sig, rig, tmp_path):
    held_in, make_input, output, extra = HELD_COMMANDS[command]
    inputs, folder = tmp_path / "in", tmp_path / "out"
    inputs.mkdir()
    folder.mkdir()
    source = make_input(inputs, rig[0])
    digest = _digest(source)
    driver = tmp_path / "driver.py"
    driver.write_text(HOLD_DRIVER)
    process = subprocess.Popen(
        [sys.executable, str(driver), held_in, command, str(source), "-o", str(folder / output), *extra],
        stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True)
    try:
        printed = b""
        while not printed.endswith(b"usdarm-test: writing\n"):  # blocks until the moment (or the end)
            line = process.stdout.readline()
            assert line, (printed, process.stderr.read()[-800:])
            printed += line
        os.killpg(process.pid, SIGNALS[sig])
        returncode = process.wait(timeout=10 * DEADLINE)
        stderr = process.stderr.read().decode(errors="replace")
        stdout = process.stdout.read().decode(errors="replace")
    finally:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGKILL)
            process.wait()
        process.stdout.close()
        process.stderr.close()
    assert returncode == 130, (returncode, stderr[-800:])
    assert stderr.splitlines()[-1:] == ["usdarm: interrupted; nothing was written"], stderr[-800:]
    assert "Traceback" not in stderr
    assert stdout == ""
    assert list(folder.iterdir()) == [], "no output and no temporary file"
    assert _digest(source) == digest
