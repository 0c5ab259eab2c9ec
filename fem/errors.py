"""User-facing errors.  The CLI prints each as one line and exits non-zero."""


class SceneError(ValueError):
    """A scene file that cannot be run: unknown key, bad value, missing field."""


class ConvergenceError(RuntimeError):
    """The load ramp could not be completed; the message says where it stopped."""
