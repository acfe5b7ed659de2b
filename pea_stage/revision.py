"""Which source made a result: the package version and the git commit of the source
tree it runs from (recorded in every bag by the recorder, shown by the run report)."""

from __future__ import annotations

import subprocess
import time
from pathlib import Path

from . import __version__

ROOT = Path(__file__).resolve().parents[1]


def source_commit(root: Path = ROOT) -> str | None:
    """``abc1234`` (``abc1234 with local changes`` when tracked files differ from it) of
    the git tree ``root``; None when it is not one (an installed package) or git is
    missing."""
    def git(*args: str) -> str:
        return subprocess.run(["git", "-C", str(root), *args], capture_output=True, text=True,
                              timeout=10, check=True).stdout.strip()

    try:
        commit = git("rev-parse", "--short", "HEAD")
        dirty = git("status", "--porcelain", "--untracked-files=no")
    except (OSError, subprocess.SubprocessError):
        return None
    return commit + (" with local changes" if dirty else "") if commit else None


def recorded_provenance(description: str = "") -> dict[str, str]:
    """The recorder's custom data of a new bag: version, commit (when known),
    description and start (ns since the epoch)."""
    out = {"pea_stage.version": __version__, "pea_stage.description": description,
           "pea_stage.started_unix_ns": str(time.time_ns())}
    commit = source_commit()
    if commit is not None:
        out["pea_stage.commit"] = commit
    return out


__all__ = ["recorded_provenance", "source_commit"]
