"""What ran, read from a bag's recorded parameters and provenance: law, stage (or
backend and device), rate, experiment, how the loop kept time, when and from which
source, and the parameters that differ from the shipped ones (the node's defaults,
pea_stage.params, with the law's shipped params file config/controller/<law>_<rate>.yaml
over them). The stage preset gives the sensor's noise and the stage's modes for the
run report (pea_stage.analysis.html_report).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from datetime import datetime, timezone

from ..core.model import StageModel
from ..params import NODES, defaults
from ..presets import PresetError, find_law_file, node_parameters
from ..stages import StageError, load_stage

PUBLISHED_MODEL = "nominal"  # the stage preset that is the published model
PUBLISHED_EXPERIMENTS = ("complex", "step", "step_series")


@dataclass
class RunContext:
    """What the report says about one run beyond its samples."""

    law: str | None = None
    stage: str | None = None  # the simulated stage's preset (backend sim)
    backend: str | None = None
    device: str | None = None  # a hardware backend's channel(s)
    rate_hz: float | None = None
    experiment: str | None = None
    timing: str = "unknown"  # realtime or lockstep
    timing_from: str = ""
    started: str | None = None  # UTC
    version: str | None = None
    commit: str | None = None
    noise_rms_nm: float | None = None
    modes_hz: list[tuple[str, float]] = field(default_factory=list)
    differing: list[tuple[str, str, object, object]] = field(default_factory=list)
    problems: list[str] = field(default_factory=list)

    def as_dict(self) -> dict:
        """What ran, for the JSON of ``metrics``."""
        return {"law": self.law, "stage": self.stage, "backend": self.backend,
                "device": self.device, "rate_hz": self.rate_hz, "experiment": self.experiment,
                "timing": self.timing, "started": self.started, "version": self.version,
                "commit": self.commit, "noise_rms_nm": self.noise_rms_nm,
                "modes_hz": dict((name, hz) for name, hz in self.modes_hz),
                "published_experiment": self.published_experiment,
                "differing_parameters": {f"{node}: {name}": value
                                         for node, name, value, _ in self.differing}}

    @property
    def published_model(self) -> bool:
        return self.stage == PUBLISHED_MODEL and self.backend in (None, "sim")

    @property
    def published_experiment(self) -> bool:
        return self.published_model and self.experiment in PUBLISHED_EXPERIMENTS

    @property
    def label(self) -> str:
        where = self.stage if self.backend in (None, "sim") else \
            f"{self.backend} {self.device or ''}".strip()
        rate = f" at {self.rate_hz / 1000:g} kHz" if self.rate_hz else ""
        return f"{self.law or 'law ?'} on {where or 'stage ?'}{rate}"

    def header_rows(self, duration_s: float, samples: int) -> list[tuple[str, str]]:
        """(what, value) in the order the page shows them."""
        plant = f"stage {self.stage}" if self.backend in (None, "sim") else \
            f"backend {self.backend}, device {self.device or 'not recorded'}"
        if self.backend == "sim":
            plant += " (backend sim)"
        commit = self.commit or "not recorded"
        return [("law", self.law or "not recorded"), ("plant", plant if (self.stage or self.backend)
                                                       else "not recorded"),
                ("rate", f"{self.rate_hz:g} Hz" if self.rate_hz else "not recorded"),
                ("timing", f"{self.timing} ({self.timing_from})" if self.timing_from
                 else self.timing),
                ("experiment", self.experiment or "not recorded"),
                ("duration", f"{duration_s:.4g} s, {samples} samples"),
                ("started", self.started or "not recorded"),
                ("source", f"pea_stage {self.version or '?'}, commit {commit}")]


def _first(parameters: dict[str, dict], name: str, nodes: tuple[str, ...]):
    for node in nodes:
        for recorded, values in parameters.items():
            if recorded.rsplit("/", 1)[-1] == node and name in values:
                return values[name]
    return None


def shipped(node: str, values: dict) -> dict:
    """The node's shipped parameters: its defaults, the law's shipped file of the
    recorded law and rate over them (controller and stage nodes)."""
    out = defaults(node)
    law, rate = values.get("law"), values.get("rate_hz")
    if node in ("controller", "stage") and isinstance(law, str) and \
            isinstance(rate, (int, float)):
        try:
            out |= node_parameters(find_law_file(law, float(rate)), "controller")
        except PresetError:
            pass
    return out


def _same(a, b) -> bool:
    if isinstance(a, (int, float)) and isinstance(b, (int, float)) and \
            not isinstance(a, bool) and not isinstance(b, bool):
        return float(a) == float(b) or (math.isnan(float(a)) and math.isnan(float(b)))
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    return a == b


def differing(parameters: dict[str, dict]) -> list[tuple[str, str, object, object]]:
    """(node, name, recorded, shipped) of every recorded parameter of a known node that
    is not its shipped value."""
    out = []
    for recorded, values in sorted(parameters.items()):
        node = recorded.rsplit("/", 1)[-1]
        if node not in NODES:
            continue
        ship = shipped(node, values)
        for name, value in sorted(values.items()):
            if name in ship and not _same(value, ship[name]):
                out.append((recorded, name, value, ship[name]))
    return out


def _started(recorded: dict[str, str]) -> str | None:
    ns = recorded.get("pea_stage.started_unix_ns", "")
    if not ns.isdigit():
        return None
    return datetime.fromtimestamp(int(ns) / 1e9, tz=timezone.utc).strftime(
        "%Y-%m-%d %H:%M:%S UTC")


def _stage_facts(context: RunContext, parameters: dict) -> None:
    if context.stage is None or context.backend not in (None, "sim"):
        return
    try:
        config = load_stage(context.stage)
    except (StageError, OSError, ValueError) as error:
        context.problems.append(f"stage {context.stage}: {error}")
        return
    noise = config.sensor.noise_rms_nm if config.sensor is not None else 0.0
    context.noise_rms_nm = float(noise) if noise > 0 else None
    a0 = _first(parameters, "model.a0", ("stage", "plant", "controller"))
    a0 = float(a0) if isinstance(a0, (int, float)) else StageModel().a0
    scale = config.model_error.a0 if config.model_error is not None else 1.0
    context.modes_hz.append(("first mode", math.sqrt(a0 * scale) / (2.0 * math.pi)))
    if config.second_mode is not None:
        context.modes_hz.append((f"second mode ({config.second_mode.topology})",
                                 float(config.second_mode.frequency_hz)))


def run_context(details, *, fast_loop: bool, experiment: dict | None = None) -> RunContext:
    """The context of a run from its bag's details (pea_stage.recording.details);
    ``fast_loop``: the bag holds the stage node's samples."""
    parameters = details.parameters if details is not None else {}
    recorded = details.recorded if details is not None else {}
    nodes = ("stage",) if fast_loop else ("controller", "plant")
    context = RunContext(
        law=_first(parameters, "law", nodes),
        backend=_first(parameters, "backend", ("stage", "plant")),
        rate_hz=_first(parameters, "rate_hz", nodes),
        experiment=(experiment or {}).get("experiment") or
        _first(parameters, "experiment", ("trajectory", "stage")),
        started=_started(recorded), version=recorded.get("pea_stage.version"),
        commit=recorded.get("pea_stage.commit"), differing=differing(parameters))
    stage = _first(parameters, "stage", ("stage", "plant"))
    context.stage = stage if isinstance(stage, str) else None
    if context.backend not in (None, "sim"):
        channels = [v for k, v in sorted(_first_node(parameters, nodes[-1] if not fast_loop
                                                     else "stage").items())
                    if k.endswith(("ao_channel", "ai_channel", ".port", ".host"))]
        context.device = ", ".join(map(str, channels)) or None
    if fast_loop:
        context.timing, context.timing_from = "realtime", "the fast loop paces every sample"
    else:
        timing = _first(parameters, "timing", ("plant", "controller"))
        context.timing, context.timing_from = (timing, "recorded") if isinstance(timing, str) \
            else (defaults("plant")["timing"], "not recorded: the plant's default")
    _stage_facts(context, parameters)
    return context


def _first_node(parameters: dict[str, dict], node: str) -> dict:
    for recorded, values in parameters.items():
        if recorded.rsplit("/", 1)[-1] == node:
            return values
    return {}


__all__ = ["RunContext", "differing", "run_context", "shipped"]
