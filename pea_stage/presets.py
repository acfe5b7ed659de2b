"""Named parameter presets: the ROS parameter YAML files in config/.

A preset is a ROS 2 parameter file (``node: ros__parameters: …``). The offline tools
read the ``controller`` section; the nodes get the whole file with
``--ros-args --params-file``.

The gains of each position-only law at each rate live in one such file,
``config/controller/<law>_<10khz|1khz>.yaml`` (:func:`law_gains`; the robust law also
at 20 kHz, the E-727's servo rate: :func:`law_rates`): the controller's
params file, the defaults of the law's parameters (the 10 kHz files, read by
:mod:`pea_stage.params` at import), and what the benchmark and the tuners start from.
The config dirs (:func:`_search_dirs`): the directories of ``$PEA_STAGE_CONFIG_PATH``
(``os.pathsep``-separated) first, then the source checkout's config/, then the installed
share directories.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import yaml

from .core.errors import ParameterError
from .core.gains import NtsmcGains
from .core.laws import LAWS, POSITION_ONLY_LAWS


class PresetError(ValueError):
    """A preset cannot be found or read."""


CONFIG_PATH_ENV = "PEA_STAGE_CONFIG_PATH"
LAW_PREFIXES = {name: LAWS[name].prefix.rstrip(".") for name in POSITION_ONLY_LAWS}
"""The laws with a params file per rate (the position-only laws of the registry,
pea_stage.core.laws), and the prefix of their gains' parameters."""
LAW_RATES_HZ = (10_000.0, 1_000.0)
"""The rates every law of LAW_PREFIXES has a params file for (the benchmark's)."""
EXTRA_LAW_RATES_HZ = {"robust_ntsmc": (20_000.0,)}
"""Rates only some laws have a file for: the robust law at 20 kHz (the E-727's servo
rate; config/controller/robust_ntsmc_20khz.yaml)."""


def law_rates(law: str) -> tuple[float, ...]:
    """The rates ``law`` has a params file for: LAW_RATES_HZ, then its extra rates."""
    return (*LAW_RATES_HZ, *EXTRA_LAW_RATES_HZ.get(law, ()))


def _search_dirs() -> list[Path]:
    dirs = [Path(d) for d in os.environ.get(CONFIG_PATH_ENV, "").split(os.pathsep) if d]
    here = Path(__file__).resolve()
    dirs.append(here.parents[1] / "config")  # a source checkout
    # the share of the prefix this package is installed in (pip or colcon:
    # PREFIX/lib/pythonX.Y/site-packages/pea_stage), before any other installation's
    if len(here.parents) > 4:
        dirs.append(here.parents[4] / "share" / "pea_stage" / "config")
    try:
        from ament_index_python.packages import get_package_share_directory

        dirs.append(Path(get_package_share_directory("pea_stage")) / "config")
    except Exception:  # noqa: BLE001 - no ament index, or the package is not in it
        pass
    dirs.append(Path(sys.prefix) / "share" / "pea_stage" / "config")
    return dirs


def find_preset(name_or_path: str) -> Path:
    """A preset file: an existing path, or a name looked up in the config dirs."""
    path = Path(name_or_path)
    if path.suffix in (".yaml", ".yml") and path.is_file():
        return path
    for directory in _search_dirs():
        candidate = directory / f"{name_or_path}.yaml"
        if candidate.is_file():
            return candidate
    names = sorted({p.stem for d in _search_dirs() if d.is_dir() for p in d.glob("*.yaml")})
    raise PresetError(f"no preset {name_or_path!r}: give a YAML path or one of {names}")


def flatten(tree: dict, prefix: str = "") -> dict[str, object]:
    """{'ntsmc': {'c1': 6}} -> {'ntsmc.c1': 6}, the ROS parameter naming."""
    flat: dict[str, object] = {}
    for key, value in tree.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            flat.update(flatten(value, name + "."))
        else:
            flat[name] = value
    return flat


