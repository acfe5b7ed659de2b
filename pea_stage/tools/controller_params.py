"""Write the controller's ROS parameter files for the position-only laws.

    python -m pea_stage.tools.controller_params [--out-dir config/controller] [--check]

One file per law and rate, ``<law>_<10khz|1khz>.yaml``, loadable as it is with
``controller --ros-args --params-file FILE``: ``/**/controller: ros__parameters:``
(the controller in any namespace) with ``law``, ``rate_hz``, the drive limits the
laws were designed and tuned with (the realistic stage's amplifier: u_min, u_max,
slew_rate) and the law's gains. The
gains come from the tuned presets (scripts/tune_baselines.py): ``robust_ntsmc`` from
``config/robust/robust_ntsmc_<rate>hz.yaml`` over ROBUST_10KHZ / ROBUST_1KHZ
(pea_stage.core.robust_ntsmc: the fields not tuned), the baselines from
``config/baselines/<law>_<rate>hz.yaml``. ``--check``
writes nothing and exits 1 if a file in ``--out-dir`` differs from what would be
written (the test suite runs the same comparison).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import yaml

from ..core.laws import COMPILED_LAWS
from ..core.robust_ntsmc import ROBUST_1KHZ, ROBUST_10KHZ
from ..params import check_all
from ..presets import _search_dirs

LAWS = COMPILED_LAWS  # the laws with a params file per rate (config/controller)
RATES_HZ = (10_000.0, 1_000.0)
ROBUST_DESIGNS = {10_000.0: ROBUST_10KHZ, 1_000.0: ROBUST_1KHZ}
# the realistic stage's amplifier (config/stages/realistic.yaml, drive): what the
# baselines were tuned against and the robust law was designed for
DRIVE = {"u_min": -4.0, "u_max": 20.0, "slew_rate": 10_000.0}
SOURCE_CONFIG = Path(__file__).resolve().parents[2] / "config"


def file_name(law: str, rate_hz: float) -> str:
    return f"{law}_{int(rate_hz) // 1000}khz.yaml"


def baselines_dir() -> Path:
    """config/baselines of the source checkout (the files the generator is run on),
    else of an installed share directory."""
    dirs = [SOURCE_CONFIG, *_search_dirs()]
    for directory in dirs:
        if (directory / "baselines").is_dir():
            return directory / "baselines"
    raise FileNotFoundError("no config/baselines directory in "
                            + ", ".join(str(d) for d in dirs))


def law_gains(law: str, rate_hz: float, baselines: Path | None = None) -> tuple[dict, str]:
    """(gains by name, where they come from) of ``law`` at ``rate_hz``."""
    if law == "robust_ntsmc":  # the tuned design parameters over the preset's others
        design = ROBUST_DESIGNS[rate_hz]
        name = "ROBUST_10KHZ" if design is ROBUST_10KHZ else "ROBUST_1KHZ"
        path = (baselines or baselines_dir()).parent / "robust" / f"{law}_{int(rate_hz)}hz.yaml"
        tuned = yaml.safe_load(path.read_text())
        if tuned.get("law") != law or float(tuned.get("rate_hz", 0.0)) != rate_hz:
            raise ValueError(f"{path}: expected law {law} at {rate_hz:g} Hz, found law "
                             f"{tuned.get('law')!r} at {tuned.get('rate_hz')!r} Hz")
        return ({**design.as_dict(), **tuned["gains"]},
                f"config/robust/{path.name} (scripts/tune_baselines.py) over "
                f"pea_stage.core.robust_ntsmc.{name}")
    path = (baselines or baselines_dir()) / f"{law}_{int(rate_hz)}hz.yaml"
    document = yaml.safe_load(path.read_text())
    if document.get("law") != law or float(document.get("rate_hz", 0.0)) != rate_hz:
        raise ValueError(f"{path}: expected law {law} at {rate_hz:g} Hz, found law "
                         f"{document.get('law')!r} at {document.get('rate_hz')!r} Hz")
    tuning = document.get("tuning", {})
    note = f"config/baselines/{path.name} (scripts/tune_baselines.py"
    if tuning.get("stable_on_every_run") is False:
        note += ";\n#   no candidate was stable on every tuning run: the hand design is kept"
    return dict(document["gains"]), note + ")"


def parameters(law: str, rate_hz: float, baselines: Path | None = None, *,
               gains: dict | None = None) -> dict:
    """The controller's parameters for ``law`` at ``rate_hz`` (the tuned preset's gains,
    or ``gains``), checked against the parameter table (flat names)."""
    if gains is None:
        gains, _ = law_gains(law, rate_hz, baselines)
    prefix = "robust" if law == "robust_ntsmc" else law
    flat = {"law": law, "rate_hz": rate_hz, **DRIVE,
            **{f"{prefix}.{name}": value for name, value in gains.items()}}
    return check_all("controller", flat)


def render_parameters(law: str, rate_hz: float, gains: dict, *, source: str,
                      use: str, written_by: str) -> str:
    """The text of a controller parameter file for ``law`` with ``gains`` (a comment
    naming where the gains come from, how to use the file and what wrote it, then the
    YAML). Raises ParameterError if a gain is not a parameter of the controller."""
    flat = parameters(law, rate_hz, gains=gains)
    section: dict = {}
    for name, value in flat.items():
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


def render(law: str, rate_hz: float, baselines: Path | None = None) -> str:
    """The text of the committed parameter file of ``law`` at ``rate_hz``."""
    gains, source = law_gains(law, rate_hz, baselines)
    return render_parameters(law, rate_hz, gains, source=source,
                             use=f"config/controller/{file_name(law, rate_hz)}",
                             written_by="python -m pea_stage.tools.controller_params: do not edit")


def expected_files(baselines: Path | None = None) -> dict[str, str]:
    return {file_name(law, rate): render(law, rate, baselines)
            for law in LAWS for rate in RATES_HZ}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="controller_params",
                                     description=__doc__.split("\n\n")[0])
    parser.add_argument("--out-dir", type=Path, default=SOURCE_CONFIG / "controller")
    parser.add_argument("--baselines", type=Path, default=None,
                        help="directory of the tuned baseline presets (default: config/baselines)")
    parser.add_argument("--check", action="store_true",
                        help="write nothing; exit 1 if a file differs")
    args = parser.parse_args(argv)
    files = expected_files(args.baselines)
    stale = [name for name, text in files.items()
             if not (args.out_dir / name).is_file()
             or (args.out_dir / name).read_text() != text]
    if args.check:
        for name in stale:
            print(f"controller_params: {args.out_dir / name} differs from the generator",
                  file=sys.stderr)
        return 1 if stale else 0
    args.out_dir.mkdir(parents=True, exist_ok=True)
    for name in stale:
        (args.out_dir / name).write_text(files[name])
        print(f"wrote {args.out_dir / name}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
