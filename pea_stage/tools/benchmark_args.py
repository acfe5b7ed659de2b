"""The arguments ``benchmark suite`` and ``benchmark monte-carlo`` share, and their checks."""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

from ..analysis import benchmark as bm
from ..core.errors import ParameterError
from .argtypes import control_rate, duration_s, non_negative_int, positive_int


def common_parser() -> argparse.ArgumentParser:
    """The options of both subcommands (a parent parser, no help of its own)."""
    p = argparse.ArgumentParser(add_help=False)
    p.add_argument("--out-dir", type=Path, default=Path("runs/benchmark"),
                   help="where the results, the report and the plots go (default runs/benchmark)")
    p.add_argument("--quick", action="store_true",
                   help="the short version: the complex signal for 3 s (suite: the quick grid, "
                        "under a minute)")
    p.add_argument("--workers", type=positive_int, default=1, help="worker processes")
    p.add_argument("--laws", nargs="+", choices=bm.ALL_LAWS, metavar="LAW",
                   help=f"laws ({', '.join(bm.ALL_LAWS)})")
    p.add_argument("--references", nargs="+", metavar="REF", help=bm.REFERENCE_FORMS)
    p.add_argument("--rates", nargs="+", type=control_rate, metavar="HZ",
                   help="10000 and/or 1000 (20000: robust_ntsmc alone)")
    p.add_argument("--seed", type=non_negative_int, default=1,
                   help="sensor-noise seed of every stage; with monte-carlo, of the plants too (1)")
    p.add_argument("--force", action="store_true", help="overwrite the existing results")
    p.add_argument("--no-plots", action="store_true", help="write no PNG plots")
    p.add_argument("--complex-duration", type=duration_s, metavar="S",
                   help="complex-signal duration (15.5 s, 3 s with --quick)")
    p.add_argument("--step-duration", type=duration_s, metavar="S", help="step duration (1 s)")
    return p


def refuse_options(p: argparse.ArgumentParser, args, flags: tuple[str, ...], why: str) -> None:
    """Exit 2 if one of ``flags`` (options of the other subcommand, hidden here) is given:
    ``<flag><why>``."""
    for flag in flags:
        if getattr(args, flag.lstrip("-").replace("-", "_")) is not None:
            p.error(f"{flag}{why}")


def hide_options(p: argparse.ArgumentParser, flags: tuple[str, ...], nargs=None) -> None:
    """Accept ``flags`` without showing them, for :func:`refuse_options`."""
    for flag in flags:
        p.add_argument(flag, nargs=nargs, help=argparse.SUPPRESS)


def settings(args, p: argparse.ArgumentParser) -> bm.Settings:
    """The run settings: the quick or full durations, with --complex/--step-duration."""
    base = bm.Settings.quick() if args.quick else bm.Settings()
    try:
        return dataclasses.replace(
            base, complex_duration_s=args.complex_duration or base.complex_duration_s,
            step_duration_s=args.step_duration or base.step_duration_s)
    except ParameterError as error:
        p.error(str(error))


def check_references(p: argparse.ArgumentParser, references, run_settings: bm.Settings) -> None:
    """Exit 2 unless every name is a reference the benchmark knows."""
    for name in references:
        try:
            bm.reference_spec(name, run_settings)
        except ParameterError:
            p.error(f"--references: {name!r}: expected {bm.REFERENCE_FORMS}")