def node_parameters(path: Path, node: str) -> dict[str, object]:
    """The flattened ``ros__parameters`` of ``node`` (merged over a ``/**`` section; a
    ``/**/node`` section, the node in any namespace, counts as the node's)."""
    try:
        document = yaml.safe_load(Path(path).read_text())
    except (OSError, yaml.YAMLError) as error:
        raise PresetError(f"cannot read preset {path}: {error}") from None
    if not isinstance(document, dict):
        raise PresetError(f"{path}: expected a mapping of node names, found {type(document).__name__}")
    parameters: dict[str, object] = {}
    for key in ("/**", "/**/" + node, node, "/" + node):
        section = document.get(key)
        if isinstance(section, dict):
            parameters.update(flatten(section.get("ros__parameters") or {}))
    return parameters


def preset_gains(name_or_path: str) -> NtsmcGains:
    """The NTSMC gains of a preset's controller section, validated."""
    path = find_preset(name_or_path)
    parameters = node_parameters(path, "controller")
    gains = {k.split(".", 1)[1]: v for k, v in parameters.items() if k.startswith("ntsmc.")}
    try:
        return NtsmcGains.from_mapping(gains)
    except ParameterError as error:
        raise PresetError(f"{path}: ntsmc.{error}") from None


def law_file_name(law: str, rate_hz: float) -> str:
    """``<law>_<10khz|1khz|20khz>.yaml``, the name of the params file of ``law`` at
    ``rate_hz``."""
    return f"{law}_{int(rate_hz) // 1000}khz.yaml"


def find_law_file(law: str, rate_hz: float, dirs: list[Path] | None = None) -> Path:
    """config/controller/<law>_<rate>.yaml in the first config dir that has it."""
    if law not in LAW_PREFIXES or float(rate_hz) not in law_rates(law):
        extra = "".join(f", {name} also at {', '.join(f'{r:g}' for r in rates)} Hz"
                        for name, rates in EXTRA_LAW_RATES_HZ.items())
        raise PresetError(f"no params file for law {law!r} at {rate_hz:g} Hz: there are "
                          f"{', '.join(LAW_PREFIXES)} at 10000 and 1000 Hz{extra}")
    dirs = _search_dirs() if dirs is None else dirs
    name = law_file_name(law, rate_hz)
    for directory in dirs:
        if (directory / "controller" / name).is_file():
            return directory / "controller" / name
    raise PresetError(f"controller params file {name} not found in "
                      + ", ".join(str(d / "controller") for d in dirs))


def law_gains(law: str, rate_hz: float, dirs: list[Path] | None = None) -> tuple[dict, Path]:
    """(the gains of ``law`` at ``rate_hz`` by name, the file they come from): the
    ``<prefix>.*`` parameters of the controller section of its params file, which must
    name this law and rate. A PresetError names the file and what is wrong."""
    path = find_law_file(law, rate_hz, dirs)
    return read_law_gains(path, law, rate_hz), path


def read_law_gains(path: Path, law: str, rate_hz: float) -> dict:
    """The ``<prefix>.*`` parameters of the controller section of ``path``, checked to
    be for ``law`` at ``rate_hz``."""
    parameters = node_parameters(path, "controller")
    found_law, found_rate = parameters.get("law"), parameters.get("rate_hz")
    if found_law != law or not isinstance(found_rate, (int, float)) \
            or float(found_rate) != float(rate_hz):
        raise PresetError(f"{path}: expected law {law} at {rate_hz:g} Hz, found law "
                          f"{found_law!r} at {found_rate!r} Hz")
    prefix = LAW_PREFIXES[law] + "."
    gains = {k[len(prefix):]: v for k, v in parameters.items() if k.startswith(prefix)}
    if not gains:
        raise PresetError(f"{path}: no {prefix}* gains in its controller section")
    return gains
