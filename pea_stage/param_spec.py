"""A node parameter's declaration (:class:`ParamSpec`) and its check (:func:`check`).

Pure Python (no rclpy). Types: ``double`` accepts integers too (a YAML ``1`` for a
double is common and is coerced to 1.0); ``integer``; ``bool``; ``string``
(``choices`` if given); ``double_array``; ``string_array``. :func:`option_specs` builds
the specs of an options dataclass from its fields' metadata
(:mod:`pea_stage.backends.field_options`), so each backend option is written once.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .backends.field_options import parameter_metadata
from .core.errors import ParameterError

DOUBLE = "double"
INTEGER = "integer"
BOOL = "bool"
STRING = "string"
DOUBLE_ARRAY = "double_array"
STRING_ARRAY = "string_array"


@dataclass(frozen=True)
class ParamSpec:
    name: str
    type: str
    default: object
    unit: str
    description: str
    minimum: float | None = None  # inclusive
    maximum: float | None = None  # inclusive
    choices: tuple[str, ...] = ()
    read_only: bool = False  # fixed after start-up (changing it live is refused)
    exclusive_minimum: bool = False

    def allowed(self) -> str:
        if self.choices:
            return "one of " + ", ".join(self.choices)
        kind = {DOUBLE: "a finite number", INTEGER: "an integer", BOOL: "true or false",
                STRING: "a string", DOUBLE_ARRAY: "a non-empty list of finite numbers",
                STRING_ARRAY: "a list of strings"}[self.type]
        bounds = []
        if self.minimum is not None:
            bounds.append(f"{'>' if self.exclusive_minimum else '>='} {self.minimum:g}")
        if self.maximum is not None:
            bounds.append(f"<= {self.maximum:g}")
        return kind + (" " + " and ".join(bounds) if bounds else "")


def check(spec: ParamSpec, value: object) -> object:
    """Return ``value`` coerced to the spec's type, or raise :class:`ParameterError`."""
    bad = ParameterError(spec.name, value, spec.allowed())
    if spec.type == BOOL:
        if not isinstance(value, bool):
            raise bad
        return value
    if spec.type == STRING:
        if not isinstance(value, str) or (spec.choices and value not in spec.choices):
            raise bad
        return value
    if spec.type == STRING_ARRAY:
        if value is None:  # what `name:=[]` gives: an empty array of no type
            return ()
        if isinstance(value, (str, bytes)) or not hasattr(value, "__iter__"):
            raise bad
        items = list(value)
        if not all(isinstance(item, str) for item in items):
            raise bad
        return tuple(items)
    if spec.type == DOUBLE_ARRAY:
        if isinstance(value, (str, bytes)) or not hasattr(value, "__iter__"):
            raise bad
        items = list(value)
        if not items:
            raise bad
        return tuple(_bounded(spec, item, bad) for item in items)
    if spec.type == INTEGER:
        if isinstance(value, bool) or not isinstance(value, int):
            raise bad
        return int(_bounded(spec, value, bad))
    return _bounded(spec, value, bad)


def _bounded(spec: ParamSpec, value: object, bad: ParameterError) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise bad
    number = float(value)
    if not math.isfinite(number):
        raise bad
    if spec.minimum is not None:
        if number < spec.minimum or (spec.exclusive_minimum and number == spec.minimum):
            raise bad
    if spec.maximum is not None and number > spec.maximum:
        raise bad
    return number


def _d(name, default, unit, description, lo=None, hi=None, *, gt=False, ro=False):
    return ParamSpec(name, DOUBLE, float(default), unit, description, lo, hi,
                     read_only=ro, exclusive_minimum=gt)


def _i(name, default, unit, description, lo=None, hi=None, *, ro=True):
    return ParamSpec(name, INTEGER, int(default), unit, description, lo, hi, read_only=ro)


def _s(name, default, description, choices=(), *, unit="-", ro=True):
    return ParamSpec(name, STRING, default, unit, description, choices=choices, read_only=ro)



def _kind(value) -> str:
    if isinstance(value, bool):
        return BOOL
    if isinstance(value, int):
        return INTEGER
    if isinstance(value, float):
        return DOUBLE
    if isinstance(value, str):
        return STRING
    return DOUBLE_ARRAY


def option_specs(prefix: str, cls, *, label: bool = True) -> tuple[ParamSpec, ...]:
    """The ParamSpecs ``<prefix>.<name>`` of the parameter fields of the options
    dataclass ``cls``, in field order (``label``: descriptions start "<prefix>: ")."""
    out = []
    for field_name, meta in parameter_metadata(cls):
        default, kind = meta["default"], _kind(meta["default"])
        default = {DOUBLE: float, INTEGER: int}.get(kind, lambda v: v)(default)
        if kind == DOUBLE_ARRAY:
            default = tuple(float(v) for v in default)
        out.append(ParamSpec(
            f"{prefix}.{meta['name'] or field_name}", kind, default, meta["unit"],
            (f"{prefix}: " if label else "") + meta["description"], meta["minimum"],
            meta["maximum"], meta["choices"], meta["read_only"], meta["exclusive_minimum"]))
    return tuple(out)
