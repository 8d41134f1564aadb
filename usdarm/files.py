"""Writing files safely: atomic outputs, output checks, signals, the layer over the input.

Every usdarm command that writes goes through here, so that the rules hold for
all of them: an output is written to a hidden temporary file beside it and
renamed into place only when complete (a failure, Ctrl-C or SIGTERM leaves the
previous output as it was); an output that is one of the input's layers is
refused; a layer written over an input sublayers it by a relative path, copies
its stage metadata and carries one creator stamp.
"""

from __future__ import annotations

import contextlib
import functools
import os
import signal
import sys
import tempfile
from pathlib import Path

from pxr import Sdf, Usd

from . import _plugin, __version__, tokens
from .errors import UsdArmError

_plugin.register()  # the schema is known to every stage this module reads or writes

#: File extensions of the USD layers usdarm writes.
USD_SUFFIXES = (".usda", ".usdc", ".usd")


# --------------------------------------------------------------------------- output checks


def check_output(output: Path, inputs: list[Path]) -> Path:
    """The resolved ``output`` path, or UsdArmError when it cannot be a usdarm output layer.

    Refused: an extension that is not a USD layer's, a directory, any of ``inputs`` (the
    input's layer stack: usdarm never writes over its input), a missing parent folder.
    """
    output = Path(output)
    if output.suffix.lower() not in USD_SUFFIXES:
        raise UsdArmError("", "", f"has extension {output.suffix or '(none)'!r}; use .usda or .usdc", file=str(output))
    if output.is_dir():
        raise UsdArmError("", "", "is a directory; give a file name", file=str(output))
    resolved = output.resolve()
    for path in inputs:
        if resolved == Path(path).resolve():
            raise UsdArmError("", "", "is a layer of the input; usdarm never writes over its input", file=str(output))
    if not resolved.parent.is_dir():
        raise UsdArmError("", "", f"cannot be written: folder {resolved.parent} does not exist", file=str(output))
    return resolved


# --------------------------------------------------------------------------- signals


class Terminated(BaseException):
    """SIGTERM arrived. A BaseException, as KeyboardInterrupt is, so that no ``except Exception``
    on the way (ours or a library's) mistakes it for an error and carries on or reports it."""


@contextlib.contextmanager
def terminate_as_exception():
    """Within the block, SIGTERM raises Terminated, so temporary files are removed on the way out.

    Leaves the handler alone where someone else installed one, on Windows, and outside the
    main thread (a Dask worker's tasks), where Python cannot install one.
    """
    if sys.platform == "win32" or signal.getsignal(signal.SIGTERM) not in (signal.SIG_DFL, None):
        yield
        return

    def handler(signum, frame):
        raise Terminated()

    try:
        previous = signal.signal(signal.SIGTERM, handler)
    except ValueError:  # not the main thread
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def is_interrupt(exc: BaseException) -> bool:
    """Whether ``exc`` is Ctrl-C or SIGTERM, possibly wrapped by compiled code.

    A signal's exception raised while a numba kernel calls back into Python
    comes out as ``SystemError: CPUDispatcher(...) returned a result with an
    exception set``, caused (``__cause__``) by the KeyboardInterrupt.
    """
    while isinstance(exc, SystemError) and exc.__cause__ is not None:
        exc = exc.__cause__
    return isinstance(exc, (KeyboardInterrupt, Terminated))


def terminate_as_interrupt(function):
    """Decorator: SIGTERM during ``function`` raises KeyboardInterrupt, as Ctrl-C does.

    A farm stops a job with SIGTERM at any time, mostly while frames are being
    computed (before atomic_output's own handler is installed): the command then
    exits 130 like an interrupted one instead of dying by the signal, and a
    signal that a numba kernel wrapped in a SystemError is still an interrupt.
    """

    @functools.wraps(function)
    def wrapper(*args, **kwargs):
        try:
            with terminate_as_exception():
                return function(*args, **kwargs)
        except KeyboardInterrupt:
            raise
        except BaseException as exc:
            if is_interrupt(exc):
                raise KeyboardInterrupt from None
            raise

    return wrapper


