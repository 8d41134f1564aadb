"""Errors and findings that name the prim and attribute they are about.

Every problem usdarm reports about a stage reads ``prim-path[.attribute]:
message`` so that a pipeline log line points at the exact property to fix.
"""

from __future__ import annotations

from dataclasses import dataclass

ERROR = "ERROR"
WARNING = "WARNING"


def number(value) -> str:
    """A number to the digits that matter: 6 significant digits, enough for float32 (no -1.4500000476837158)."""
    return f"{float(value):.6g}"


def numbers(values) -> str:
    """A list of numbers, each to the digits that matter: ``[10, 2.2, -1.6]``."""
    import numpy as np

    return "[" + ", ".join(number(v) for v in np.ravel(np.asarray(values, dtype=np.float64))) + "]"


@dataclass(frozen=True)
class Finding:
    """One problem found on a stage."""

    severity: str  # ERROR or WARNING
    prim: str  # prim path, or "" for the layer itself
    attribute: str  # property name, or "" for the prim
    message: str

    @property
    def where(self) -> str:
        if self.attribute:
            return f"{self.prim}.{self.attribute}"
        return self.prim or "<stage>"

    def __str__(self) -> str:
        return f"{self.severity} {self.where}: {self.message}"

    def text(self, file: str | None = None) -> str:
        """``SEVERITY where: message``, naming ``file`` where the finding is about the stage as a whole."""
        where = self.where if (self.prim or self.attribute or not file) else file
        return f"{self.severity} {where}: {self.message}"


class UsdArmError(ValueError):
    """Bad input: a value usdarm cannot work with, named by prim and attribute.

    A ValueError so that authoring calls fail the way Python users expect; the
    CLI turns it into one line and exit code 2.
    """

    def __init__(self, prim: str, attribute: str, message: str, *, file: str | None = None):
        self.prim = prim
        self.attribute = attribute
        self.message = message
        self.file = file
        super().__init__(self._text())

    def _text(self) -> str:
        where = f"{self.prim}.{self.attribute}" if self.attribute else self.prim
        if not where:  # about the file as a whole: name the file, not a placeholder
            return f"{self.file}: {self.message}" if self.file else self.message
        prefix = f"{self.file}: " if self.file else ""
        return f"{prefix}{where}: {self.message}"

    def with_file(self, file: str) -> "UsdArmError":
        return UsdArmError(self.prim, self.attribute, self.message, file=file)

    @classmethod
    def from_finding(cls, finding: Finding, *, file: str | None = None) -> "UsdArmError":
        return cls(finding.prim, finding.attribute, finding.message, file=file)
