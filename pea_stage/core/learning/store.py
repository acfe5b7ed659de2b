"""The learned file: one learned pass kept beside a run, reloaded by the next run of the
same trajectory on the same stage at the same rate, and refused otherwise.

A ``.npz`` (numpy's zip of arrays; no pickle) with ``learned`` (N,), the pass's
reference ``reference`` (3, N: µm, µm/s, µm/s²), ``rmse_per_pass`` (µm) and ``meta``,
a JSON text: the format, the rate, the trajectory's hash (its samples rounded to 1 pm,
1e-3 µm/s and 1 µm/s², as int64), the stage's hash (its StageConfig, every field), the
channel (the learned value is a reference correction in µm, or a voltage), the law,
the design (f_Q, γ, lead), the hysteresis feedforward's model (None: none), the passes,
the status, the date. :func:`load` refuses a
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
import os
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


def stage_fields(config) -> dict:
    """A StageConfig's fields, flattened ("sensor.noise_rms_nm": value), as JSON holds them."""
    flat: dict = {}

    def walk(prefix: str, value) -> None:
        if isinstance(value, dict):
            for key, item in value.items():
                walk(f"{prefix}.{key}" if prefix else key, item)
        else:
            flat[prefix] = value if isinstance(value, (int, float, str, bool, type(None))) \
                else repr(value)
    walk("", dataclasses.asdict(config))
    return flat


def stage_hash(config) -> str:
    """sha256 of a StageConfig's fields (every part, its model error, its sensor)."""
    text = json.dumps(dataclasses.asdict(config), sort_keys=True, default=repr)
    return hashlib.sha256(text.encode()).hexdigest()


def reference_pass(reference, pass_samples: int, period: float) -> np.ndarray:
    """(3, N): one pass of ``reference`` from t = 0."""
    return np.array([tuple(reference.sample(k * period)) for k in range(pass_samples)]).T


def save(path: Path, learned: np.ndarray, *, reference: np.ndarray, rate_hz: float,
         stage_config, channel: str, law: str, design: dict, rmse_per_pass,
         status: dict, filters: dict | None = None, hysteresis_ff=None) -> Path:
    """Write the learned file (module text); returns its path. ``filters``: arrays kept
    beside (the design's taps, so that the next run need not design again)."""
    learned = np.asarray(learned, dtype=float)
    reference = np.asarray(reference, dtype=float)
    if reference.shape != (3, learned.size):
        raise ParameterError("reference", reference.shape, f"(3, {learned.size})")
    meta = {"format": FORMAT, "rate_hz": float(rate_hz),
            "trajectory": trajectory_hash(reference), "samples": int(learned.size),
            "stage": stage_hash(stage_config), "stage_fields": stage_fields(stage_config),
            "channel": channel, "law": law, "hysteresis_ff": _part(hysteresis_ff),
            "design": design, "passes": len(list(rmse_per_pass)), "status": status,
            "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")}
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    partial = path.with_name(path.name + ".partial")
    with open(partial, "wb") as handle:  # np.savez on a name would add .npz
        np.savez(handle, learned=learned, reference=reference,
                 rmse_per_pass=np.asarray(list(rmse_per_pass), dtype=float),
                 meta=np.array(json.dumps(meta)),
                 **{f"filter_{k}": np.asarray(v, dtype=float) for k, v in (filters or {}).items()})
    os.replace(partial, path)  # whole or not at all: a kill mid-write keeps the old file
    return path


def read(path: Path) -> tuple[np.ndarray, np.ndarray, dict]:
    """(learned pass (N,), its reference (3, N), meta with ``filters``) of the file at
    ``path``, not checked against a run; LearnedFileRefused when it is not a learned
    file."""
    try:
        with np.load(Path(path), allow_pickle=False) as data:
            meta = json.loads(str(data["meta"]))
            learned, stored = np.array(data["learned"], dtype=float), np.array(data["reference"])
            meta["filters"] = {name[len("filter_"):]: np.array(data[name])
                               for name in data.files if name.startswith("filter_")}
            meta["rmse_per_pass"] = [float(v) for v in data["rmse_per_pass"]]
    except (OSError, KeyError, ValueError) as error:
        raise LearnedFileRefused("learned file", str(path),
                                 f"a {FORMAT} file ({error})") from None
    if meta.get("format") != FORMAT:
        raise LearnedFileRefused(f"learned file {path}: format", meta.get("format"),
                                 f"{FORMAT!r}")
    return learned, stored, meta


