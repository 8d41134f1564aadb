"""The tolerances module (usdarm.kernels.tolerances): every constant explained and in use."""

import pathlib
import re

import usdarm
from usdarm.kernels import tolerances

PACKAGE = pathlib.Path(usdarm.__file__).parent
SOURCE = pathlib.Path(tolerances.__file__).read_text().splitlines()
NAMES = [name for name in vars(tolerances) if name.isupper()]


def test_every_tolerance_has_its_reason_above_it():
    """Each constant is preceded by a #: comment (its own, or the ``...`` continuation of the
    group it belongs to)."""
    assert len(NAMES) > 20
    for name in NAMES:
        line = next(i for i, text in enumerate(SOURCE) if text.startswith(f"{name} = "))
        above = line - 1
        while SOURCE[above] and not SOURCE[above].startswith("#:") and re.match(r"[A-Z_0-9]+ = ", SOURCE[above]):
            above -= 1  # a group of constants under one comment
        assert SOURCE[above].startswith("#:"), name


def test_every_tolerance_is_used():
    """No dead tolerance: each name appears in a module of usdarm other than this one."""
    text = "\n".join(p.read_text() for p in PACKAGE.rglob("*.py") if p.name != "tolerances.py")
    for name in NAMES:
        assert re.search(rf"\b{name}\b", text), name


def test_tolerances_are_positive_and_ordered_as_their_roles_say():
    for name in NAMES:
        assert getattr(tolerances, name) > 0, name
    assert tolerances.PROJECT_RESIDUAL < tolerances.VOLUME_RTOL < 1.0
    assert isinstance(tolerances.PROJECT_ITERATIONS, int) and isinstance(tolerances.VOLUME_MAX_EVALUATIONS, int)
