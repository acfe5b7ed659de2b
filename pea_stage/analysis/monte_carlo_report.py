"""The Monte Carlo report: the Markdown section, the summary text and the plots (a
histogram figure per law and one box plot across laws), all from the results document
of :meth:`~pea_stage.analysis.monte_carlo.MonteCarloResult.document`."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .benchmark_tables import LAW_ORDER, fmt, ordered
from .monte_carlo import PERCENTILES
from .plots import pyplot, save_figure
from .tables import Table

FIGURE_LABELS = {
    "rmse_pct": "RMSE (% p-p)",
    "max_pct": "max error (% p-p)",
    "settling_s": "settling (ms)",
    "overshoot_pct": "overshoot (%)",
    "tv_u_per_s": "TV(u) (V/s)",
}
FIGURE_SCALE = {"settling_s": 1e3}
QUANTILE_KEYS = tuple(f"p{q:g}" for q in PERCENTILES)


def _laws(distributions: dict) -> list[str]:
    return ordered(distributions, LAW_ORDER)


def _references(distributions: dict) -> list[str]:
    return list(dict.fromkeys(ref for by_ref in distributions.values() for ref in by_ref))


def _value(entry: dict, key: str, figure: str):
    value = entry[key]
    return None if value is None else value * FIGURE_SCALE.get(figure, 1.0)


def distribution_table(distributions: dict, reference: str, title: str) -> Table:
    """Law × figure: p50 / p95 / p99 / worst, and the unstable fraction."""
    figures = [f for f in FIGURE_LABELS
               if any(f in distributions[law].get(reference, {}) for law in distributions)]
    columns = ["law", "unstable"]
    for figure in figures:
        columns.append(f"{FIGURE_LABELS[figure]} p50 / p95 / p99 / worst")
    table = Table(title, columns)
    for law in _laws(distributions):
        entry = distributions[law].get(reference)
        if entry is None:
            continue
        cells = [law, f"{100 * entry['unstable_fraction']:.1f} %"]
        for figure in figures:
            d = entry[figure]
            cells.append(" / ".join(fmt(_value(d, key, figure))
                                    for key in ("p50", "p95", "p99", "worst")))
        table.add(cells)
    return table


def _reference_title(reference: str, header: dict) -> str:
    n = header.get("plants", "?")
    rate = header.get("rate_hz")
    rate_text = f", {rate / 1000:g} kHz" if rate else ""
    if reference == "complex":
        duration = header.get("settings", {}).get("complex_duration_s")
        text = f"complex signal ({duration:g} s)" if duration else "complex signal"
    else:
        text = reference.replace("_", " ")
    return f"{text}, {n} plants around {header.get('stage', '?')}{rate_text}"


def summary_text(document: dict) -> str:
    header, dists = document["header"], document["distributions"]
    return "\n".join(distribution_table(dists, ref, _reference_title(ref, header)).text()
                     for ref in _references(dists))


def markdown_section(document: dict, plots: list | tuple = ()) -> str:
    """The "Monte Carlo" section: what was drawn, how, the tables, the plots."""
    header, dists = document["header"], document["distributions"]
    lines = ["## Monte Carlo robustness", ""]
    lines.append(f"`{header.get('command', 'benchmark --monte-carlo')}`: {header['plants']} "
                 f"plants drawn around the `{header['stage']}` preset with seed "
                 f"{header['seed']} (numpy `default_rng(seed).spawn(N)`, one generator per "
                 f"plant), each law at its preset on every plant; {header.get('wall_time_s', '?')} s "
                 f"wall time on {header.get('executor', '?')}, chunks of "
                 f"{header.get('chunk', '?')} plants, batch backend {header.get('backend', '?')}.")
    lines += ["", "Uncertainty (uniform factors on the preset's value; the drive and the "
              "ADC/delay are not varied; every plant has its own sensor-noise seed):", ""]
    for entry in document["uncertainty"]:
        lines.append(f"- `{' = '.join(entry['fields'])}`: × {entry['low']:.3g} … "
                     f"{entry['high']:.3g}")
    lines += ["", "Percentiles over all plants (linear between order statistics); a plant "
              "whose run is not stable (lost, or max error ≥ 50 % of p-p) or whose step never "
              "settled ranks above every value, so a percentile or worst case that falls on "
              "one is shown as –. Errors are the true position's, in % of the reference's "
              "p-p, over the suite's evaluation windows.", ""]
    for reference in _references(dists):
        lines.append(distribution_table(dists, reference,
                                        _reference_title(reference, header)).markdown())
        for law in _laws(dists):
            entry = dists[law].get(reference)
            if entry and entry["unstable_plants"]:
                shown = ", ".join(str(p) for p in entry["unstable_plants"][:10])
                more = " …" if len(entry["unstable_plants"]) > 10 else ""
                lines.append(f"- {law}: unstable on plant(s) {shown}{more}")
        lines.append("")
    for path in plots:
        name = Path(path).name
        lines += [f"![{name}]({name})", ""]
    return "\n".join(lines)


def _series(rows, law, reference, figure):
    scale = FIGURE_SCALE.get(figure, 1.0)
    return np.array([r[figure] * scale for r in rows if r["law"] == law and
                     r["reference"] == reference and r["stable"] and r[figure] is not None])


def _panels(rows) -> list[tuple[str, str]]:
    """(reference, figure) panels: RMSE and max error of the tracking references,
    settling and overshoot of the steps."""
    panels = []
    for reference in dict.fromkeys(r["reference"] for r in rows):
        family = next(r["family"] for r in rows if r["reference"] == reference)
        figures = ("settling_s", "overshoot_pct") if family == "step" else ("rmse_pct", "max_pct")
        panels += [(reference, f) for f in figures]
    return panels


def write_plots(document: dict, out_dir: Path) -> list[Path]:
    """monte_carlo_<law>.png (histograms) and monte_carlo_box.png; returns the paths."""
    plt = pyplot()
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    rows, header = document["rows"], document["header"]
    laws = ordered({r["law"] for r in rows}, LAW_ORDER)
    panels = _panels(rows)
    paths = []
    for law in laws:
        figure, axes = plt.subplots(1, len(panels), figsize=(4 * len(panels), 3.6), dpi=100,
                                    squeeze=False)
        for axis, (reference, name) in zip(axes[0], panels):
            values = _series(rows, law, reference, name)
            total = sum(1 for r in rows if r["law"] == law and r["reference"] == reference)
            if values.size:
                axis.hist(values, bins=min(30, max(5, values.size // 5)), color="C0", alpha=0.8)
            axis.set_xlabel(FIGURE_LABELS[name])
            axis.set_title(f"{reference}: {values.size}/{total} plants", fontsize=9)
            axis.grid(True, alpha=0.3)
        axes[0][0].set_ylabel("plants")
        figure.suptitle(f"{law}: {header['plants']} plants around {header['stage']}", fontsize=10)
        paths.append(save_figure(figure, out_dir / f"monte_carlo_{law}.png"))
    figure, axes = plt.subplots(1, len(panels), figsize=(4 * len(panels), 4), dpi=100,
                                squeeze=False)
    for axis, (reference, name) in zip(axes[0], panels):
        data = [_series(rows, law, reference, name) for law in laws]
        shown = [i for i, d in enumerate(data) if d.size]
        if shown:
            axis.boxplot([data[i] for i in shown], whis=(1, 99), showfliers=True)
            axis.set_xticks(range(1, len(shown) + 1),
                            [f"{laws[i]}\n{data[i].size} plants" for i in shown], rotation=30,
                            fontsize=8)
            if all(np.min(data[i]) > 0 for i in shown):  # decades apart between laws
                axis.set_yscale("log")
        axis.set_ylabel(FIGURE_LABELS[name])
        axis.set_title(f"{reference}: stable (settled) plants, whiskers p1-p99", fontsize=9)
        axis.grid(True, alpha=0.3)
    figure.suptitle(f"{header['plants']} plants around {header['stage']}, seed {header['seed']}",
                    fontsize=10)
    paths.append(save_figure(figure, out_dir / "monte_carlo_box.png"))
    return paths


__all__ = ["distribution_table", "markdown_section", "summary_text", "write_plots"]
