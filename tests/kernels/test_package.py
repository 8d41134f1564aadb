"""The kernels package as a whole: plain array code with no USD import, every module listed."""

import ast
import pathlib

import usdarm.kernels

KERNELS = pathlib.Path(usdarm.kernels.__file__).parent
MODULES = sorted(p for p in KERNELS.glob("*.py") if p.name != "__init__.py")


def _imported_modules(path: pathlib.Path) -> set[str]:
    names = set()
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
    return names


def test_no_kernel_imports_pxr():
    """Kernels are numpy / numba array functions: no module under usdarm/kernels imports pxr
    (at the top or inside a function)."""
    assert len(MODULES) > 10
    offenders = {p.name: sorted(n for n in _imported_modules(p) if n == "pxr" or n.startswith("pxr."))
                 for p in MODULES}
    assert not {name: found for name, found in offenders.items() if found}


def test_the_import_check_sees_pxr(tmp_path):
    """The check above fails on a module that imports pxr in either form."""
    for source in ("from pxr import Usd\n", "def f():\n    import pxr.Sdf\n"):
        path = tmp_path / "kernel.py"
        path.write_text(source)
        assert any(n.split(".")[0] == "pxr" for n in _imported_modules(path))


def test_package_doc_lists_every_module():
    """usdarm/kernels/__init__.py names each module once, on a line of its own."""
    lines = [line.split() for line in (usdarm.kernels.__doc__ or "").splitlines()]
    listed = [words[0] for words in lines if words]
    for path in MODULES:
        assert listed.count(path.stem) == 1, path.stem
