"""Errors a user can act on, and the one for failures that are not the user's. The faces turn
them into one line (CLI: stderr, exit status)."""
import contextlib
import logging
import warnings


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


class InternalError(Exception):
    """An unexpected failure inside one stage of the engine (a bug, or a library giving up on input
    that should have been refused as a :class:`RemanuError`): not the user's to fix. Exit 1.

    ``stage`` names the stage ("read", "nominal", ... or the command), ``source`` the input it
    worked on ("" when the stage does not know it: the face fills it in), ``error`` the original
    exception (also the ``__cause__``, so a traceback shows where it came from)."""

    exit_status = 1

    def __init__(self, stage: str, source, error: BaseException):
        self.stage, self.source, self.error = stage, str(source or ""), error
        super().__init__(stage, self.source, error)

    def __str__(self):
        on = f" on {self.source}" if self.source else ""
        return f"internal error in stage {self.stage!r}{on}: {type(self.error).__name__}: {one_line(self.error)}"


def stage_error(stage: str, error: Exception, source="") -> Exception:
    """What ``error``, escaping the pipeline stage ``stage`` working on ``source``, is reported as:
    a :class:`RemanuError` unchanged; an :class:`InternalError` of an inner stage unchanged (given
    ``source`` when it names none); an ``OSError`` on a named file (a folder that cannot be
    written, a file removed meanwhile) as a :class:`RemanuError` naming it; anything else wrapped
    in an :class:`InternalError` naming the stage. Only ``Exception``: KeyboardInterrupt and
    SystemExit are not for this."""
    if isinstance(error, RemanuError):
        return error
    if isinstance(error, InternalError):
        error.source = error.source or str(source or "")
        return error
    if isinstance(error, OSError) and error.filename and error.strerror:
        wrapped = RemanuError(f"{error.filename}: {error.strerror}")
    else:
        wrapped = InternalError(stage, source, error)
    wrapped.__cause__ = error
    return wrapped


def one_line(error: BaseException, limit: int = 400) -> str:
    """An exception's message on one line (its type name when it has none), at most ``limit``
    characters."""
    text = " ".join(str(error).split()) or type(error).__name__
    return text if len(text) <= limit else text[: limit - 3] + "..."


def require_file(path, allow_empty: bool = False):
    """``path`` as a Path when it is a readable, non-empty file; else :class:`InputFileError`."""
    from pathlib import Path

    path = Path(path)
    if not path.is_file():
        raise InputFileError(path, "no such file")
    if not allow_empty and path.stat().st_size == 0:
        raise InputFileError(path, "the file is empty")
    return path


@contextlib.contextmanager
def library_notices(shown: bool):
    """Libraries' warnings and log records (trimesh logs what it works around, with tracebacks):
    not the user's to act on, so hidden unless ``shown``. Around a command (the CLI) or a job run
    by a batch worker."""
    with warnings.catch_warnings():
        if not shown:
            warnings.simplefilter("ignore")
            logging.disable(logging.CRITICAL)
        try:
            yield
        finally:
            if not shown:
                logging.disable(logging.NOTSET)
