"""Errors a user can act on. The faces turn them into one line (CLI: stderr, exit status)."""


class RemanuError(Exception):
    """Bad input or usage: the message names the file (or option) and the problem. Exit 2."""

    exit_status = 2


class InputFileError(RemanuError):
    """A file that cannot be read as what it claims to be."""

    def __init__(self, path, problem):
        self.path = str(path)
        self.problem = problem
        super().__init__(f"{path}: {problem}")


class DegenerateInputError(RemanuError):
    """Input that is well formed but cannot determine the answer (too few points, collinear markers)."""


class UnsafePlanError(RemanuError):
    """The plan was computed but is not safe to run (unreachable, joint limit, collision, underfill). Exit 3."""

    exit_status = 3

    def __init__(self, problems):
        self.problems = list(problems)
        super().__init__("plan is not safe to run: " + "; ".join(self.problems[:5])
                         + (f" (+{len(self.problems) - 5} more)" if len(self.problems) > 5 else ""))


def require_file(path, allow_empty: bool = False):
    """``path`` as a Path when it is a readable, non-empty file; else :class:`InputFileError`."""
    from pathlib import Path

    path = Path(path)
    if not path.is_file():
        raise InputFileError(path, "no such file")
    if not allow_empty and path.stat().st_size == 0:
        raise InputFileError(path, "the file is empty")
    return path
