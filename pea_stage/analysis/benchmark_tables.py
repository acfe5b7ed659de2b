"""The benchmark's tables: the summary on stdout and the sections of report.md.

Everything written here is computed from the rows of
:mod:`pea_stage.analysis.benchmark` (and the traces and claim runs the tool hands
in): the tables, the "where the robust NTSMC wins and where it loses" paragraphs,
the check of the realistic-stage targets and the published claims. No claim is hand-written.
:mod:`pea_stage.analysis.benchmark_report` assembles report.md from them.
"""

from __future__ import annotations

import math

import numpy as np

from .benchmark import (BASELINES, CONTROLLER_LIMITS_V, CORNERS, DECAY_LEVELS, FAMILIES,
                        PEAK_TO_PEAK_UM, REFERENCE_LAW, ROBUST_LAW, zero_crossings)
from .benchmark_compare import compare, index
from .tables import Table

TRACKING_FAMILIES = ("complex", "sine", "triangle")
LAW_ORDER = (ROBUST_LAW, *BASELINES, REFERENCE_LAW)


# -- formatting -------------------------------------------------------------------

def fmt(value, digits: int = 3) -> str:
    """A number for a table: None -> "–", 3 significant digits, no exponent below 1e4."""
    if value is None:
        return "–"
    if isinstance(value, bool):
        return "yes" if value else "no"
    value = float(value)
    if not math.isfinite(value):
        return "nan" if math.isnan(value) else ("∞" if value > 0 else "−∞")
    if value == 0.0:
        return "0"
    if abs(value) >= 1000.0:
        return f"{value:.0f}"
    if abs(value) < 1e-3:
        return f"{value:.1e}"
    return f"{value:.{digits}g}"


def rate_label(rate_hz: float) -> str:
    return f"{rate_hz / 1000:g} kHz"


def ordered(values, order):
    values = list(dict.fromkeys(values))
    return sorted(values, key=lambda v: (order.index(v) if v in order else len(order), v))


def _cell(row, key, scale: float = 1.0) -> str:
    if row is None:
        return ""
    if not row["stable"]:
        return "**lost**" if row["diverged"] else "**unstable**"
    value = row[key]
    return fmt(None if value is None else value * scale)


def _step_cell(row) -> str:
    if row is None:
        return ""
    if not row["stable"]:
        return "**lost**" if row["diverged"] else "**unstable**"
    settling = "not settled" if row["settling_s"] is None else f"{fmt(1000 * row['settling_s'])} ms"
    return f"{settling} ({fmt(row['overshoot_pct'])} %)"


def _track_cell(row) -> str:
    if row is None:
        return ""
    if not row["stable"]:
        return "**lost**" if row["diverged"] else f"**unstable** (max {fmt(row['max_pct'])})"
    return f"{fmt(row['rmse_pct'])} / {fmt(row['max_pct'])}"


def _references(rows, family):
    names = [r["reference"] for r in rows if r["family"] == family]

    def key(name):
        if family == "step":
            return float(name.split("_")[1][:-2])
        if family in ("sine", "triangle"):
            return float(name.split("_")[1][:-2])
        return 0.0
    return sorted(dict.fromkeys(names), key=key)


# -- the summary on stdout ------------------------------------------------------------

def summary_table(rows, rate_hz: float) -> Table:
    """Robust NTSMC against the baselines, one line per stage × reference: RMSE % /
    max % (tracking) or settling ms (overshoot %) (steps)."""
    laws = ordered((r["law"] for r in rows if r["rate_hz"] == rate_hz), LAW_ORDER)
    table = Table(f"benchmark at {rate_label(rate_hz)}: tracking RMSE % / max % of p-p; steps "
                  f"settling ms (overshoot %)", ["stage", "reference", *laws])
    by = index(rows)
    stages = list(dict.fromkeys(r["stage"] for r in rows if r["rate_hz"] == rate_hz))
    references = list(dict.fromkeys(r["reference"] for r in rows if r["rate_hz"] == rate_hz))
    for stage in stages:
        for reference in references:
            cells = []
            for law in laws:
                row = by.get((law, stage, reference, rate_hz))
                if row is None:
                    cells.append("")
                elif row["family"] == "step":
                    cells.append(_step_cell(row).replace("**", ""))
                else:
                    cells.append(_track_cell(row).replace("**", ""))
            if any(cells):
                table.add([stage, reference, *cells])
    return table


