"""Where a tool's results came from: the command, the versions, the start time (the
header of benchmark, Monte Carlo and tune results)."""

from __future__ import annotations

import datetime
import platform
import shlex

import numpy as np

from ..revision import source_commit


def command_line(tool: str, argv: list[str]) -> str:
    """``tool`` and its arguments as typed (shell-quoted)."""
    return tool + ("" if not argv else " " + shlex.join(argv))


def utc_stamp() -> str:
    """Now, ``YYYY-MM-DD HH:MM UTC``."""
    return datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")


def versions() -> dict:
    """Python, numpy, matplotlib, pea_stage (if installed) and the git commit (if any)."""
    import matplotlib

    out = {"python": platform.python_version(), "numpy": np.__version__,
           "matplotlib": matplotlib.__version__}
    try:
        from importlib.metadata import version

        out["pea_stage"] = version("pea_stage")
    except Exception:  # noqa: BLE001 - not installed (run from the source tree)
        pass
    commit = source_commit()
    if commit is not None:
        out["git"] = commit
    return out