def _part(hysteresis) -> dict | None:
    """A hysteresis part's fields (the feedforward's model), None for none."""
    return None if hysteresis is None else {k: float(v) for k, v in
                                            dataclasses.asdict(hysteresis).items()}


def check(path: Path, meta: dict, *, rate_hz: float, stage_config, channel: str | None = None,
          stored: np.ndarray | None = None, reference: np.ndarray | None = None,
          hysteresis_ff=None) -> None:
    """LearnedFileRefused naming the first of the rate, the stage, the hysteresis
    feedforward (the run's part or None), the channel (if given) and the trajectory
    (``reference``, against the file's ``stored`` pass, if given) that is not the
    run's."""
    checks = [("rate_hz", meta.get("rate_hz"), float(rate_hz)),
              ("stage", meta.get("stage"), stage_hash(stage_config)),
              ("hysteresis_ff", meta.get("hysteresis_ff"), _part(hysteresis_ff))]
    if channel is not None:
        checks.append(("channel", meta.get("channel"), channel))
    if reference is not None:
        checks += [("samples", meta.get("samples"), int(np.asarray(reference).shape[1])),
                   ("trajectory", meta.get("trajectory"), trajectory_hash(reference))]
    for name, found, expected in checks:
        if found != expected:
            detail = ""
            if name == "trajectory":
                detail = _first_difference(stored, np.asarray(reference, dtype=float))
            if name == "stage":
                raise LearnedFileRefused(
                    f"learned file {path}: stage", "another stage's",
                    "a file for this run's stage" + _stage_difference(
                        meta.get("stage_fields"), stage_config))
            raise LearnedFileRefused(f"learned file {path}: {name}", found,
                                     f"this run's {expected!r}{detail}")


def load(path: Path, *, reference: np.ndarray, rate_hz: float, stage_config,
         channel: str, hysteresis_ff=None) -> tuple[np.ndarray, dict]:
    """(learned pass, meta) of the file at ``path`` if it is for this run (module
    text), else LearnedFileRefused."""
    learned, stored, meta = read(path)
    check(path, meta, rate_hz=rate_hz, stage_config=stage_config, channel=channel,
          stored=stored, reference=reference, hysteresis_ff=hysteresis_ff)
    return learned, meta


def design_filters(path: Path, meta: dict) -> tuple[np.ndarray, np.ndarray]:
    """(Q's taps, f's taps) the file keeps; LearnedFileRefused when it keeps none (a
    file written without its design)."""
    filters = meta.get("filters", {})
    if not {"q_taps", "f_taps"} <= set(filters):
        raise LearnedFileRefused(f"learned file {path}: filters", sorted(filters),
                                 "q_taps and f_taps (the design's, as learn writes them)")
    return filters["q_taps"], filters["f_taps"]


def _stage_difference(kept: dict | None, config) -> str:
    if not kept:
        return " (the file keeps no stage fields to compare)"
    here = stage_fields(config)
    differ = [key for key in sorted(set(kept) | set(here)) if kept.get(key) != here.get(key)]
    shown = ", ".join(f"{key} {kept.get(key)!r} in the file, {here.get(key)!r} here"
                      for key in differ[:3])
    return f" (it differs in {len(differ)} field{'s' if len(differ) > 1 else ''}: {shown}{', …' if len(differ) > 3 else ''})"


def _first_difference(stored: np.ndarray, reference: np.ndarray) -> str:
    if stored.shape != reference.shape:
        return f" (the file's pass has shape {stored.shape}, the run's {reference.shape})"
    quanta = np.array(QUANTA)[:, None]
    differs = np.round(stored / quanta) != np.round(reference / quanta)
    row, k = np.argwhere(differs)[0]
    names = ("xd", "xd'", "xd''")
    return (f" (first difference: {names[row]} of sample {k}, {float(stored[row, k])!r} in "
            f"the file, {float(reference[row, k])!r} in the run)")


__all__ = ["FORMAT", "LearnedFileRefused", "check", "design_filters", "load", "read", "reference_pass", "save",
           "stage_hash", "trajectory_hash"]