def summary_text(rows) -> str:
    rates = sorted({r["rate_hz"] for r in rows}, reverse=True)
    return "\n".join(summary_table(rows, rate).text() for rate in rates)


# -- the tables of the report ------------------------------------------------------------

def _complex_table(by, laws, stages, rate_hz: float) -> Table:
    table = Table(f"complex signal, {rate_label(rate_hz)}",
                  ["law", "stage", "RMSE %", "max %", "TV(u) V/s", "u energy > 100 Hz",
                   "u RMS V", "u at limit %"])
    for law in laws:
        for stage in stages:
            row = by.get((law, stage, "complex", rate_hz))
            if row is None:
                continue
            table.add([law, stage, _cell(row, "rmse_pct"), _cell(row, "max_pct"),
                       _cell(row, "tv_u_per_s"), _cell(row, "hf_fraction"),
                       _cell(row, "u_rms_v"), _cell(row, "at_limit_pct")])
    return table


def _per_reference_table(title: str, by, laws, stages, references, rate_hz: float,
                         figure: str, cell) -> Table:
    """law × stage, two columns per reference: ``cell(row)`` (headed ``figure``) and TV(u)."""
    columns = ["law", "stage"]
    for name in references:
        columns += [f"{name}: {figure}", f"{name}: TV(u) V/s"]
    table = Table(title, columns)
    for law in laws:
        for stage in stages:
            cells = []
            for name in references:
                row = by.get((law, stage, name, rate_hz))
                cells += [cell(row), _cell(row, "tv_u_per_s")]
            if any(cells):
                table.add([law, stage, *cells])
    return table


def family_table(rows, family: str, rate_hz: float) -> str:
    rows = [r for r in rows if r["rate_hz"] == rate_hz and r["family"] == family]
    if not rows:
        return ""
    by = index(rows)
    laws = ordered((r["law"] for r in rows), LAW_ORDER)
    stages = list(dict.fromkeys(r["stage"] for r in rows))
    references = _references(rows, family)
    if family == "complex":
        table = _complex_table(by, laws, stages, rate_hz)
    elif family == "step":
        table = _per_reference_table(f"steps from rest, {rate_label(rate_hz)}", by, laws, stages,
                                     references, rate_hz, "settling (overshoot)", _step_cell)
    else:
        table = _per_reference_table(
            f"{family}s of {PEAK_TO_PEAK_UM:g} µm p-p, {rate_label(rate_hz)}", by, laws, stages,
            references, rate_hz, "RMSE / max %", _track_cell)
    return table.markdown()


def headline(rows) -> str:
    """Complex-signal RMSE % on realistic and on the worst corner, per law and rate."""
    by = index(rows)
    rates = sorted({r["rate_hz"] for r in rows}, reverse=True)
    table = Table("complex signal: RMSE % (max %) on realistic and on the worst corner",
                  ["rate", "law", "realistic", "worst corner", "corners unstable"])
    for rate in rates:
        for law in ordered((r["law"] for r in rows), LAW_ORDER):
            base = by.get((law, "realistic", "complex", rate))
            corners = [by[k] for k in by if k[0] == law and k[1] in CORNERS
                       and k[2] == "complex" and k[3] == rate]
            if base is None and not corners:
                continue
            worst = "–"
            if corners:
                w = max(corners, key=lambda r: (not r["stable"], r["rmse_pct"] or 0.0))
                worst = f"{w['stage']}: {_track_cell(w)}"
            unstable = sum(not r["stable"] for r in corners)
            table.add([rate_label(rate), law, _track_cell(base) if base else "–", worst,
                       f"{unstable} of {len(corners)}"])
    return table.markdown()


# -- wins and losses -------------------------------------------------------------------------

def _severity(item) -> float:
    """How badly a case was lost: robust/baseline, an unstable robust case first."""
    _, _, a, b = item
    if a is None:
        return math.inf
    return a / b if b else math.inf


