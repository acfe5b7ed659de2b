"""The argument types and checks the command-line tools share.

Each type is an ``argparse`` ``type=`` callable: it returns the value or raises
``argparse.ArgumentTypeError`` with ``expected …, found '<text>'``, which argparse
prints as ``<prog>: error: argument --flag: expected …`` and exits with status 2.
The checks below them take the parser and end the same way (``parser.error``).
"""

from __future__ import annotations

import argparse
from collections.abc import Callable, Iterable
from pathlib import Path

from ..analysis.benchmark import ACCEPTED_RATES_HZ
from ..stages import StageError, load_stage


def _number(text: str, convert: Callable[[str], float], invalid: float) -> float:
    """``convert(text)``, or ``invalid`` (a value every check refuses) if it cannot."""
    try:
        return convert(text)
    except ValueError:
        return invalid


def positive_int(text: str) -> int:
    """An integer >= 1 (plants, trials, workers, chunk sizes, jobs)."""
    value = _number(text, int, 0)
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, found {text!r}")
    return value


def non_negative_int(text: str) -> int:
    """An integer >= 0 (a seed)."""
    value = _number(text, int, -1)
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected an integer >= 0, found {text!r}")
    return value


def control_rate(text: str) -> float:
    """A control rate the benchmark laws have presets for (10000 or 1000 Hz; 20000 Hz:
    the robust law only)."""
    value = _number(text, float, float("nan"))
    if value not in ACCEPTED_RATES_HZ:
        raise argparse.ArgumentTypeError(
            f"expected one of {', '.join(f'{r:g}' for r in ACCEPTED_RATES_HZ)} Hz, "
            f"found {text!r}")
    return value


def duration_s(text: str) -> float:
    """A duration in seconds, > 0."""
    value = _number(text, float, float("nan"))
    if not value > 0:
        raise argparse.ArgumentTypeError(f"expected a duration > 0 s, found {text!r}")
    return value


def positive_float(text: str) -> float:
    """A finite number > 0 (a rate in Hz, a gain)."""
    value = _number(text, float, float("nan"))
    if not 0 < value < float("inf"):
        raise argparse.ArgumentTypeError(f"expected a number > 0, found {text!r}")
    return value


def tcp_port(text: str) -> int:
    """A TCP port, 0..65535 (0: any free port)."""
    value = _number(text, int, -1)
    if not 0 <= value <= 65535:
        raise argparse.ArgumentTypeError(f"expected a TCP port in 0..65535, found {text!r}")
    return value


# -- checks after parsing ---------------------------------------------------------------

def refuse_overwrite(parser: argparse.ArgumentParser, paths: Iterable[Path], force: bool,
                     choose: str = "--out-dir") -> None:
    """Exit 2 if one of ``paths`` exists and ``force`` is not set."""
    existing = [path for path in paths if Path(path).exists()]
    if existing and not force:
        parser.error(f"{existing[0]} exists: pass --force to overwrite it (or choose another "
                     f"{choose})")


def stage_config(parser: argparse.ArgumentParser, name: str, flag: str = "--stage"):
    """The stage preset ``name`` (a name in config/stages/ or a YAML path), loaded; exit 2
    with ``<flag>: <why>`` if it cannot be."""
    try:
        return load_stage(name)
    except StageError as error:
        parser.error(f"{flag}: {error}")


def family_of(parser: argparse.ArgumentParser, args):
    """The plant family of ``--family`` (None without it), refused beside ``--stage`` (a
    family names its base preset) or when it does not load."""
    if args.family is None:
        return None
    if args.stage is not None:
        parser.error("--stage: a family names its base preset: expected one of --stage NAME "
                     "or --family NAME")
    from ..analysis import families
    from ..core.errors import ParameterError
    try:
        return families.load_family(args.family)
    except ParameterError as error:
        parser.error(f"--family: {error}")
