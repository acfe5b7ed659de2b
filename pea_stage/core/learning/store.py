"""The learned file: one learned pass kept beside a run, reloaded by the next run of the
same trajectory on the same stage at the same rate, and refused otherwise.

A ``.npz`` (numpy's zip of arrays; no pickle) with ``learned`` (N,), the pass's
reference ``reference`` (3, N: µm, µm/s, µm/s²), ``rmse_per_pass`` (µm) and ``meta``,
a JSON text: the format, the rate, the trajectory's hash (its samples rounded to 1 pm,
1e-3 µm/s and 1 µm/s², as int64), the stage's hash (its StageConfig, every field), the
channel (the learned value is a reference correction in µm, or a voltage), the law,
the design (f_Q, γ, lead), the passes, the status, the date. :func:`load` refuses a
file (:class:`LearnedFileRefused`, a ParameterError that names what differs) whose
format, trajectory, rate, stage or channel is not the run's; another law is accepted
(the learned pass is mostly the stage's inverse, not the law's). ``filter_*`` arrays
beside them keep the design's taps (meta["filters"] on load).
"""

from __future__ import annotations

import dataclasses
import datetime
import hashlib
import json
from pathlib import Path

import numpy as np

from ..errors import ParameterError

FORMAT = "pea_stage.learned/1"
QUANTA = (1e-6, 1e-3, 1.0)  # µm, µm/s, µm/s²: the resolution of the trajectory's hash


class LearnedFileRefused(ParameterError):
    """A learned file that is not for this run: the name of what differs, the file's
    value and the run's."""


def trajectory_hash(reference_pass: np.ndarray) -> str:
    """sha256 of one pass's (3, N) reference, rounded to QUANTA."""
    samples = np.asarray(reference_pass, dtype=float)
    if samples.ndim != 2 or samples.shape[0] != 3:
        raise ParameterError("reference pass", samples.shape, "(3, N): xd, xd', xd''")
    quantised = np.round(samples / np.array(QUANTA)[:, None]).astype(np.int64)
    return hashlib.sha256(quantised.tobytes()).hexdigest()


def stage_hash(config) -> str:
    """sha256 of a StageConfig's fields (every part, its model error, its sensor)."""
    text = json.dumps(dataclasses.asdict(config), sort_keys=True, default=repr)
    return hashlib.sha256(text.encode()).hexdigest()


def reference_pass(reference, pass_samples: int, period: float) -> np.ndarray:
    """(3, N): one pass of ``reference`` from t = 0."""
    return np.array([tuple(reference.sample(k * period)) for k in range(pass_samples)]).T


def save(path: Path, learned: np.ndarray, *, reference: np.ndarray, rate_hz: float,
         stage_config, channel: str, law: str, design: dict, rmse_per_pass,
         status: dict, filters: dict | None = None) -> Path:
    """Write the learned file (module text); returns its path. ``filters``: arrays kept
    beside (the design's taps, so that the next run need not design again)."""
    learned = np.asarray(learned, dtype=float)
    reference = np.asarray(reference, dtype=float)
    if reference.shape != (3, learned.size):
        raise ParameterError("reference", reference.shape, f"(3, {learned.size})")
    meta = {"format": FORMAT, "rate_hz": float(rate_hz),
            "trajectory": trajectory_hash(reference), "samples": int(learned.size),
            "stage": stage_hash(stage_config), "channel": channel, "law": law,
            "design": design, "passes": len(list(rmse_per_pass)), "status": status,
            "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")}
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "wb") as handle:  # np.savez on a name would add .npz
        np.savez(handle, learned=learned, reference=reference,
                 rmse_per_pass=np.asarray(list(rmse_per_pass), dtype=float),
                 meta=np.array(json.dumps(meta)),
                 **{f"filter_{k}": np.asarray(v, dtype=float) for k, v in (filters or {}).items()})
    return path


def load(path: Path, *, reference: np.ndarray, rate_hz: float, stage_config,
         channel: str) -> tuple[np.ndarray, dict]:
    """(learned pass, meta) of the file at ``path`` if it is for this run (module
    text), else LearnedFileRefused."""
    try:
        with np.load(Path(path), allow_pickle=False) as data:
            meta = json.loads(str(data["meta"]))
            learned, stored = data["learned"], data["reference"]
            meta["filters"] = {name[len("filter_"):]: np.array(data[name])
                               for name in data.files if name.startswith("filter_")}
    except (OSError, KeyError, ValueError) as error:
        raise LearnedFileRefused("learned file", str(path),
                                 f"a {FORMAT} file ({error})") from None
    checks = (("format", meta.get("format"), FORMAT),
              ("rate_hz", meta.get("rate_hz"), float(rate_hz)),
              ("samples", meta.get("samples"), int(np.asarray(reference).shape[1])),
              ("trajectory", meta.get("trajectory"), trajectory_hash(reference)),
              ("stage", meta.get("stage"), stage_hash(stage_config)),
              ("channel", meta.get("channel"), channel))
    for name, found, expected in checks:
        if found != expected:
            detail = ""
            if name == "trajectory":
                detail = _first_difference(stored, np.asarray(reference, dtype=float))
            raise LearnedFileRefused(f"learned file {path}: {name}", found,
                                     f"this run's {expected!r}{detail}")
    return np.array(learned, dtype=float), meta


def _first_difference(stored: np.ndarray, reference: np.ndarray) -> str:
    if stored.shape != reference.shape:
        return f" (the file's pass has shape {stored.shape}, the run's {reference.shape})"
    quanta = np.array(QUANTA)[:, None]
    differs = np.round(stored / quanta) != np.round(reference / quanta)
    row, k = np.argwhere(differs)[0]
    names = ("xd", "xd'", "xd''")
    return (f" (first difference: {names[row]} of sample {k}, {float(stored[row, k])!r} in "
            f"the file, {float(reference[row, k])!r} in the run)")


__all__ = ["FORMAT", "LearnedFileRefused", "load", "reference_pass", "save", "stage_hash",
           "trajectory_hash"]
