"""Errors raised for dimensions that cannot make a valid geometry."""


class GeometryError(ValueError):
    """A dimension or combination of dimensions that cannot be meshed."""


def require(cond: bool, message: str) -> None:
    if not cond:
        raise GeometryError(message)
