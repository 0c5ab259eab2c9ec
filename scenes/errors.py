"""The one error of the scene layer: the CLI prints it as one line and exits 2."""


class SceneError(ValueError):
    """A scene file that cannot be run: unknown key, bad value, missing field."""
