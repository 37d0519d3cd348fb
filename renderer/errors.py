"""User-facing failures of a render, and the one mapping from them to exit codes.

Every failure a user can cause (a bad file, a bad prim, an unwritable folder) is a
`TesseraError` subclass carrying the file and the prim path it is about, so the CLI can
print one clear line and no traceback. Anything else that escapes is a bug (exit 1).
The farm and the REST service use `exit_code_for` / `EXIT_CODES` too, so a task's status
means the same thing everywhere.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum


class ExitCode(IntEnum):
    """`tessera render` exit codes (documented in docs/cli.md)."""

    OK = 0
    INTERNAL = 1  # a bug in Tessera: please report it with the traceback (-v)
    USAGE = 2  # bad command line
    BAD_USD = 3  # the file is missing or not a USD stage usd-core can open
    SCENE = 4  # the stage opened but cannot be rendered as asked (bad prim, missing camera)
    OUTPUT = 5  # an output file or folder cannot be written
    PARTIAL = 6  # rendered, but with errors: some prims were skipped
    INTERRUPTED = 130  # cancelled (Ctrl-C, SIGTERM or a progress callback returning False)


class TesseraError(Exception):
    """Base of every user-facing failure; `file` and `prim` say where it is."""

    exit_code: ExitCode = ExitCode.INTERNAL
    kind: str = "error"

    def __init__(self, message: str, *, file: str | None = None, prim: str | None = None):
        super().__init__(message)
        self.message = message
        self.file = file
        self.prim = prim

    def __str__(self) -> str:
        where = ": ".join(str(p) for p in (self.file, self.prim) if p)
        return f"{where}: {self.message}" if where else self.message


class UsageError(TesseraError):
    """The command line or the overrides given to a RenderSession are invalid."""

    exit_code = ExitCode.USAGE
    kind = "usage"


class UsdFileError(TesseraError):
    """The file does not exist, or usd-core cannot open it as a stage."""

    exit_code = ExitCode.BAD_USD
    kind = "usd-file"


class SceneError(TesseraError):
    """The stage opened but cannot be rendered as asked: a camera or settings prim path
    that does not exist or has the wrong type, a RenderVar the renderer cannot produce."""

    exit_code = ExitCode.SCENE
    kind = "scene"


class OutputError(TesseraError):
    """An output file (EXR, preview) or its folder cannot be written."""

    exit_code = ExitCode.OUTPUT
    kind = "output"


class RenderCancelled(TesseraError):
    """The render was interrupted or a progress callback asked to stop."""

    exit_code = ExitCode.INTERRUPTED
    kind = "cancelled"


@dataclass(frozen=True)
class PrimProblem:
    """A problem with one prim that did not stop the render.

    `skipped` problems (the prim was left out, e.g. a mesh with NaN points) make the
    render partial (exit 6); the others are warnings (e.g. an unknown shader replaced by
    the fallback material).
    """

    message: str
    file: str | None = None
    prim: str | None = None
    skipped: bool = False

    def __str__(self) -> str:
        where = ": ".join(str(p) for p in (self.file, self.prim) if p)
        return f"{where}: {self.message}" if where else self.message


EXIT_CODES: dict[type[TesseraError], ExitCode] = {
    UsageError: ExitCode.USAGE,
    UsdFileError: ExitCode.BAD_USD,
    SceneError: ExitCode.SCENE,
    OutputError: ExitCode.OUTPUT,
    RenderCancelled: ExitCode.INTERRUPTED,
}


def exit_code_for(error: BaseException) -> ExitCode:
    """The exit code of any exception: user errors by kind, interrupts 130, bugs 1."""
    if isinstance(error, KeyboardInterrupt):
        return ExitCode.INTERRUPTED
    if isinstance(error, TesseraError):
        for kind in type(error).__mro__:
            if kind in EXIT_CODES:
                return EXIT_CODES[kind]
        return error.exit_code
    return ExitCode.INTERNAL
