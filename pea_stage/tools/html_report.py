"""``metrics BAG [BAG …] --html OUT.html``: the page of one run, or of several side by
side (pea_stage.analysis.html_report), with what each bag says beside its samples
(pea_stage.recording.details), what ran (pea_stage.tools.run_context), the published
values and the versions of the packages that made the page."""

from __future__ import annotations

import platform
from importlib import metadata
from pathlib import Path

from .. import __version__
from ..analysis.html_report import ReportRun, render_html
from ..analysis.run import RecordedRun
from ..published import published_complex_metrics, published_steps
from ..recording.details import run_details
from ..revision import source_commit
from .run_context import run_context

VERSIONED = ("numpy", "scipy", "matplotlib", "mcap", "rosbags")


def versions() -> dict[str, str]:
    out = {"pea_stage": __version__, "pea_stage commit": source_commit() or "unknown",
           "python": platform.python_version()}
    for name in VERSIONED:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out


def report_run(run: RecordedRun, report: dict) -> ReportRun:
    """The run with its bag's details and context."""
    details = run_details(run.source)
    context = run_context(details, fast_loop=details.arrival_topic.endswith("/samples"), experiment=run.experiment)
    return ReportRun(run, report, details, context)


def _threshold(items: list[ReportRun]) -> float:
    for item in items:
        for values in (item.details.parameters.values() if item.details is not None else ()):
            value = values.get("late_threshold_us")
            if isinstance(value, (int, float)):
                return float(value)
    return 10.0


def write_html_report(path: Path, runs, reports) -> Path:
    """Write the page of ``runs`` (each read from its bag, run.source) with their
    ``reports`` (one run and its report, or lists of them) to ``path``."""
    if isinstance(runs, RecordedRun):
        runs, reports = [runs], [reports]
    return write_page(path, [report_run(run, report) for run, report in zip(runs, reports)])


def write_page(path: Path, items: list[ReportRun]) -> Path:
    """Write the page of ``items`` (ReportRun: a bag's, report_run, or a simulated
    benchmark case's, pea_stage.tools.case_report) to ``path``."""
    labels = [item.label for item in items]
    for i, item in enumerate(items):  # two runs of one law and stage: say which is which
        if labels.count(item.label) > 1:
            item.label = f"{item.label} [{i + 1}]"
    page = render_html(items, published_steps=published_steps(),
                       published_complex=published_complex_metrics(), versions=versions(),
                       threshold_us=_threshold(items))
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(page, encoding="utf-8")
    return path
