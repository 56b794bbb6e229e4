"""The one error type for bad user input: it names the file and the problem."""

from __future__ import annotations

from os import PathLike


class InputError(ValueError):
    """A file or argument the user gave cannot be used; ``str()`` is the one line to show them."""

    def __init__(self, path: str | PathLike[str] | None, problem: str) -> None:
        self.path = None if path is None else str(path)
        self.problem = problem
        super().__init__(f"{self.path}: {problem}" if self.path else problem)
