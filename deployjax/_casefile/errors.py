"""`CaseError`: the error of a case that is not valid (the case-file modules and the
parameter paths raise it; it has its own module so that neither imports the other
for it)."""

from __future__ import annotations

__all__ = ["CaseError"]


class CaseError(ValueError):
    """A case file (or case dictionary) that is not a valid case.

    Attributes:
        path: the offending key's path, e.g. ``"parachute.sections[1].mass"``, or the
            table holding an unknown or missing key (``""`` at the top level).
        problem: what is wrong with it.
        source: the file the case came from, or ``None``.
    """

    def __init__(self, path: str, problem: str, source: str | None = None):
        super().__init__(path, problem, source)
        self.path = path
        self.problem = problem
        self.source = source

    def __str__(self) -> str:
        parts = [p for p in (self.source, self.path) if p]
        return ": ".join([*parts, self.problem])
