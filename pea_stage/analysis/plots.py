"""The published figures from recorded runs: PNG files drawn with matplotlib.

tracking (x and xd), error e1, control input u, sliding variable s, and the
e1–e2 phase plane; one run, or two overlaid. :func:`pyplot` and :func:`save_figure`
serve every figure of the analysis (the benchmark's and the Monte Carlo report's too).
"""

from __future__ import annotations

from pathlib import Path

from .run import RecordedRun


def pyplot():
    """matplotlib.pyplot on the Agg backend (files only, no display)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_figure(figure, path: Path) -> Path:
    """Lay ``figure`` out tightly, write it to ``path``, close it; returns ``path``."""
    figure.tight_layout()
    figure.savefig(path)
    pyplot().close(figure)
    return path


def write_plots(runs: list[RecordedRun], out_dir: Path, *, labels: list[str] | None = None) -> list[Path]:
    """Write tracking.png, error.png, control.png, sliding.png, phase.png; return paths."""
    plt = pyplot()
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    labels = labels or [run.source or f"run {i + 1}" for i, run in enumerate(runs)]
    figures = {
        "tracking": ("t (s)", "position (µm)", lambda r: (r.t, r.x)),
        "error": ("t (s)", "tracking error e1 = x − xd (µm)", lambda r: (r.t, r.error)),
        "control": ("t (s)", "control input u (V)", lambda r: (r.t, r.u)),
        "sliding": ("t (s)", "sliding variable s (µm/s²)",
                    lambda r: (r.t, r.s) if r.s is not None else None),
        "phase": ("e1 (µm)", "e2 = x' − xd' (µm/s)", lambda r: (r.error, r.error_rate)),
    }
    paths = []
    for name, (xlabel, ylabel, data) in figures.items():
        figure, axes = plt.subplots(figsize=(8, 4.5), dpi=100)
        for i, (run, label) in enumerate(zip(runs, labels)):
            series = data(run)
            if series is None:
                continue
            axes.plot(*series, lw=0.9, label=label, alpha=0.9 if i == 0 else 0.7)
            if name == "tracking":
                axes.plot(run.t, run.xd, "k--", lw=0.8, label=f"xd ({label})")
        axes.set_xlabel(xlabel)
        axes.set_ylabel(ylabel)
        axes.grid(True, alpha=0.3)
        if axes.get_legend_handles_labels()[0]:
            axes.legend(fontsize=8)
        paths.append(save_figure(figure, out_dir / f"{name}.png"))
    return paths