def _lost_list(lost, metric, limit=8) -> str:
    items = []
    lost = sorted(lost, key=_severity, reverse=True)
    for stage, reference, a, b in lost[:limit]:
        a_text = "unstable" if a is None else fmt(a)
        b_text = "unstable" if b is None else fmt(b)
        items.append(f"{reference} on {stage} ({a_text} vs {b_text})")
    more = f", and {len(lost) - limit} more (results.json)" if len(lost) > limit else ""
    return "; ".join(items) + more


def wins_and_losses(rows) -> str:
    """One paragraph per rate and baseline, computed from the rows."""
    out = []
    rates = sorted({r["rate_hz"] for r in rows}, reverse=True)
    laws = {r["law"] for r in rows}
    if ROBUST_LAW not in laws:
        return "The robust NTSMC was not run (filters).\n"
    for rate in rates:
        for baseline in [b for b in BASELINES if b in laws]:
            parts = []
            tracking = compare(rows, baseline, rate, "rmse_pct", TRACKING_FAMILIES)
            worst = compare(rows, baseline, rate, "max_pct", TRACKING_FAMILIES)
            settling = compare(rows, baseline, rate, "settling_s", ("step",))
            overshoot = compare(rows, baseline, rate, "overshoot_pct", ("step",))
            tv = compare(rows, baseline, rate, "tv_u_per_s", FAMILIES)
            n_track = tracking.wins + tracking.losses + tracking.ties
            if n_track == 0 and settling.wins + settling.losses + settling.ties == 0:
                continue

            def ratio(c):
                return "" if c.median_ratio is None else \
                    f" (median ratio robust/{baseline} {fmt(c.median_ratio)})"
            if n_track:
                by_family = []
                for family in TRACKING_FAMILIES:
                    c = compare(rows, baseline, rate, "rmse_pct", (family,))
                    n = c.wins + c.losses + c.ties
                    if n:
                        by_family.append(f"{family} {c.wins}/{n}")
                parts.append(f"tracking RMSE lower in {tracking.wins} of {n_track} cases "
                             f"({', '.join(by_family)}), higher in {tracking.losses}"
                             f"{ratio(tracking)}; max error lower in {worst.wins}, higher in "
                             f"{worst.losses}{ratio(worst)}")
            n_step = settling.wins + settling.losses + settling.ties
            if n_step:
                parts.append(f"steps settle faster in {settling.wins} of {n_step}, slower in "
                             f"{settling.losses}{ratio(settling)}, with less overshoot in "
                             f"{overshoot.wins}, more in {overshoot.losses}{ratio(overshoot)}")
            n_tv = tv.wins + tv.losses + tv.ties
            parts.append(f"total variation of u lower in {tv.wins} of {n_tv}, higher in "
                         f"{tv.losses}{ratio(tv)}")
            text = f"- **{rate_label(rate)}, against {baseline}**: " + "; ".join(parts) + "."
            if tracking.lost:
                text += (f" Tracking RMSE lost on (worst first): "
                         f"{_lost_list(tracking.lost, 'rmse_pct')}.")
            if settling.lost:
                text += f" Settling lost on: {_lost_list(settling.lost, 'settling_s')}."
            if overshoot.lost:
                text += f" Overshoot lost on: {_lost_list(overshoot.lost, 'overshoot_pct')}."
            out.append(text)
    out.append("\n(\"x vs y\": the robust NTSMC's value, then the baseline's; an unstable case "
               "loses to any stable one; a case where both are unstable is a tie.)")
    return "\n".join(out) + "\n"


# -- the realistic-stage targets ------------------------------------------------------

def _check(label, value, ok) -> tuple[str, str, str]:
    return (label, value, "pass" if ok else "**fail**")