# --------------------------------------------------------------------------- atomic files


@contextlib.contextmanager
def atomic_path(target: Path):
    """Yield a temporary path beside ``target`` (no file there yet); rename it onto ``target`` on success.

    The caller creates the file (Sdf and image writers want to create it themselves, so it
    gets the umask's permissions like any file the user writes). On any failure (an
    exception, Ctrl-C, SIGTERM) the temporary file is removed and a previous ``target``
    stays as it was; SIGKILL leaves at most a hidden ``.NAME.tmp*`` file, never a partial
    ``target``. SIGTERM comes out as KeyboardInterrupt.
    """
    target = Path(target)
    fd, tmp_name = tempfile.mkstemp(prefix=f".{target.stem}.tmp", suffix=target.suffix, dir=target.parent)
    os.close(fd)
    os.unlink(tmp_name)
    tmp = Path(tmp_name)
    try:
        with terminate_as_exception():
            yield tmp
            if not tmp.is_file():
                raise UsdArmError("", "", "was not written", file=str(target))
            os.replace(tmp, target)
    except Terminated:
        raise KeyboardInterrupt from None
    finally:
        if tmp.exists():
            tmp.unlink()


@contextlib.contextmanager
def atomic_output(output: Path, *, inputs: list[Path]):
    """atomic_path for a USD output layer, checked first by check_output against ``inputs``."""
    with atomic_path(check_output(output, inputs)) as tmp:
        yield tmp


# --------------------------------------------------------------------------- layers


def stamp_creator(layer: Sdf.Layer) -> None:
    """Set ``customLayerData["creator"]`` to "usdarm VERSION" (how ``usdarm stitch`` knows a bake)."""
    data = dict(layer.customLayerData)
    data["creator"] = f"{tokens.CREATOR} {__version__}"
    layer.customLayerData = data


def relative_sublayer(output: Path, source: Path) -> str:
    """The path of ``source`` relative to the folder of ``output``, with forward slashes."""
    rel = os.path.relpath(Path(source).resolve(), Path(output).resolve().parent)
    return rel.replace(os.sep, "/")


def new_layer_over(stage: Usd.Stage, path: Path, *, final_path: Path, comment: str) -> Sdf.Layer:
    """A new layer at ``path`` that sublayers the stage's root layer (relative to ``final_path``).

    It copies upAxis, metersPerUnit, the time-code rate and range and the default prim of
    the stage, so that it opens as the input does, and carries the creator stamp.
    """
    root = stage.GetRootLayer()
    layer = Sdf.Layer.CreateNew(str(path))
    if layer is None:
        raise UsdArmError("", "", "cannot be created", file=str(path))
    layer.subLayerPaths.append(relative_sublayer(final_path, Path(root.realPath)))
    layer.comment = comment
    for key in ("upAxis", "metersPerUnit"):
        if stage.HasAuthoredMetadata(key):
            layer.pseudoRoot.SetInfo(key, stage.GetMetadata(key))
    layer.timeCodesPerSecond = stage.GetTimeCodesPerSecond()
    layer.framesPerSecond = stage.GetFramesPerSecond()
    if stage.HasAuthoredTimeCodeRange():
        layer.startTimeCode = stage.GetStartTimeCode()
        layer.endTimeCode = stage.GetEndTimeCode()
    if root.defaultPrim:
        layer.defaultPrim = root.defaultPrim
    stamp_creator(layer)
    return layer


__all__ = ["USD_SUFFIXES", "Terminated", "atomic_output", "atomic_path", "check_output", "is_interrupt",
           "new_layer_over", "relative_sublayer", "stamp_creator", "terminate_as_exception",
           "terminate_as_interrupt"]
