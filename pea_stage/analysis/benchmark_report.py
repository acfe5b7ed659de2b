"""The benchmark's report: report.md, assembled from the tables and the published
claims of :mod:`pea_stage.analysis.benchmark_tables` and the plots of
:mod:`pea_stage.analysis.benchmark_plots` (both importable from here too, as the tool
uses them).

Everything written here is computed from the rows of
:mod:`pea_stage.analysis.benchmark` (and the traces and claim runs the tool hands
in). No claim is hand-written.
"""

from __future__ import annotations

from pathlib import Path

from .benchmark import (CHATTER_CUTOFF_HZ, COMPLEX_WINDOW_S, CONTROLLER_LIMITS_V,
                        CONTROLLER_SLEW_V_PER_S, FAMILIES, PERIODIC_MIN_SPAN_S,
                        PERIODIC_WINDOW_S, REFERENCE_LAW, STABLE_MAX_PCT, STEP_WINDOW_FRACTION)
from .benchmark_plots import open_loop, write_plots
from .benchmark_tables import (chattering_section, family_table, finite_time_section, fmt,
                               headline, nonsingular_section, rate_label, summary_table,
                               summary_text, targets, wins_and_losses)


# -- the report ----------------------------------------------------------------------------

def definitions(header: dict) -> str:
    settings = header.get("settings", {})
    return "\n".join([
        f"- **Cases.** Every law × stage preset × reference × rate, offline (pure core), the "
        f"controller seeing the measured position only (sensor noise, ADC, delay as in the "
        f"preset); the published `{REFERENCE_LAW}` (thesis gains, N = 7/6) runs with state "
        f"feedback (true x, x') on `nominal` only, as the reference row. Every stage includes "
        f"the published disturbance p(x, x'). The controllers are configured with the "
        f"realistic drive's limits ({CONTROLLER_LIMITS_V[0]:g} … {CONTROLLER_LIMITS_V[1]:g} V, "
        f"{CONTROLLER_SLEW_V_PER_S:g} V/s) on every stage; the published law has no clamp. "
        f"`robust_ntsmc` is configured for each stage as `identify` configures it: its "
        f"observer predicts across the stage's sensor delay (`robust.delay_samples`) and a "
        f"notch sits on its second mode (`robust.notch_hz`); the baselines have neither.",
        f"- **References.** `complex`: the published signal, {fmt(settings.get('complex_duration_s'))} s "
        f"from x(0) = 5 µm, x'(0) = −2 µm/s, errors from t = {COMPLEX_WINDOW_S:g} s. "
        f"`step_<A>um`: from rest at 0, {fmt(settings.get('step_duration_s'))} s; settling to ±2 % "
        f"of A (from t = 0; 'not settled' if outside the band at the end), overshoot in % of A; "
        f"RMSE and max error are the steady state over the last {1 - STEP_WINDOW_FRACTION:.0%} of "
        f"the record, in % of A. "
        f"`sine_<f>hz` = −19 cos(2πft) µm and `triangle_<f>hz` between −19 and 19 µm (38 µm p-p) "
        f"from x(0) = −19 µm at rest, errors from t = {PERIODIC_WINDOW_S:g} s, duration "
        f"{PERIODIC_WINDOW_S:g} s + max({PERIODIC_MIN_SPAN_S:g} s, 2 periods). On a stage whose "
        f"preset states its closed-loop travel (`travel_um`) a reference that leaves it is moved "
        f"inside it by the least offset, the same for every law (`reference_offset_um` in the "
        f"rows; a reference longer than the travel runs as it is).",
        f"- **Figures.** RMSE and max of the true error x − xd over the window in % of the p-p "
        f"(38 µm, or A for steps); control effort u RMS (V) over the window; chattering: total "
        f"variation of u per second (V/s) and the fraction of the energy of u − mean(u) above "
        f"{CHATTER_CUTOFF_HZ:g} Hz (Hann window) over the window; 'u at limit': the share of the "
        f"window's samples at a controller limit.",
        f"- **Stable**: the run was not stopped (true position finite and within max |xd| + 1 p-p "
        f"+ |x0|, or 10 × A for steps), u finite, and max error over the window < "
        f"{STABLE_MAX_PCT:g} % of the p-p. **unstable** / **lost** (stopped) in the tables.",
        "- **Laws.** " + "; ".join(f"`{k}`: {v}" for k, v in header.get("law_sources", {}).items()),
    ]) + "\n"


