"""Write and check the controller's params files of the position-only laws.

    python -m pea_stage.tools.controller_params [--dir config/controller]

``config/controller/<law>_<10khz|1khz>.yaml`` (robust_ntsmc also ``_20khz``) is the one
file of a law's gains at a rate (:func:`pea_stage.presets.law_gains`): loadable as it is
with ``controller --ros-args --params-file FILE`` (``/**/controller: ros__parameters:``,
the controller in any namespace) with ``law``, ``rate_hz``, the drive limits the laws
were designed and tuned with (the realistic stage's amplifier: u_min, u_max, slew_rate)
and the law's gains. scripts/tune_baselines.py writes it (:func:`write_law_file`) with
its tuning record beside it, ``<law>_<rate>.tuning.yaml``; ``tune`` writes the same
format (:func:`render_parameters`). Run as a script it checks every committed file (each
declared and valid, for the law and rate its name says, beside its tuning record) and
exits 1 naming the files that are not.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import yaml

from ..params import check_all
from ..presets import (LAW_PREFIXES, LAW_RATES_HZ, PresetError, law_file_name, law_gains,
                       law_rates, node_parameters, read_law_gains)

LAWS = tuple(LAW_PREFIXES)  # the laws with a params file per rate (config/controller)
RATES_HZ = LAW_RATES_HZ
# the realistic stage's amplifier (config/stages/realistic.yaml, drive): what the
# baselines were tuned against and the robust law was designed for
DRIVE = {"u_min": -4.0, "u_max": 20.0, "slew_rate": 10_000.0}
SOURCE_CONFIG = Path(__file__).resolve().parents[2] / "config"


def tuning_name(law: str, rate_hz: float) -> str:
    """The tuning record beside the params file: ``<law>_<rate>.tuning.yaml``."""
    return law_file_name(law, rate_hz).replace(".yaml", ".tuning.yaml")


def parameters(law: str, rate_hz: float, gains: dict | None = None) -> dict:
    """The controller's parameters for ``law`` at ``rate_hz`` with ``gains`` (default: the
    gains of its params file), checked against the parameter table (flat names)."""
    if gains is None:
        gains, _ = law_gains(law, rate_hz)
    flat = {"law": law, "rate_hz": float(rate_hz), **DRIVE,
            **{f"{LAW_PREFIXES[law]}.{name}": value for name, value in gains.items()}}
    return check_all("controller", flat)


def render_parameters(law: str, rate_hz: float, gains: dict, *, source: str,
                      use: str, written_by: str) -> str:
    """The text of a controller parameter file for ``law`` with ``gains`` (a comment
    naming where the gains come from, how to use the file and what wrote it, then the
    YAML). Raises ParameterError if a gain is not a parameter of the controller."""
    section: dict = {}
    for name, value in parameters(law, rate_hz, gains).items():
        head, _, tail = name.partition(".")
        if tail:
            section.setdefault(head, {})[tail] = value
        else:
            section[name] = value
    # "/**/controller": the controller node in any namespace (a plain "controller:" key
    # matches only the root namespace)
    body = yaml.safe_dump({"/**/controller": {"ros__parameters": section}}, sort_keys=False)
    header = (f"# Controller parameters: law {law} at {rate_hz:g} Hz, from the measured "
              "position alone.\n"
              f"# Gains: {source}.\n"
              "# Drive limits: the realistic stage's amplifier (u_min, u_max, slew_rate).\n"
              f"# Use: controller --ros-args --params-file {use}\n"
              f"# Written by {written_by}.\n")
    return header + body


def write_law_file(directory: Path, law: str, rate_hz: float, gains: dict, *,
                   tuning: dict, note: str) -> Path:
    """Write ``<law>_<rate>.yaml`` (the params file, gains rounded to 6 digits) and its
    tuning record ``tuning`` (``note``: the record's header comment) in ``directory``."""
    directory.mkdir(parents=True, exist_ok=True)
    path = directory / law_file_name(law, rate_hz)
    record = tuning_name(law, rate_hz)
    rounded = {k: float(f"{v:.6g}") if isinstance(v, float) else v for k, v in gains.items()}
    source = f"tuned by scripts/tune_baselines.py (the record: {record}, beside this file)"
    if tuning.get("stable_on_every_run") is False:
        source += ";\n#   no candidate was stable on every tuning run: the hand design is kept"
    path.write_text(render_parameters(
        law, rate_hz, rounded, source=source, use=f"config/controller/{path.name}",
        written_by="scripts/tune_baselines.py" + (
            "; the defaults of these parameters\n#   (pea_stage.params) are read from it"
            if rate_hz == RATES_HZ[0] else "")))
    document = {"law": law, "rate_hz": float(rate_hz), "tuning": tuning}
    (directory / record).write_text(note + yaml.safe_dump(document, sort_keys=False))
    return path


def problems(directory: Path) -> list[str]:
    """What is wrong with the params files in ``directory`` (empty: nothing)."""
    out = []
    for law in LAWS:
        for rate in law_rates(law):
            path = directory / law_file_name(law, rate)
            try:
                read_law_gains(path, law, rate)
                check_all("controller", node_parameters(path, "controller"))
            except (PresetError, ValueError) as error:
                out.append(f"{path}: {error}")
                continue
            if not (directory / tuning_name(law, rate)).is_file():
                out.append(f"{path}: no tuning record {tuning_name(law, rate)} beside it")
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="controller_params",
                                     description=__doc__.split("\n\n")[0])
    parser.add_argument("--dir", type=Path, default=SOURCE_CONFIG / "controller")
    args = parser.parse_args(argv)
    found = problems(args.dir)
    for line in found:
        print(f"controller_params: {line}", file=sys.stderr)
    return 1 if found else 0


if __name__ == "__main__":
    sys.exit(main())
