"""User-facing errors.  The CLI prints each as one line and exits non-zero."""

from scenes.errors import SceneError

__all__ = ["SECONDARY", "ConvergenceError", "SceneError"]

# The attribute a run sets on an exception raised on one rank because another rank failed first
# and removed the run's partial folder: the job is already being aborted, and only the first
# failure is reported (fem.cli).
SECONDARY = "spa_after_another_rank_failed"


class ConvergenceError(RuntimeError):
    """The load ramp could not be completed; the message says where it stopped."""
