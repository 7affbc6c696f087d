"""Exceptions raised by polycheck beyond the standard ``ValueError`` / ``TypeError``."""

from __future__ import annotations


class DataError(ValueError):
    """A data file could not be read: names the file, the element (or record) and the reason.

    Subclasses ``ValueError`` so callers that validate generic input catch it too.
    """

    def __init__(self, file: str, element: str, reason: str) -> None:
        self.file = str(file)
        self.element = str(element)
        self.reason = str(reason)
        super().__init__(f"{self.file}: {self.element}: {self.reason}")

    def __reduce__(self) -> tuple[type[DataError], tuple[str, str, str]]:
        return (type(self), (self.file, self.element, self.reason))
