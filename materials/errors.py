"""Errors raised for bad material input; the CLI prints them as one line."""


class MaterialError(ValueError):
    """A material law, parameter or preset that cannot be used.  ``key`` names the material
    table's field at fault, when it is one (the scene layer then reports
    ``scene.materials.<region>.<key>``)."""

    def __init__(self, message: str, key: str = "") -> None:
        super().__init__(message)
        self.key = key
