"""``benchmark case --law L --stage S --reference R --rate HZ --html OUT.html``: one
case of the benchmark simulated offline (pea_stage.analysis.benchmark.run_case, the
suite's own run) and its page, the run report of ``metrics BAG --html`` (the same
builder, pea_stage.analysis.html_report): the case's trace becomes the RecordedRun a
bag gives (the true position as ``x_true``, the measured one as ``x``), its metrics
pea_stage.analysis.report's with the steady-state window of the benchmark's figure for
that reference (so the headline is the case's ``rmse_pct``), and what ran says the law,
stage, rate and reference. No bag, so no loop timing and no recorded parameters.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from .. import __version__
from ..analysis import benchmark as bm
from ..analysis.html_report import ReportRun
from ..analysis.report import report
from ..analysis.run import RecordedRun
from .argtypes import control_rate, duration_s, non_negative_int, stage_config
from .law_presets import BenchmarkError, law_spec
from ..revision import source_commit
from .run_context import RunContext, _stage_facts

SOURCE = "simulated offline (benchmark run_case, no bag)"


def case_run(case: bm.Case, trace: dict, row: dict) -> RecordedRun:
    """The RecordedRun of a benchmark case's trace (run_case with keep_trace)."""
    t = np.asarray(trace["t"], dtype=float)
    experiment = {"experiment": row["family"] if row["family"] in ("complex", "sine", "triangle")
                  else case.reference, "reference": case.reference, "source": "benchmark case"}
    return RecordedRun(t=t, x=trace["y"], v=np.gradient(trace["x"], t), xd=trace["xd"],
                       xd_dot=np.gradient(trace["xd"], t), u=trace["u"], s=trace.get("s"),
                       experiment=experiment, source=SOURCE, x_true=trace["x"])


def case_report_run(case: bm.Case, stage_config_, spec: bm.LawSpec,
                    settings: bm.Settings = bm.Settings(), *, seed: int | None = None
                    ) -> tuple[ReportRun, dict]:
    """(the page's ReportRun, the benchmark's row) of one case, simulated now."""
    result = bm.run_case(case, stage_config_, spec, settings, seed=seed, keep_trace=True)
    row = result.row
    run = case_run(case, result.trace, row)
    context = RunContext(law=case.law, stage=case.stage, backend="sim", rate_hz=case.rate_hz,
                         experiment=case.reference, timing="offline",
                         timing_from="simulated by the benchmark, no clock")
    context.version, context.commit = __version__, source_commit()
    _stage_facts(context, {})
    out = report(run, steady_from_s=row["window_start_s"], noise_rms_nm=context.noise_rms_nm)
    if "windows" in out:
        out["windows"]["steady_from"] = (f"the benchmark's window for {case.reference} "
                                         "(its rmse_pct)")
    out["run"] = context.as_dict()
    out["benchmark_row"] = row
    return ReportRun(run, out, None, context), row


def _spec(p, law: str, rate: float) -> bm.LawSpec:
    try:
        return law_spec(law, rate)
    except BenchmarkError as error:
        p.error(str(error))


def add_arguments(sub: argparse.ArgumentParser) -> None:
    sub.add_argument("--law", required=True, choices=bm.ALL_LAWS)
    sub.add_argument("--stage", default="realistic", metavar="STAGE")
    sub.add_argument("--reference", default="complex", metavar="REF", help=bm.REFERENCE_FORMS)
    sub.add_argument("--rate", type=control_rate, default=10_000.0, metavar="HZ")
    sub.add_argument("--seed", type=non_negative_int, default=None,
                     help="the sensor-noise seed (default: the preset's)")
    sub.add_argument("--complex-duration", type=duration_s, metavar="S")
    sub.add_argument("--step-duration", type=duration_s, metavar="S")
    sub.add_argument("--html", type=Path, required=True, metavar="OUT.html")


def run(args, p: argparse.ArgumentParser, argv: list[str]) -> int:
    """``benchmark case`` (see the module text)."""
    from dataclasses import replace

    from ..core.errors import ParameterError
    from .html_report import write_page

    base = bm.Settings()
    try:
        run_settings = replace(base, complex_duration_s=args.complex_duration or
                               base.complex_duration_s,
                               step_duration_s=args.step_duration or base.step_duration_s)
        bm.reference_spec(args.reference, run_settings)
        bm.grid((args.law,), (args.stage,), (args.reference,), (args.rate,))
    except ParameterError as error:
        p.error(str(error))
    config = stage_config(p, args.stage)
    case = bm.Case(args.law, args.stage, args.reference, float(args.rate))
    item, row = case_report_run(case, config, _spec(p, args.law, args.rate), run_settings,
                                seed=args.seed)
    path = write_page(args.html, [item])
    rmse = "-" if row["rmse_pct"] is None else f"{row['rmse_pct']:.4g} %"
    print(f"benchmark: case {args.law} on {args.stage}, {args.reference} at {args.rate:g} Hz: "
          f"steady-state RMSE {rmse} of p-p; wrote {path}")
    return 0


__all__ = ["case_report_run", "case_run"]
