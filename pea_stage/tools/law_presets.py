"""The law presets the benchmark, its Monte Carlo runs and ``tune`` start from.

``robust_ntsmc`` and the tuned baselines ``pid_ff``, ``irc_pi``, ``sign_smc``: the gains
of the law's params file config/controller/<law>_<10khz|1khz>.yaml, required
(:func:`pea_stage.presets.law_gains`); the published ``ntsmc``: config/thesis.yaml gains
(state feedback).
"""

from __future__ import annotations

import dataclasses

from ..analysis import benchmark as bm
from ..presets import PresetError, law_gains, preset_gains

PUBLISHED_PRESET = "thesis"
FINITE_TIME_PRESET = "finite_time"


class BenchmarkError(Exception):
    """A preset the benchmark needs is missing or malformed (exit status 2)."""


def law_spec(law: str, rate_hz: float) -> bm.LawSpec:
    """The law at a rate from its preset (see the module text)."""
    rate_hz = float(rate_hz)
    if law == bm.ROBUST_LAW or law in bm.BASELINES:
        try:
            gains, path = law_gains(law, rate_hz)
        except PresetError as error:
            raise BenchmarkError(str(error)) from None
        return bm.LawSpec(law, rate_hz, gains, f"config/controller/{path.name}")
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
