"""The law presets the benchmark, its Monte Carlo runs and ``tune`` start from.

``robust_ntsmc`` and the tuned baselines ``pid_ff``, ``irc_pi``, ``sign_smc``: the gains
of the law's params file config/controller/<law>_<10khz|1khz>.yaml (robust_ntsmc also
_20khz), required
(:func:`pea_stage.presets.law_gains`); the published ``ntsmc``: config/thesis.yaml gains
(state feedback).
"""

from __future__ import annotations

import dataclasses

from ..analysis import benchmark as bm
from ..presets import PresetError, law_gains, law_rates, preset_gains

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


def law_specs(laws, rates) -> dict:
    """{(law, rate): :func:`law_spec`} for every law at every rate, but at a rate outside
    the benchmark's default ones (bm.EXTRA_RATES_HZ: 20 kHz) only the laws with a params
    file there (pea_stage.presets.law_rates: the robust law)."""
    return {(law, float(rate)): law_spec(law, rate) for rate in rates for law in laws
            if float(rate) in bm.RATES_HZ or float(rate) in law_rates(law)}


def published_spec(preset: str, rate_hz: float) -> bm.LawSpec:
    """The published law with the gains of config/<preset>.yaml."""
    try:
        gains = dataclasses.asdict(preset_gains(preset))
    except PresetError as error:
        raise BenchmarkError(str(error)) from None
    return bm.LawSpec(bm.REFERENCE_LAW, float(rate_hz), gains,
                      f"config/{preset}.yaml (published structure, state feedback)")