def targets(rows) -> str:
    """The realistic-stage target figures for the robust law, measured, with pass/fail."""
    by = index(rows)
    checks = []

    def get(stage, reference, rate):
        return by.get((ROBUST_LAW, stage, reference, rate))

    fast, slow = 10_000.0, 1_000.0
    row = get("realistic", "complex", fast)
    if row:
        checks.append(_check("10 kHz realistic complex RMSE ≤ 0.2 %", _track_cell(row),
                             row["stable"] and row["rmse_pct"] <= 0.2))
        checks.append(_check("10 kHz realistic complex max error ≤ 1 %", _track_cell(row),
                             row["stable"] and row["max_pct"] <= 1.0))
    row = get("realistic", "triangle_10hz", fast)
    if row:
        checks.append(_check("10 kHz realistic 10 Hz triangle RMSE ≤ 1 %", _track_cell(row),
                             row["stable"] and row["rmse_pct"] <= 1.0))
    for name in ("step_1um", "step_10um", "step_100um"):
        row = get("realistic", name, fast)
        if row:
            ok = row["stable"] and row["settling_s"] is not None and row["settling_s"] <= 0.020 \
                and row["overshoot_pct"] <= 2.0
            checks.append(_check(f"10 kHz realistic {name}: settling ≤ 20 ms, overshoot ≤ 2 %",
                                 _step_cell(row), ok))
    corners = [by[k] for k in by if k[0] == ROBUST_LAW and k[1] in CORNERS
               and k[2] == "complex" and k[3] == fast]
    if corners:
        worst = max(corners, key=lambda r: (not r["stable"], r["rmse_pct"] or 0.0))
        ok = all(r["stable"] and r["rmse_pct"] <= 0.4 for r in corners)
        checks.append(_check(f"10 kHz every corner stable with complex RMSE ≤ 0.4 % "
                             f"({len(corners)} corners)",
                             f"worst {worst['stage']}: {_track_cell(worst)}", ok))
    for rate in (fast, slow):
        cases = [by[k] for k in by if k[0] == ROBUST_LAW and k[1] in CORNERS and k[3] == rate]
        if cases:
            bad = [f"{r['reference']} on {r['stage']}" for r in cases if not r["stable"]]
            checks.append(_check(f"{rate_label(rate)} stable on every corner, every reference "
                                 f"({len(cases)} cases)",
                                 f"{len(bad)} unstable" + (f": {', '.join(bad[:6])}" if bad else ""),
                                 not bad))
    for rate in (fast, slow):
        pairs = [(by[k], by.get(("pid_ff", k[1], "complex", rate))) for k in by
                 if k[0] == ROBUST_LAW and k[2] == "complex" and k[3] == rate
                 and (k[1] == "realistic" or k[1] in CORNERS)]
        pairs = [(a, b) for a, b in pairs if b is not None]
        if pairs:
            beaten = [a["stage"] for a, b in pairs
                      if a["stable"] and (not b["stable"] or a["rmse_pct"] < b["rmse_pct"])]
            not_beaten = [f"{a['stage']} ({_track_cell(a)} vs {_track_cell(b)})" for a, b in pairs
                          if a["stage"] not in beaten]
            checks.append(_check(f"{rate_label(rate)} complex RMSE below tuned pid_ff on realistic "
                                 f"and every corner", f"below on {len(beaten)} of {len(pairs)}"
                                 + (f"; not on {', '.join(not_beaten)}" if not_beaten else ""),
                                 len(beaten) == len(pairs)))
    if not checks:
        return "No case of the realistic-stage targets was run (filters).\n"
    table = Table("the realistic-stage targets for the robust NTSMC (position only)",
                  ["target", "measured (RMSE / max %, or settling (overshoot))", "result"])
    for check in checks:
        table.add(list(check))
    return table.markdown()


# -- the published claims -------------------------------------------------------------------

def finite_time_section(decay_runs) -> str:
    if not decay_runs:
        return "Not run (the claims runs need the nominal stage and 10 kHz).\n"
    columns = ["law", "N", *[f"error ≤ {level:g} A from (s)" for level in DECAY_LEVELS],
               "each decade of the error took (ms)"]
    table = Table("error decay after a 10 µm step (A) on nominal, 10 kHz: the instant (s) "
                  "after which the error's magnitude stays below each level", columns)
    lines = []
    for run in decay_runs:
        times = run["times"]
        decades = [None if a is None or b is None else 1000.0 * (b - a)
                   for a, b in zip(times, times[1:])]
        table.add([run["label"], fmt(run["exponent_n"]), *[fmt(t) for t in times],
                   ", ".join(fmt(d) for d in decades)])
        known = [d for d in decades if d is not None and d > 0]
        if len(known) >= 2:
            trend = known[-1] / known[0]
            shape = ("shrinks (faster than exponential: finite-time-like)" if trend < 0.8 else
                     "grows (slower than exponential)" if trend > 1.25 else
                     "stays about constant (exponential)")
            lines.append(f"- {run['label']}: the time per decade "
                         f"{shape}: last/first decade = {fmt(trend)}"
                         + ("" if times[-1] is not None else
                            f"; the error never stays below {DECAY_LEVELS[-1]:g} A within "
                            f"{fmt(run['duration_s'])} s") + ".")
        else:
            lines.append(f"- {run['label']}: fewer than two "
                         f"decades reached within {fmt(run['duration_s'])} s.")
    return table.markdown() + "\n" + "\n".join(lines) + "\n"


