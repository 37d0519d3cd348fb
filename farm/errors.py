"""One exception type per failure kind of the farm.

The HTTP layer (service/errors.py) and the CLIs map these to statuses and exit codes in
one place; nothing below the API knows about HTTP.
"""

from __future__ import annotations


class FarmError(Exception):
    """Base of every farm error a user or a worker can cause."""

    def __init__(self, message: str, *, detail: object | None = None) -> None:
        super().__init__(message)
        self.message = message
        self.detail = detail


class JobSpecError(FarmError):
    """A job spec (or an OpenJD template) that does not describe a valid job."""


class FrameRangeError(JobSpecError):
    """A frame range expression that cannot be parsed (`1-100x2`, `1,5,9`...)."""


class LimitExceededError(FarmError):
    """A job bigger than this farm takes: tasks, frames, resolution, samples, or the queue
    as a whole (the limits are the server's settings, farm/manager/limits.py)."""


class NotFoundError(FarmError):
    """A job, task, worker, output or bundle that does not exist."""


class InvalidTransitionError(FarmError):
    """A state change that the state machine does not allow from the current state."""


class LeaseLostError(FarmError):
    """A worker spoke for a task it no longer holds (expired, cancelled or reassigned).

    The worker must stop its copy of the task: there is never a second live copy.
    """


class UnauthorizedError(FarmError):
    """No token, or a token that is unknown or revoked."""


class ForbiddenError(FarmError):
    """A valid token whose role does not allow the operation."""


class BundleError(FarmError):
    """An uploaded bundle that is unsafe or unreadable (absolute paths, `..`, links
    pointing outside, zip bombs, not a USD file)."""


class AssetOutsideRootsError(FarmError):
    """A stage that references files outside its bundle and the configured shared roots."""


class PayloadTooLargeError(FarmError):
    """An upload larger than the configured limit."""


class OutputPathError(FarmError):
    """An output name that would escape the job's output folder."""


class AssemblyError(FarmError):
    """Tiles or sample passes of a frame that cannot be assembled into one image."""


class RenderError(FarmError):
    """The renderer reported an error for a task (bad scene, missing camera...)."""


class SceneRenderError(RenderError):
    """A render that failed for a reason of the stage itself (it does not open, a camera
    or settings prim is missing, a render setting is invalid, a file is outside the job's
    roots): the same attempt fails the same way on any worker, so it is not retried."""


class RenderCrashError(FarmError):
    """The render subprocess died (signal, out-of-memory kill, non-zero exit)."""


class RenderCancelledError(FarmError):
    """The render subprocess was stopped on purpose (cancel, lost lease, shutdown)."""


class DependencyError(JobSpecError):
    """Job dependencies that cannot be: an unknown job, the job itself, one that failed or
    was cancelled (the dependent could never run), or a cycle."""


class StageRenderError(SceneRenderError):
    """A scene error that holds for every task of the job: the stage does not open, or
    opening it for rendering failed (a missing camera or settings prim, a setting refused
    at the stage's default time), before any frame was asked for. The whole job fails at
    once (farm/state_machine/tasks.py JOB_REASONS)."""
