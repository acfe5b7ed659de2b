"""Named stage presets: the YAML files in config/stages/ (ROS-free).

A stage preset is a plain YAML mapping (not a ROS parameter file) with one section
per part of :class:`~pea_stage.core.stage.StageConfig`::

    description: free text
    base: realistic            # optional: start from another preset (name or path)
    hysteresis: {A: 0.406, beta: 0.045, gamma: 0.045, d: 1.43}
    creep: {per_decade: 0.015, tau_min_s: 0.03, tau_max_s: 3000, modes_per_decade: 1}
    second_mode: off           # off / null: the part is switched off; or
                               #   {frequency_hz, damping, gain_fraction, topology:
                               #   parallel (modal sum) or series (seen by the sensor)}
    sensor: {noise_rms_nm: 1.0, adc_bits: 16, range_um: [-25, 125], delay_samples: 0}
                               # delay_samples may be fractional (e.g. 1.5)
    drive: {dac_bits: 16, dac_range_v: [-5, 20], amplifier_limits_v: [-4, 20]}
    model_error: {a0: 1.1}
    travel_um: [-11, 70]       # optional: the closed-loop travel (not simulated; a
                               #   benchmark places its references inside it)

A part that is absent is off (sensor, drive and model_error: ideal). With ``base``
the sections are merged key by key over the base's, so a corner preset names only
what it changes. Errors name the file, the key, what was expected and what was
found.
"""

from __future__ import annotations

from dataclasses import fields
from pathlib import Path

import yaml

from .core.errors import ParameterError
from .core.stage import (Creep, Drive, Hysteresis, ModelError, SecondMode, Sensor,
                         StageConfig)
from .presets import _search_dirs

PART_TYPES = {
    "hysteresis": Hysteresis,
    "creep": Creep,
    "second_mode": SecondMode,
    "sensor": Sensor,
    "drive": Drive,
    "model_error": ModelError,
}
TOP_KEYS = ("base", "description", *PART_TYPES, "travel_um")


class StageError(ValueError):
    """A stage preset cannot be found, read or validated."""


def stage_dirs() -> list[Path]:
    return [directory / "stages" for directory in _search_dirs()]


def stage_names() -> list[str]:
    return sorted({p.stem for d in stage_dirs() if d.is_dir() for p in d.glob("*.yaml")})


def find_stage(name_or_path: str | Path, relative_to: Path | None = None) -> Path:
    """A stage preset file: an existing YAML path, or a name in config/stages/."""
    path = Path(name_or_path)
    if path.suffix in (".yaml", ".yml"):
        for candidate in ([relative_to / path] if relative_to and not path.is_absolute()
                          else []) + [path]:
            if candidate.is_file():
                return candidate
        raise StageError(f"stage preset file {str(path)!r} not found")
    for directory in stage_dirs():
        candidate = directory / f"{name_or_path}.yaml"
        if candidate.is_file():
            return candidate
    raise StageError(f"unknown stage {str(name_or_path)!r}: expected a YAML path or one of "
                     f"{', '.join(stage_names())}")


def _read(path: Path) -> dict:
    try:
        document = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as error:
        raise StageError(f"cannot read stage preset {path}: {error}") from None
    if document is None:
        return {}
    if not isinstance(document, dict):
        raise StageError(f"{path}: expected a mapping of parts, found "
                         f"{type(document).__name__}")
    return document


def _merged_sections(path: Path, seen: tuple[Path, ...] = ()) -> dict:
    """The preset's part sections merged over its base's ({part: dict or None})."""
    resolved = path.resolve()
    if resolved in seen:
        chain = " -> ".join(str(p) for p in (*seen, resolved))
        raise StageError(f"{path}: base presets form a cycle: {chain}")
    document = _read(path)
    unknown = sorted(str(k) for k in document if k not in TOP_KEYS)
    if unknown:
        raise StageError(f"{path}: unknown key {unknown[0]!r}: expected one of "
                         f"{', '.join(TOP_KEYS)}")
    sections: dict = {}
    base = document.get("base")
    if base is not None:
        if not isinstance(base, str):
            raise StageError(f"{path}: base: expected a preset name or path, found {base!r}")
        sections = _merged_sections(find_stage(base, relative_to=path.parent),
                                    (*seen, resolved))
    if "travel_um" in document:
        sections["travel_um"] = document["travel_um"]
    for part, cls in PART_TYPES.items():
        if part not in document:
            continue
        value = document[part]
        if value is None or value is False:  # YAML off, false, null or empty
            sections[part] = None
            continue
        if not isinstance(value, dict):
            raise StageError(f"{path}: {part}: expected a mapping of parameters or off, "
                             f"found {value!r}")
        allowed = [f.name for f in fields(cls)]
        for key in value:
            if key not in allowed:
                raise StageError(f"{path}: unknown key '{part}.{key}': expected one of "
                                 f"{', '.join(allowed)}")
        sections[part] = {**(sections.get(part) or {}), **value}
    return sections


def load_stage(name_or_path: str | Path) -> StageConfig:
    """The validated :class:`StageConfig` of a preset name or YAML path."""
    path = find_stage(name_or_path)
    sections = _merged_sections(path)
    parts = {}
    for part, cls in PART_TYPES.items():
        values = sections.get(part)
        try:
            if values is None:
                parts[part] = None if part in ("hysteresis", "creep", "second_mode") else cls()
            else:
                parts[part] = cls(**{k: tuple(v) if isinstance(v, list) else v
                                     for k, v in values.items()})
        except ParameterError as error:
            name = error.name if "." in error.name else f"{part}.{error.name}"
            raise StageError(f"{path}: {name}: expected {error.allowed}, "
                             f"found {error.value!r}") from None
    travel = sections.get("travel_um")
    try:
        return StageConfig(**parts, travel_um=tuple(travel) if isinstance(travel, list)
                           else travel)
    except ParameterError as error:
        raise StageError(f"{path}: travel_um: expected {error.allowed}, "
                         f"found {travel!r}") from None


def stage_description(name_or_path: str | Path) -> str:
    """The preset's ``description`` (its base's if it has none)."""
    path = find_stage(name_or_path)
    document = _read(path)
    if isinstance(document.get("description"), str):
        return document["description"]
    base = document.get("base")
    return stage_description(find_stage(base, path.parent)) if isinstance(base, str) else ""
