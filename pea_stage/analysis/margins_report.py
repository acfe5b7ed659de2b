"""Stability margins per law × stage preset × rate (pea_stage.core.margins) for the
benchmark: the rows of results.json's ``margins`` and the report's section.

Pure: the caller hands in the law specs (:class:`~pea_stage.analysis.benchmark.
LawSpec`, built as the benchmark builds them) and the stage configurations.
"""

from __future__ import annotations

import math
from typing import Mapping

from ..core import margins as mg
from ..core.model import StageModel
from .benchmark import REFERENCE_LAW, LawSpec, build_law, known_parts

MARGIN_KEYS = ("gain_margin_db", "phase_margin_deg", "delay_margin_samples", "crossover_hz",
               "phase_crossover_hz", "gain_reduction_margin_db", "stable",
               "delay_margin_checked", "reason")
STATE_FEEDBACK = "state feedback (the true velocity): not a loop closed on the measurement"


def _clean(value):
    if isinstance(value, bool) or value is None or isinstance(value, str):
        return value
    value = float(value)
    return value if math.isfinite(value) else None


def law_margins(spec: LawSpec, configs: Mapping, model: StageModel = StageModel()) -> list[dict]:
    """One row per stage of ``configs`` ({name: StageConfig}) for the law of ``spec``:
    law, stage, rate_hz and MARGIN_KEYS (C(z) identified once for the law)."""
    period = 1.0 / float(spec.rate_hz)
    controller = None
    found = None
    if spec.law == REFERENCE_LAW:
        found = mg.unavailable(STATE_FEEDBACK)
    elif spec.law in mg.NONLINEAR_LAWS:
        found = mg.unavailable(mg.NONLINEAR_LAWS[spec.law])
    else:
        law, _ = build_law(spec, model)
        try:
            controller = mg.identify_controller(law, model, period=period)
        except ValueError as error:
            found = mg.unavailable(f"no linearisation: {error}")
    rows = []
    for stage, config in configs.items():
        staged = known_parts(spec, config)  # the robust law as identify configures it there
        if found is None and staged != spec:
            margins = mg.margins(build_law(staged, model)[0], config, model, period=period,
                                 name=spec.law)
        else:
            margins = found if found is not None else mg.margins(
                law, config, model, period=period, name=spec.law, controller=controller)
        if margins.stable is False and margins.reason is None:
            margins = margins._replace(reason="the linearised closed loop is unstable")
        values = margins.as_dict()
        rows.append(dict(law=spec.law, stage=stage, rate_hz=float(spec.rate_hz),
                         **{k: _clean(values[k]) for k in MARGIN_KEYS}))
    return rows


def margin_rows(specs: Mapping, configs: Mapping, model: StageModel = StageModel()) -> list[dict]:
    """Rows for every law spec of ``specs`` ({(law, rate): LawSpec}) × stage."""
    rows = []
    for spec in specs.values():
        rows.extend(law_margins(spec, configs, model))
    return rows


def _cell(row) -> str:
    if row is None:
        return ""
    if row["delay_margin_samples"] is None:
        return "n/a"
    gm = "∞" if row["gain_margin_db"] is None else f"{row['gain_margin_db']:.1f}"
    text = f"{gm} / {row['phase_margin_deg']:.0f}° / {row['delay_margin_samples']:.2f}"
    if not row["stable"]:
        return f"**unstable** ({text})"
    return text + (" (not confirmed)" if row["delay_margin_checked"] is False else "")


def margins_table(rows, rate_hz: float) -> str:
    """A markdown table at one rate: a stage per line, a law per column."""
    rows = [r for r in rows if float(r["rate_hz"]) == float(rate_hz)]
    laws = list(dict.fromkeys(r["law"] for r in rows))
    stages = list(dict.fromkeys(r["stage"] for r in rows))
    by = {(r["law"], r["stage"]): r for r in rows}
    lines = ["| stage | " + " | ".join(f"`{law}`" for law in laws) + " |",
             "|---|" + "---|" * len(laws)]
    for stage in stages:
        lines.append(f"| {stage} | " + " | ".join(_cell(by.get((law, stage))) for law in laws)
                     + " |")
    reasons = {r["law"]: r["reason"] for r in rows if r["delay_margin_samples"] is None}
    notes = [f"`{law}`: {reason}." for law, reason in reasons.items() if reason]
    return "\n".join(lines) + "\n" + ("\n" + " ".join(notes) + "\n" if notes else "")


def margins_section(rows) -> str:
    """The report's section: what the figures are, then a table per rate."""
    if not rows:
        return ""
    rates = sorted({float(r["rate_hz"]) for r in rows}, reverse=True)
    parts = [
        "## Stability margins of the linearised loop\n",
        "Cells: gain margin dB / phase margin / delay margin (samples), from "
        "`pea_stage.core.margins`: C(z) identified from the law's own update (the loop on "
        "the nominal linear stage, 1 nm on the measurement), P(z) the stage's linear part "
        "(ZOH, model error, creep, second mode, sensor delay; hysteresis at its chord "
        "gain). The phase and delay margins are the smallest lag, and the smallest extra "
        "pure loop delay, that put a gain crossover on −1; ∞: no phase crossover with "
        "|L| < 1. **unstable**: the linearised closed loop diverges on that stage (its "
        "figures are then not margins). *not confirmed*: the law on the linear stage with "
        f"max({mg.CHECK_SAMPLES:g} samples, {mg.CHECK_FRACTION:.0%}) less delay than the "
        "margin does not decay, or with as much more does. `results.json` → `margins` has "
        "the crossovers and the gain reduction margins too.\n",
    ]
    for rate in rates:
        parts.append(f"### {rate / 1000:g} kHz\n" if rate >= 1000 else f"### {rate:g} Hz\n")
        parts.append(margins_table(rows, rate))
    return "\n".join(parts)


__all__ = ["MARGIN_KEYS", "law_margins", "margin_rows", "margins_section", "margins_table"]
