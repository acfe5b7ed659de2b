"""Errors raised by the numerical core, and the number checks that raise them."""

import dataclasses
import math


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

    def __reduce__(self):
        """Pickled whole (its message and fields), whatever a subclass's ``__init__``
        takes: a refusal raised in a worker process arrives with its text."""
        return _restore, (type(self), self.args, self.__dict__)


def _restore(cls, args: tuple, state: dict) -> Exception:
    error = cls.__new__(cls)
    error.args = args
    error.__dict__.update(state)
    return error


class ShapeError(CoreError, ValueError):
    """An array argument does not have the expected shape or content."""


def check_number(name: str, value, allowed: str, ok) -> float:
    """``value`` as a float if it is a finite number (not a bool) with ``ok(value)``;
    else ParameterError(name, value, allowed)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParameterError(name, value, allowed)
    value = float(value)
    if not (math.isfinite(value) and ok(value)):
        raise ParameterError(name, value, allowed)
    return value


def check_fields(instance, allowed: str, ok, prefix: str = "") -> None:
    """Every field of the (frozen) dataclass ``instance`` through :func:`check_number`
    and stored as its float; an error names ``prefix`` + the field."""
    for field in dataclasses.fields(instance):
        value = check_number(prefix + field.name, getattr(instance, field.name), allowed, ok)
        object.__setattr__(instance, field.name, value)