def moved_references(rows) -> str:
    """One line per stage whose references were moved into its travel, or ""."""
    moved: dict = {}
    for row in rows:
        offset = row.get("reference_offset_um", 0.0)
        if offset != 0.0:
            moved.setdefault(row["stage"], set()).add(
                (row["reference"], "longer than the travel" if offset is None
                 else f"{offset:+.2f} µm"))
    return "".join(f"- `{stage}`: " + ", ".join(f"{ref} {how}" for ref, how in sorted(found))
                   + "\n" for stage, found in sorted(moved.items()))


SCANS_TEXT = (
    "The triangles above are tracked by feedback alone. Repeated, they are learned: "
    "[../learning/scan.md](../learning/scan.md) has, for every real-loop preset, 38 µm p-p "
    "triangles at 10, 50, 100 and 200 Hz placed where the drive reaches them (10 … 48 µm) "
    "and a 50 Hz raster line, with robust_ntsmc after 10 learning passes beside "
    "robust_ntsmc, pid_ff and irc_pi without learning (`scripts/scan_study.py --out "
    "docs/learning`; the method: [../learning.md](../learning.md)).\n")


def markdown_report(rows, header: dict, *, decay_runs=(), robust_trace=None, loop=None,
                    plots=()) -> str:
    rates = sorted({r["rate_hz"] for r in rows}, reverse=True)
    parts = [
        "# Benchmark: robust NTSMC against the baselines\n",
        f"Generated by `{header.get('command', 'benchmark')}` ({header.get('cases', len(rows))} "
        f"cases, {header.get('workers', 1)} worker process(es), wall time "
        f"{fmt(header.get('wall_time_s'))} s, sensor noise seed {header.get('seed')}, "
        f"{header.get('started_utc', '')}). Versions: "
        + ", ".join(f"{k} {v}" for k, v in header.get("versions", {}).items())
        + ". Every number below is computed from `results.json` in this directory.\n",
        "## Definitions\n",
        definitions(header),
        moved_references(rows),
        "## Headline\n",
        headline(rows),
        "## Where the robust NTSMC wins and where it loses\n",
        "Counted over every case both laws ran (tracking: complex, sines, triangles; steps: "
        "settling and overshoot; TV(u): all).\n",
        wins_and_losses(rows),
        "## Targets on the realistic stage\n",
        targets(rows),
        "## Published claims\n",
        "### Finite time (N < 1 against the published N = 7/6)\n",
        "The robust law (its preset's N) against the same design with N = 1 (linear error "
        "feedback, all else equal), and the published law (thesis gains, N = 7/6, state "
        "feedback) against the same gains with N = 5/6 (`finite_time` preset). Exponential "
        "decay takes the same time per decade; finite-time convergence takes less and less.\n",
        finite_time_section(list(decay_runs)),
        "### Chattering-free\n",
        chattering_section(rows),
        "### Non-singular\n",
        nonsingular_section(rows, robust_trace, header.get("robust_trace_period_s")),
        "## Scans with learning\n",
        SCANS_TEXT,
    ]
    if plots or loop is not None:
        parts.append("## Plots\n")
        if loop is not None:
            parts.append(f"Open loop (`hysteresis.png`, left): realistic stage, triangle "
                         f"{loop['voltages'][0]:.3f} … {loop['voltages'][1]:.3f} V (the static "
                         f"inverse of ±19 µm) at {loop['frequency_hz']:g} Hz: y spans "
                         f"{loop['range_um'][0]:.2f} … {loop['range_um'][1]:.2f} µm, loop width "
                         f"{loop['width_um']:.2f} µm = {loop['width_pct']:.1f} % of that range"
                         + (f"; calibrated to the full range ({loop['full_range_um'][0]:.2f} … "
                            f"{loop['full_range_um'][1]:.2f} µm, {loop['full_voltages'][0]:.2f} … "
                            f"{loop['full_voltages'][1]:.2f} V) the loop is "
                            f"{loop['full_width_pct']:.1f} % wide" if "full_u" in loop else "")
                         + ". The closed-loop panels plot the true position against the "
                         "reference over the last period.\n")
        for path in plots:
            parts.append(f"![{Path(path).stem}]({Path(path).name})\n")
    parts.append("## Tables\n")
    parts.append("Tracking cells: RMSE % / max % of p-p; step cells: settling (overshoot %).\n")
    for rate in rates:
        parts.append(f"### {rate_label(rate)}\n")
        for family in FAMILIES:
            table = family_table(rows, family, rate)
            if table:
                parts.append(table)
    return "\n".join(parts)


__all__ = ["chattering_section", "family_table", "finite_time_section", "fmt", "headline",
           "markdown_report", "nonsingular_section", "open_loop", "summary_table",
           "summary_text", "targets", "wins_and_losses", "write_plots"]
