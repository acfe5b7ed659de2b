"""The node parameter of an options field, written beside the field.

The options dataclasses of the backends and the safety layer (PiGcsOptions,
DaqOptions, SafetyConfig) declare each option that is also a plant parameter with
:func:`option`: its default, unit, description and range, once.
:func:`pea_stage.param_spec.option_specs` builds the ParamSpecs from them; the plant
takes the options back by :func:`parameter_fields`. Plain ``dataclasses.field``
metadata: ROS-free.
"""

from __future__ import annotations

from dataclasses import MISSING, field, fields

PARAM = "param"


def option(default, unit: str = "-", description: str = "", lo=None, hi=None, *,
           gt: bool = False, read_only: bool = True, choices=(), name: str | None = None,
           parameter_default=MISSING):
    """A dataclass field that is also a node parameter.

    ``lo``/``hi``: the parameter's inclusive range (``gt``: ``lo`` excluded); ``name``:
    the parameter's name if not the field's; ``parameter_default``: the parameter's
    default if not the field's (e.g. "" where the field's is None)."""
    meta = dict(unit=unit, description=description, minimum=lo, maximum=hi,
                exclusive_minimum=gt, read_only=read_only, choices=tuple(choices), name=name,
                default=default if parameter_default is MISSING else parameter_default)
    return field(default=default, metadata={PARAM: meta})


def parameter_fields(cls) -> dict[str, str]:
    """{field name: parameter name (without the prefix)} of ``cls``'s parameter fields,
    in field order."""
    return {f.name: f.metadata[PARAM]["name"] or f.name for f in fields(cls)
            if PARAM in f.metadata}


def parameter_metadata(cls):
    """(field name, its parameter metadata) of ``cls``'s parameter fields."""
    return [(f.name, f.metadata[PARAM]) for f in fields(cls) if PARAM in f.metadata]


__all__ = ["PARAM", "option", "parameter_fields", "parameter_metadata"]