def chattering_section(rows) -> str:
    by = index(rows)
    table = Table("chattering on the complex signal: robust NTSMC vs first-order sign SMC",
                  ["rate", "stage", "robust TV(u) V/s", "sign_smc TV(u) V/s",
                   "robust u energy > 100 Hz", "sign_smc u energy > 100 Hz", "TV ratio sign/robust"])
    found = False
    stage_order = list(dict.fromkeys(r["stage"] for r in rows))
    for key, row in sorted(by.items(), key=lambda kv: (-kv[0][3], stage_order.index(kv[0][1]))):
        law, stage, reference, rate = key
        if law != ROBUST_LAW or reference != "complex":
            continue
        other = by.get(("sign_smc", stage, reference, rate))
        if other is None:
            continue
        found = True
        ratio = (other["tv_u_per_s"] / row["tv_u_per_s"]
                 if row["stable"] and other["stable"] and row["tv_u_per_s"] else None)
        table.add([rate_label(rate), stage, _cell(row, "tv_u_per_s"), _cell(other, "tv_u_per_s"),
                   _cell(row, "hf_fraction"), _cell(other, "hf_fraction"), fmt(ratio)])
    if not found:
        return "Not run (needs robust_ntsmc and sign_smc on the complex signal).\n"
    return table.markdown()


def nonsingular_section(rows, robust_trace, period: float | None) -> str:
    robust = [r for r in rows if r["law"] == ROBUST_LAW]
    if not robust:
        return "Not run.\n"
    lost = [r for r in robust if r["diverged"]]
    finite = [r for r in robust if not r["diverged"]]
    u_peak = max((max(abs(r["u_min_v"]), abs(r["u_max_v"])) for r in finite), default=None)
    text = (f"- Over the {len(robust)} robust NTSMC cases: {len(lost)} stopped with a non-finite "
            f"or runaway state; in the others u stayed finite, with |u| ≤ {fmt(u_peak)} V "
            f"(controller limits {CONTROLLER_LIMITS_V[0]:g} … {CONTROLLER_LIMITS_V[1]:g} V).\n")
    if robust_trace is not None and period:
        t, x, xd, u = (np.asarray(robust_trace[k]) for k in ("t", "x", "xd", "u"))
        e2 = np.diff(x - xd) / period  # the true e2 = x' − xd' over each period
        du = np.abs(np.diff(u))
        s = np.asarray(robust_trace["s"])
        text += (f"- The complex signal on realistic at {rate_label(1.0 / period)}: e2 = x' − xd' "
                 f"changed sign {zero_crossings(e2)} times (min |e2| over a period "
                 f"{fmt(float(np.min(np.abs(e2))))} µm/s) and e1 {zero_crossings(x - xd)} times; "
                 f"through all of them max |u| = {fmt(float(np.max(np.abs(u))))} V, max |Δu| per "
                 f"sample = {fmt(1000 * float(np.max(du)))} mV, max |s| = "
                 f"{fmt(float(np.max(np.abs(s[np.isfinite(s)]))))} µm/s², no NaN or infinity "
                 f"({int(np.count_nonzero(~np.isfinite(u)))} non-finite u). The law's terms "
                 f"c1 sig^α1(e1), c2 sig^α2(e2) with 0 < α < 1 are bounded at e2 = 0; the singular "
                 f"terminal surface's e2^(q/p − 1) never appears (no derivative of sig^α is "
                 f"taken).\n")
    return text


__all__ = ["LAW_ORDER", "chattering_section", "family_table", "finite_time_section", "fmt",
           "headline", "nonsingular_section", "rate_label", "summary_table", "summary_text",
           "targets", "wins_and_losses"]
