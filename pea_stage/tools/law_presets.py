"""The law presets the benchmark, its Monte Carlo runs and ``tune`` start from.

``robust_ntsmc``: config/robust/robust_ntsmc_<rate>hz.yaml over the built-in
ROBUST_10KHZ / ROBUST_1KHZ if it exists, else the built-in preset; the tuned baselines
``pid_ff``, ``irc_pi``, ``sign_smc``: config/baselines/<law>_<rate>hz.yaml, required;
the published ``ntsmc``: config/thesis.yaml gains (state feedback).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import yaml

from ..analysis import benchmark as bm
from ..core.robust_ntsmc import ROBUST_10KHZ, ROBUST_1KHZ
from ..presets import PresetError, _search_dirs, preset_gains

BUILT_IN_ROBUST = {10_000.0: ("ROBUST_10KHZ", ROBUST_10KHZ), 1_000.0: ("ROBUST_1KHZ", ROBUST_1KHZ)}
PUBLISHED_PRESET = "thesis"
FINITE_TIME_PRESET = "finite_time"


class BenchmarkError(Exception):
    """A preset the benchmark needs is missing or malformed (exit status 2)."""


def _preset_file(subdir: str, name: str) -> tuple[Path, str] | None:
    """(path, display name) of config/<subdir>/<name> in the first config dir that has it."""
    for directory in _search_dirs():
        path = directory / subdir / name
        if path.is_file():
            return path, f"config/{subdir}/{name}"
    return None


def _read_gains(path: Path, shown: str, law: str, rate_hz: float) -> dict:
    try:
        document = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as error:
        raise BenchmarkError(f"cannot read {shown}: {error}") from None
    if not isinstance(document, dict) or not isinstance(document.get("gains"), dict):
        raise BenchmarkError(f"{shown}: expected a mapping with a 'gains' mapping, found "
                             f"{type(document).__name__}")
    if document.get("law", law) != law:
        raise BenchmarkError(f"{shown}: law: expected {law!r}, found {document.get('law')!r}")
    if float(document.get("rate_hz", rate_hz)) != float(rate_hz):
        raise BenchmarkError(f"{shown}: rate_hz: expected {rate_hz:g}, found "
                             f"{document.get('rate_hz')!r}")
    return dict(document["gains"])


def law_spec(law: str, rate_hz: float) -> bm.LawSpec:
    """The law at a rate from its preset (see the module text)."""
    rate_hz = float(rate_hz)
    if law == bm.ROBUST_LAW:
        name, design = BUILT_IN_ROBUST[rate_hz]
        found = _preset_file("robust", f"robust_ntsmc_{int(rate_hz)}hz.yaml")
        if found is not None:  # the fields it names over the built-in preset of the rate
            gains = _read_gains(*found, law, rate_hz)
            return bm.LawSpec(law, rate_hz, {**design.as_dict(), **gains},
                              f"{found[1]} (over the built-in {name})")
        return bm.LawSpec(law, rate_hz, design.as_dict(),
                          f"built-in {name} (pea_stage.core.robust_ntsmc)")
    if law in bm.BASELINES:
        found = _preset_file("baselines", f"{law}_{int(rate_hz)}hz.yaml")
        if found is None:
            raise BenchmarkError(f"no tuned preset for {law} at {rate_hz:g} Hz: expected "
                                 f"config/baselines/{law}_{int(rate_hz)}hz.yaml "
                                 "(scripts/tune_baselines.py writes it)")
        return bm.LawSpec(law, rate_hz, _read_gains(*found, law, rate_hz), found[1])
    if law == bm.REFERENCE_LAW:
        return published_spec(PUBLISHED_PRESET, rate_hz)
    raise BenchmarkError(f"unknown law {law!r}: expected one of {', '.join(bm.ALL_LAWS)}")


def published_spec(preset: str, rate_hz: float) -> bm.LawSpec:
    """The published law with the gains of config/<preset>.yaml."""
    try:
        gains = dataclasses.asdict(preset_gains(preset))
    except PresetError as error:
        raise BenchmarkError(str(error)) from None
    return bm.LawSpec(bm.REFERENCE_LAW, float(rate_hz), gains,
                      f"config/{preset}.yaml (published structure, state feedback)")
