"""Errors raised by the numerical core."""


class CoreError(Exception):
    """Base class of every error raised by :mod:`pea_stage.core`."""


class ParameterError(CoreError, ValueError):
    """A parameter is out of its allowed range or inconsistent with another.

    The message names the parameter, its value and what is allowed.
    """

    def __init__(self, name: str, value: object, allowed: str) -> None:
        self.name = name
        self.value = value
        self.allowed = allowed
        super().__init__(f"{name} = {value!r} is invalid: allowed {allowed}")


class ShapeError(CoreError, ValueError):
    """An array argument does not have the expected shape or content."""
