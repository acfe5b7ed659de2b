"""The Monte Carlo page (``benchmark monte-carlo N ... --html OUT.html``): per reference,
the distribution of the steady-state RMSE per law over the plants (an ECDF per law,
the stable plants; matplotlib, embedded as base64 PNG like the run report's figures)
and a table of its p50 / p95 / worst per law, the values of the results document's
``distributions`` (pea_stage.analysis.monte_carlo.distribution: an unstable plant
ranks above every value, so a percentile or worst that falls on one is "-"). One
self-contained string; nothing outside the page is referenced.
"""

from __future__ import annotations

import html

import numpy as np

from .benchmark_tables import LAW_ORDER, ordered
from .html_figures import COLOURS, axes, finish
from .html_report import STYLE, _number_cell, _table

FIGURE = "rmse_pct"
COLUMNS = ("p50", "p95", "worst")


def _references(distributions: dict) -> list[str]:
    return list(dict.fromkeys(ref for by_ref in distributions.values() for ref, entry in
                              by_ref.items() if FIGURE in entry))


def ecdf_figure(rows: list[dict], laws: list[str], reference: str) -> tuple[str, str]:
    """(caption, png): the ECDF of the RMSE per law over the stable plants."""
    figure, ax = axes("steady-state RMSE (% of p-p)", "fraction of the plants ≤ x")
    positive = True
    for i, law in enumerate(laws):
        group = [r for r in rows if r["law"] == law and r["reference"] == reference]
        values = np.sort([r[FIGURE] for r in group if r["stable"] and r[FIGURE] is not None])
        if not values.size:
            continue
        positive &= bool(values[0] > 0)
        fraction = np.arange(1, values.size + 1) / len(group)  # unstable plants never reach 1
        ax.step(np.r_[values[0], values], np.r_[0.0, fraction], where="post",
                color=COLOURS[i % len(COLOURS)], label=f"{law} ({values.size}/{len(group)} stable)")
    if positive:
        ax.set_xscale("log")
    ax.set_ylim(0, 1.02)
    return (f"{reference}: the steady-state RMSE of every law over the plants (ECDF; an "
            "unstable plant is left out, its law's curve stops below 1)", finish(figure, ax))


def render_monte_carlo_html(document: dict) -> str:
    """The page of a Monte Carlo results document (MonteCarloResult.document() with its
    header, as benchmark monte-carlo writes monte_carlo.json)."""
    header, distributions, rows = document["header"], document["distributions"], document["rows"]
    laws = ordered(distributions, LAW_ORDER)
    title = (f"Monte Carlo: {header['plants']} plants around {header['stage']} at "
             f"{header['rate_hz'] / 1000:g} kHz, seed {header['seed']}")
    parts = [f"<!DOCTYPE html><html lang=\"en\"><head><meta charset=\"utf-8\">"
             f"<title>{html.escape(title)}</title><style>{STYLE}</style></head><body>",
             f"<h1>{html.escape(title)}</h1>",
             _table("what ran", ["", ""], [
                 ["laws", ", ".join(laws)], ["references", ", ".join(header["references"])],
                 ["stage", header["stage"]], ["rate", f"{header['rate_hz']:g} Hz"],
                 ["plants", str(header["plants"])], ["seed", str(header["seed"])],
                 ["command", header.get("command", "-")]], css="what")]
    for reference in _references(distributions):
        table_rows = []
        for law in laws:
            entry = distributions[law].get(reference)
            if entry is None or FIGURE not in entry:
                continue
            values = entry[FIGURE]
            table_rows.append([law, str(entry["n"]), f"{entry['unstable_fraction']:.3g}"] + [
                _number_cell(f"{law}.{reference}.{key}", values[key]) for key in COLUMNS]
                + [str(values["worst_plant"])])
        parts.append(_table(f"{reference}: steady-state RMSE (% of p-p) over the plants",
                            ["law", "plants", "unstable fraction", "p50", "p95", "worst",
                             "worst plant"], table_rows, ident=f"rmse-{reference}"))
        caption, image = ecdf_figure(rows, laws, reference)
        parts.append(f"<figure><img alt=\"{html.escape(caption)}\" src=\"data:image/png;base64,"
                     f"{image}\"><figcaption>{html.escape(caption)}</figcaption></figure>")
    versions = header.get("versions") or {}
    parts.append(_table("versions", ["what", "version"],
                        [[f"made with {k}", str(v)] for k, v in versions.items()]))
    parts.append("</body></html>")
    return "\n".join(parts)


__all__ = ["ecdf_figure", "render_monte_carlo_html"]
