"""``metrics BAG --html OUT.html``: the run's page (pea_stage.analysis.html_report) with
what the bag says beside the samples (pea_stage.recording.details), the published
values and the versions of the packages that made the page."""

from __future__ import annotations

import platform
from importlib import metadata
from pathlib import Path

from .. import __version__
from ..analysis.html_report import render_html
from ..analysis.run import RecordedRun
from ..published import published_complex_metrics, published_steps
from ..recording.details import run_details

VERSIONED = ("numpy", "matplotlib", "mcap", "rosbags")


def versions() -> dict[str, str]:
    out = {"pea_stage": __version__, "python": platform.python_version()}
    for name in VERSIONED:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out


def write_html_report(path: Path, run: RecordedRun, report: dict) -> Path:
    """Write the page of ``run`` (read from the bag run.source) to ``path``."""
    page = render_html(run, report, details=run_details(run.source),
                       published_steps=published_steps(),
                       published_complex=published_complex_metrics(), versions=versions())
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(page, encoding="utf-8")
    return path
