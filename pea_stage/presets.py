"""Named parameter presets: the ROS parameter YAML files in config/.

A preset is a ROS 2 parameter file (``node: ros__parameters: …``). The offline tools
read the ``controller`` section; the nodes get the whole file with
``--ros-args --params-file``.
"""

from __future__ import annotations

import sys
from pathlib import Path

import yaml

from .core.errors import ParameterError
from .core.gains import NtsmcGains


class PresetError(ValueError):
    """A preset cannot be found or read."""


def _search_dirs() -> list[Path]:
    dirs = [Path(sys.prefix) / "share" / "pea_stage" / "config"]
    try:
        from ament_index_python.packages import get_package_share_directory

        dirs.append(Path(get_package_share_directory("pea_stage")) / "config")
    except Exception:  # noqa: BLE001 - no ament index, or the package is not in it
        pass
    dirs.append(Path(__file__).resolve().parents[1] / "config")  # a source checkout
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
