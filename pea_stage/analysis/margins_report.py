"""Stability margins per law × stage preset × rate (pea_stage.core.margins) for the
benchmark: the rows of results.json's ``margins`` and the report's section.

Pure: the caller hands in the law specs (:class:`~pea_stage.analysis.benchmark.
LawSpec`, built as the benchmark builds them) and the stage configurations.
"""

from __future__ import annotations

import math
from typing import Mapping, NamedTuple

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


def linearised_law(spec: LawSpec, model: StageModel, period: float):
    """(the law, its identified C(z) or None, the margins row of why there is none or
    None): C(z) identified once for a law's rows."""
    if spec.law == REFERENCE_LAW:
        return None, None, mg.unavailable(STATE_FEEDBACK)
    if spec.law in mg.NONLINEAR_LAWS:
        return None, None, mg.unavailable(mg.NONLINEAR_LAWS[spec.law])
    law, _ = build_law(spec, model)
    try:
        return law, mg.identify_controller(law, model, period=period), None
    except ValueError as error:
        return law, None, mg.unavailable(f"no linearisation: {error}")


def law_margins(spec: LawSpec, configs: Mapping, model: StageModel = StageModel()) -> list[dict]:
    """One row per stage of ``configs`` ({name: StageConfig}) for the law of ``spec``:
    law, stage, rate_hz and MARGIN_KEYS (C(z) identified once for the law)."""
    period = 1.0 / float(spec.rate_hz)
    law, controller, found = linearised_law(spec, model, period)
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


# -- over a family's draw ---------------------------------------------------------------

FAMILY_FIGURES = ("gain_margin_db", "phase_margin_deg", "delay_margin_samples",
                  "delay_tolerated_samples")
FAMILY_QUANTILES = (5.0, 50.0, 95.0)


class FamilyMarginsTask(NamedTuple):
    """One law on a chunk of a family's plants ((index, StageConfig), ...)."""

    spec: LawSpec
    plants: tuple


def family_margin_rows(task: FamilyMarginsTask, model: StageModel = StageModel()) -> list[dict]:
    """The margins of the law on each plant as it is drawn: the law is told nothing of the
    plant (no delay, no notch: not :func:`~pea_stage.analysis.benchmark.known_parts`).
    Row: plant, law, rate_hz, MARGIN_KEYS and ``delay_tolerated_samples``, the plant's
    own sensor delay plus the delay margin (the loop delay this law stands on it)."""
    spec = task.spec
    period = 1.0 / float(spec.rate_hz)
    law, controller, found = linearised_law(spec, model, period)
    rows = []
    for index, config in task.plants:
        margins = found if found is not None else mg.margins(
            law, config, model, period=period, name=spec.law, controller=controller)
        if margins.stable is False and margins.reason is None:
            margins = margins._replace(reason="the linearised closed loop is unstable")
        values = {k: _clean(v) for k, v in margins.as_dict().items() if k in MARGIN_KEYS}
        dm = values["delay_margin_samples"]
        tolerated = None if dm is None or not values["stable"] else \
            float(config.sensor.delay_samples) + dm
        rows.append(dict(plant=index, law=spec.law, rate_hz=float(spec.rate_hz), **values,
                         delay_tolerated_samples=tolerated))
    return rows


def _ranked(rows, figure: str) -> list[float]:
    """The figure per plant for ranking from the worst: an unstable loop -inf, no phase
    crossover (gain margin None on a stable loop) +inf."""
    out = []
    for row in rows:
        value = row[figure]
        if not row["stable"]:
            out.append(-math.inf)
        elif value is None:
            out.append(math.inf if figure == "gain_margin_db" else -math.inf)
        else:
            out.append(float(value))
    return sorted(out)


def _quantile(ranked: list[float], q: float) -> float:
    """Linear between order statistics; next to an unstable loop (-inf) the quantile is
    -inf, next to an infinite gain margin it is the finite neighbour (the lower one)."""
    h = (len(ranked) - 1) * q / 100.0
    lo, hi = math.floor(h), math.ceil(h)
    a, b = ranked[lo], ranked[hi]
    if lo == hi or a == b or a == -math.inf:
        return a
    if b == math.inf:
        return a
    return a + (h - lo) * (b - a)


def family_margin_distribution(rows) -> dict:
    """{law: {"n", "unstable", figure: {"min", "p5", "p50", "p95"}}}: -inf is an
    unstable loop (it ranks under every margin), +inf a gain margin without a phase
    crossover."""
    groups: dict = {}
    for row in rows:
        groups.setdefault(row["law"], []).append(row)
    out: dict = {}
    for law, group in groups.items():
        entry = {"n": len(group), "unstable": sum(1 for r in group if r["stable"] is False),
                 "unavailable": sum(1 for r in group if r["stable"] is None)}
        if entry["unavailable"] == len(group):
            entry["reason"] = group[0]["reason"]
            out[law] = entry
            continue
        for figure in FAMILY_FIGURES:
            ranked = _ranked(group, figure)
            entry[figure] = {"min": ranked[0], **{f"p{q:g}": _quantile(ranked, q)
                                                  for q in FAMILY_QUANTILES}}
        out[law] = entry
    return out


def _value(v: float, digits: str = ".3g") -> str:
    if v == -math.inf:
        return "unstable"
    if v == math.inf:
        return "∞"
    return format(v, digits)


def family_margins_table(distribution: dict) -> str:
    """A markdown table: a law per line, p5 / p50 / p95 and the min of each figure."""
    names = {"gain_margin_db": "gain margin dB", "phase_margin_deg": "phase margin °",
             "delay_margin_samples": "delay margin (samples)",
             "delay_tolerated_samples": "delay tolerated (samples)"}
    lines = ["| law | unstable | " + " | ".join(f"{names[f]} min / p5 / p50 / p95"
                                                for f in FAMILY_FIGURES) + " |",
             "|---|---|" + "---|" * len(FAMILY_FIGURES)]
    for law, entry in distribution.items():
        if "reason" in entry:
            lines.append(f"| {law} | n/a | " + " | ".join("n/a" for _ in FAMILY_FIGURES)
                         + " |")
            continue
        cells = [" / ".join(_value(entry[f][k]) for k in ("min", "p5", "p50", "p95"))
                 for f in FAMILY_FIGURES]
        lines.append(f"| {law} | {entry['unstable']}/{entry['n']} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def json_safe(distribution: dict) -> dict:
    """The distribution with ±inf as the strings "inf" / "-inf" (JSON has neither)."""
    def clean(v):
        if isinstance(v, dict):
            return {k: clean(x) for k, x in v.items()}
        if isinstance(v, float) and not math.isfinite(v):
            return "inf" if v > 0 else "-inf"
        return v
    return clean(distribution)


__all__ = ["FAMILY_FIGURES", "FamilyMarginsTask", "MARGIN_KEYS", "family_margin_distribution",
           "family_margin_rows", "family_margins_table", "json_safe", "law_margins",
           "margin_rows", "margins_section", "margins_table"]
