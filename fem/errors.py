"""User-facing errors.  The CLI prints each as one line and exits non-zero."""

from scenes.errors import SceneError

__all__ = ["ConvergenceError", "SceneError"]


class ConvergenceError(RuntimeError):
    """The load ramp could not be completed; the message says where it stopped."""
