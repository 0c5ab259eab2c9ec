"""Errors raised for bad material input; the CLI prints them as one line."""


class MaterialError(ValueError):
    """A material law, parameter or preset that cannot be used."""
