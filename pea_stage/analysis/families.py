"""Plant families: a stage preset plus distributions for its parts (config/families/).

A family file is a YAML mapping::

    description: free text
    base: realistic_mode2_series   # a stage preset (name or path): the plant before the draws
    rate_hz: 10000                 # the control rate the family is seen at
    reach_um: [-15.7, 100.0]       # the closed-loop reach at the model's static gain b0/a0;
                                   #   a plant's is this times its static gain factor b0f/a0f
    second_mode_below_first_db: [8, 25]   # optional: plants whose second resonance peak is
                                   #   not this far under the first are drawn again
    keep_hysteresis_chord: true    # optional: hysteresis.d keeps the loop's chord gain
    draws:                         # in order; each one number per plant
      - name: a0                   # a label (unique), the factor's key in the results
        fields: [model_error.a0]   # "part.field" of the stage config (one or more)
        uniform: [0.8, 1.2]        # or log_uniform: [low, high] (0 < low)
        mode: set                  # set (the field takes the value, the default) or
                                   #   scale (the field is multiplied by it)

**The draws** (:func:`draw_family`): ``numpy.random.default_rng(seed).spawn(n)`` gives
plant i its own generator; from it, one number per entry in file order, then a check of
``second_mode_below_first_db`` (the whole plant drawn again from the same generator
until it holds, at most MAX_REDRAWS times), then the sensor-noise seed. With
``keep_hysteresis_chord: true`` each plant's hysteresis.d is set so that its loop's chord
keeps the base's gain (:func:`keep_chord`: the width varies, not the drive's gain, which
model_error.b0 varies). Plant i is the same for every N ≥ i + 1 and whatever runs the
chunks (as in :mod:`.monte_carlo`). The controllers keep the nominal model and are told
nothing of the draws (no delay, no notch; ``benchmark monte-carlo --tell`` tells the robust
law, :func:`~pea_stage.analysis.monte_carlo.told_spec`). Each plant's ``travel_um`` is
its reach (``reach_um`` × b0f/a0f, the drive's stroke scales with the static gain), so
the Monte Carlo keeps its reference inside it.

Errors (:class:`~pea_stage.core.errors.ParameterError`) name the file, the key, what
is allowed and what was found: unknown keys, an unknown or absent part's field, a
range that is not low <= high or whose ends the part refuses, a duplicated name.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Sequence

import numpy as np
import yaml

from ..core.errors import ParameterError
from ..core.model import StageModel
from ..core.stage import StageConfig
from ..presets import _search_dirs
from ..stages import StageError, load_stage
from .monte_carlo import SEED_BOUND, Plant

TOP_KEYS = ("description", "base", "rate_hz", "reach_um", "second_mode_below_first_db",
            "keep_hysteresis_chord", "draws")
DRAW_KEYS = ("name", "fields", "uniform", "log_uniform", "mode")
MODES = ("set", "scale")
MAX_REDRAWS = 1000


@dataclass(frozen=True)
class Draw:
    """One number per plant, uniform (or log-uniform) in [low, high], set on (or
    multiplying) every field of ``fields``."""

    name: str
    fields: tuple[str, ...]
    low: float
    high: float
    log: bool = False
    mode: str = "set"

    def sample(self, rng: np.random.Generator) -> float:
        if self.log:
            return float(math.exp(rng.uniform(math.log(self.low), math.log(self.high))))
        return float(rng.uniform(self.low, self.high))

    def to_dict(self) -> dict:
        return {"name": self.name, "fields": list(self.fields),
                ("log_uniform" if self.log else "uniform"): [self.low, self.high],
                "mode": self.mode}


@dataclass(frozen=True)
class Family:
    """A loaded family: its base stage and draws (see the module text)."""

    name: str
    base: StageConfig
    base_name: str
    draws: tuple[Draw, ...]
    rate_hz: float
    reach_um: tuple[float, float] | None = None
    below_first_db: tuple[float, float] | None = None
    description: str = ""
    keep_chord: bool = False

    def to_dict(self) -> dict:
        return {"name": self.name, "base": self.base_name, "rate_hz": self.rate_hz,
                "description": self.description,
                "reach_um": None if self.reach_um is None else list(self.reach_um),
                "second_mode_below_first_db": None if self.below_first_db is None
                else list(self.below_first_db),
                "keep_hysteresis_chord": self.keep_chord,
                "draws": [d.to_dict() for d in self.draws]}


def family_dirs() -> list[Path]:
    return [directory / "families" for directory in _search_dirs()]


def family_names() -> list[str]:
    return sorted({p.stem for d in family_dirs() if d.is_dir() for p in d.glob("*.yaml")})


def find_family(name_or_path: str | Path) -> Path:
    path = Path(name_or_path)
    if path.suffix in (".yaml", ".yml"):
        if path.is_file():
            return path
        raise ParameterError("family", str(path), "an existing family file")
    for directory in family_dirs():
        candidate = directory / f"{name_or_path}.yaml"
        if candidate.is_file():
            return candidate
    raise ParameterError("family", str(name_or_path),
                         f"a YAML path or one of {', '.join(family_names()) or '(none)'}")


def _pair(where: str, value, *, positive: bool = False) -> tuple[float, float]:
    allowed = "[low, high], finite numbers, low <= high" + (", low > 0" if positive else "")
    if not isinstance(value, (list, tuple)) or len(value) != 2 or any(
            isinstance(v, bool) or not isinstance(v, (int, float)) for v in value):
        raise ParameterError(where, value, allowed)
    low, high = float(value[0]), float(value[1])
    if not (math.isfinite(low) and math.isfinite(high) and low <= high
            and (low > 0 or not positive)):
        raise ParameterError(where, value, allowed)
    return low, high


def _part_fields(base: StageConfig, where: str, name) -> tuple[str, str]:
    if not isinstance(name, str) or "." not in name:
        raise ParameterError(where, name, f"'part.field' with part one of "
                                          f"{', '.join(StageConfig.PARTS)}")
    part_name, _, key = name.partition(".")
    if part_name not in StageConfig.PARTS:
        raise ParameterError(where, name, f"'part.field' with part one of "
                                          f"{', '.join(StageConfig.PARTS)}")
    part = getattr(base, part_name)
    if part is None:
        raise ParameterError(where, name, f"a part the base has ({part_name} is off in the "
                                          "base: choose a base preset with one)")
    names = [f.name for f in fields(part)]
    if key not in names or not isinstance(getattr(part, key), (int, float)):
        numeric = [n for n in names if isinstance(getattr(part, n), (int, float))
                   and not isinstance(getattr(part, n), bool)]
        raise ParameterError(where, name, f"a number field of {part_name} "
                                          f"({', '.join(numeric)})")
    return part_name, key


def _draw(base: StageConfig, where: str, entry, seen: set) -> Draw:
    if not isinstance(entry, dict):
        raise ParameterError(where, entry, "a mapping with name, fields, uniform or "
                                           "log_uniform, mode")
    unknown = sorted(str(k) for k in entry if k not in DRAW_KEYS)
    if unknown:
        raise ParameterError(f"{where}.{unknown[0]}", entry[unknown[0]],
                             f"keys {', '.join(DRAW_KEYS)} (unknown key)")
    name = entry.get("name")
    if not isinstance(name, str) or not name:
        raise ParameterError(f"{where}.name", name, "a label")
    if name in seen:
        raise ParameterError(f"{where}.name", name, "a label used once")
    seen.add(name)
    where = f"draws[{name}]"
    names = entry.get("fields")
    if isinstance(names, str):
        names = [names]
    if not isinstance(names, list) or not names:
        raise ParameterError(f"{where}.fields", names, "a list of 'part.field'")
    for field_name in names:
        _part_fields(base, f"{where}.fields", field_name)
    kinds = [k for k in ("uniform", "log_uniform") if k in entry]
    if len(kinds) != 1:
        raise ParameterError(where, sorted(entry), "exactly one of uniform, log_uniform")
    log = kinds[0] == "log_uniform"
    mode = entry.get("mode", "set")
    if mode not in MODES:
        raise ParameterError(f"{where}.mode", mode, f"one of {', '.join(MODES)}")
    low, high = _pair(f"{where}.{kinds[0]}", entry[kinds[0]], positive=log or mode == "scale")
    draw = Draw(name, tuple(names), low, high, log, mode)
    for end in (low, high):  # the part must accept both ends of the range
        try:
            _apply(base, [(draw, end)])
        except ParameterError as error:
            raise ParameterError(f"{where}.{kinds[0]}", [low, high],
                                 f"ends the part accepts ({error})") from None
    return draw


def _apply(base: StageConfig, values) -> StageConfig:
    changes: dict = {}
    for draw, value in values:
        by_part: dict = {}
        for name in draw.fields:
            part_name, _, key = name.partition(".")
            by_part.setdefault(part_name, []).append(key)
        for part_name, keys in by_part.items():
            part = changes.get(part_name, getattr(base, part_name))
            new = {k: value * getattr(part, k) if draw.mode == "scale" else value for k in keys}
            changes[part_name] = replace(part, **new)
    return base.with_parts(**changes)


def load_family(name_or_path: str | Path) -> Family:
    """The validated :class:`Family` of a name in config/families/ or a YAML path."""
    path = find_family(name_or_path)
    try:
        document = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as error:
        raise ParameterError("family", str(path), f"a readable YAML file ({error})") from None
    try:
        return _family(path, document)
    except ParameterError as error:
        raise ParameterError(f"{path.name}: {error.name}", error.value, error.allowed) from None


def _family(path: Path, document) -> Family:
    if not isinstance(document, dict):
        raise ParameterError("(file)", type(document).__name__, "a mapping")
    unknown = sorted(str(k) for k in document if k not in TOP_KEYS)
    if unknown:
        raise ParameterError(unknown[0], document[unknown[0]],
                             f"keys {', '.join(TOP_KEYS)} (unknown key)")
    base_name = document.get("base")
    if not isinstance(base_name, str):
        raise ParameterError("base", base_name, "a stage preset name or path")
    try:
        base = load_stage(base_name if not base_name.endswith((".yaml", ".yml"))
                          else path.parent / base_name)
    except StageError as error:
        raise ParameterError("base", base_name, f"a stage preset ({error})") from None
    rate = document.get("rate_hz", 10_000.0)
    if isinstance(rate, bool) or not isinstance(rate, (int, float)) or \
            not (math.isfinite(rate) and rate > 0):
        raise ParameterError("rate_hz", rate, "a control rate > 0 Hz")
    reach = document.get("reach_um")
    if reach is not None:
        reach = _pair("reach_um", reach)
        if not reach[0] < reach[1]:
            raise ParameterError("reach_um", list(reach), "[low, high] with low < high")
    below = document.get("second_mode_below_first_db")
    if below is not None:
        below = _pair("second_mode_below_first_db", below)
        if base.second_mode is None:
            raise ParameterError("second_mode_below_first_db", list(below),
                                 "only with a base that has a second mode")
    entries = document.get("draws")
    if not isinstance(entries, list) or not entries:
        raise ParameterError("draws", entries, "a list of draws")
    seen: set = set()
    draws = tuple(_draw(base, f"draws[{i}]", entry, seen) for i, entry in enumerate(entries))
    keep = document.get("keep_hysteresis_chord", False)
    if not isinstance(keep, bool):
        raise ParameterError("keep_hysteresis_chord", keep, "true or false")
    if keep and base.hysteresis is None:
        raise ParameterError("keep_hysteresis_chord", keep, "only with a base that has "
                                                            "hysteresis")
    if keep and not base.hysteresis.d > 1.0:
        raise ParameterError("keep_hysteresis_chord", keep,
                             f"a base whose hysteresis.d > 1 (found {base.hysteresis.d:g}): "
                             "its chord is the model's gain")
    description = document.get("description") or ""
    return Family(path.stem, base, base_name, draws, float(rate), reach, below,
                  str(description), keep)


# -- the draws ------------------------------------------------------------------------------

def resonance_gap_db(config: StageConfig, model: StageModel = StageModel()) -> float | None:
    """How far (dB) the second resonance peak of |P(jω)| lies under the first (the
    linear stage: model error, the second mode; None without a second mode)."""
    mode = config.second_mode
    if mode is None:
        return None
    plant = config.model_error.apply(model)
    w1, w2 = math.sqrt(plant.a0), 2 * math.pi * mode.frequency_hz
    omega = np.geomspace(w1 / 20, w2 * 20, 20_000)
    s = 1j * omega
    g1 = plant.a0 / (s * s + plant.a1 * s + plant.a0)
    g2 = w2 * w2 / (s * s + 2 * mode.damping * w2 * s + w2 * w2)
    g = np.abs(g1 * g2 if mode.topology == "series"
               else (1 - mode.gain_fraction) * g1 + mode.gain_fraction * g2)
    split = math.sqrt(w1 * w2)
    first, second = g[omega < split].max(), g[omega >= split].max()
    return float(20 * math.log10(first / second))


def keep_chord(base: StageConfig, config: StageConfig) -> StageConfig:
    """``config`` with hysteresis.d set so that the loop's chord keeps the base's gain.

    Bouc-Wen (n = 1) is linear in A·d: h = A·d·k(u) with k independent of A and d, so the
    chord of W = d·u − h is d·(1 − A·c), c the chord slope of k over the loop. The base's
    chord is the model's gain (realistic's d is chosen so: d_b (1 − A_b c) = 1), so
    c = (1 − 1/d_b)/A_b and d = 1/(1 − A·c): a wider loop, not a weaker drive."""
    h0, h = base.hysteresis, config.hysteresis
    c = (1.0 - 1.0 / h0.d) / h0.A
    if not h.A * c < 1.0:
        raise ParameterError("hysteresis.A", h.A, f"< {1.0 / c:.4g} (keep_hysteresis_chord: "
                                                  "the chord must stay positive)")
    return config.with_parts(hysteresis=replace(h, d=1.0 / (1.0 - h.A * c)))


def plant_reach(family: Family, config: StageConfig,
                model: StageModel = StageModel()) -> tuple[float, float] | None:
    """``reach_um`` × the plant's static gain factor (b0f / a0f), or None."""
    if family.reach_um is None:
        return None
    factor = config.model_error.b0 / config.model_error.a0
    return (family.reach_um[0] * factor, family.reach_um[1] * factor)


def draw_family(family: Family, n: int, seed: int) -> list[Plant]:
    """N plants of ``family`` (see the module text), each with its reach as travel_um."""
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ParameterError("n", n, "an integer >= 1")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ParameterError("seed", seed, "an integer >= 0")
    plants = []
    for index, rng in enumerate(np.random.default_rng(int(seed)).spawn(int(n))):
        for attempt in range(MAX_REDRAWS + 1):
            values = [(draw, draw.sample(rng)) for draw in family.draws]
            config = _apply(family.base, values)
            if family.keep_chord:
                config = keep_chord(family.base, config)
            gap = resonance_gap_db(config) if family.below_first_db else None
            if gap is None or family.below_first_db[0] <= gap <= family.below_first_db[1]:
                break
        else:
            raise ParameterError(f"plant {index}: second_mode_below_first_db",
                                 list(family.below_first_db),
                                 f"a gap the draws reach (none in {MAX_REDRAWS} draws)")
        sensor_seed = int(rng.integers(0, SEED_BOUND))
        config = config.with_parts(sensor=replace(config.sensor, seed=sensor_seed),
                                   travel_um=plant_reach(family, config))
        factors = {draw.name: value for draw, value in values}
        if gap is not None:
            factors["second_mode_below_first_db"] = gap
        if attempt:
            factors["redraws"] = attempt
        plants.append(Plant(index, config, factors, sensor_seed))
    return plants


def summary_rows(plants: Sequence[Plant]) -> list[dict]:
    """Per drawn quantity: min, p50 and max over the plants (the draw's spread)."""
    names = list(dict.fromkeys(k for p in plants for k in p.factors))
    rows = []
    for name in names:
        values = np.array([p.factors[name] for p in plants if name in p.factors], float)
        rows.append({"name": name, "min": float(values.min()),
                     "p50": float(np.percentile(values, 50)), "max": float(values.max())})
    return rows


def _fmt(value) -> str:
    return "–" if value is None else f"{value:.3g}"


def result_rows(document: dict, figure: str = "rmse_pct") -> list[dict]:
    """Per law × reference of a Monte Carlo document: n, unstable plants, the share whose
    reference was moved into reach, those it could not be moved for, p50 / p95 / worst."""
    rows = []
    for law, by_reference in document["distributions"].items():
        for reference, entry in by_reference.items():
            dist = entry.get(figure, {})
            rows.append({"law": law, "reference": reference, "n": entry["n"],
                         "unstable": len(entry["unstable_plants"]),
                         "moved_fraction": entry.get("moved_fraction", 0.0),
                         "outside_reach": len(entry.get("outside_reach_plants", [])),
                         "p50": dist.get("p50"), "p95": dist.get("p95"),
                         "worst": dist.get("worst")})
    return rows


def summary_text(document: dict) -> str:
    """Lines for the terminal: the family, then per law and reference the unstable
    count, the share moved into reach and RMSE p50 / p95 / worst."""
    family = document["family"]
    lines = [f"family {family['name']} (base {family['base']}, {family['rate_hz']:g} Hz): "
             f"{len(document['plants'])} plants, seed {document['header']['seed']}"]
    for row in result_rows(document):
        lines.append(f"  {row['law']:<13} {row['reference']:<10} unstable {row['unstable']:>3}"
                     f"/{row['n']}  moved {100 * row['moved_fraction']:5.1f} %  outside reach "
                     f"{row['outside_reach']}  RMSE % p50 {_fmt(row['p50'])}  p95 "
                     f"{_fmt(row['p95'])}  worst {_fmt(row['worst'])}")
    return "\n".join(lines)


def markdown_section(document: dict) -> str:
    """The "Plant family" section of monte_carlo.md: the draws, the spread drawn, the
    share of references moved into reach and the RMSE per law."""
    family = document["family"]
    lines = ["", f"## Plant family `{family['name']}`", "",
             f"{family['description']}. Base preset `{family['base']}`, "
             f"{family['rate_hz']:g} Hz, reach at the model's gain "
             f"{family['reach_um']} µm (× the plant's b0/a0 factor).", "",
             "| draw | fields | distribution | mode |", "|---|---|---|---|"]
    for draw in family["draws"]:
        kind = "log_uniform" if "log_uniform" in draw else "uniform"
        low, high = draw[kind]
        lines.append(f"| {draw['name']} | {', '.join(draw['fields'])} | {kind} "
                     f"{low:g} … {high:g} | {draw['mode']} |")
    plants = [Plant(p["plant"], None, p["factors"], p["sensor_seed"])
              for p in document["plants"]]
    lines += ["", "| drawn | min | p50 | max |", "|---|---|---|---|"]
    for row in summary_rows(plants):
        lines.append(f"| {row['name']} | {row['min']:.4g} | {row['p50']:.4g} | "
                     f"{row['max']:.4g} |")
    lines += ["", "| law | reference | unstable | moved into reach | outside reach | "
              "RMSE p50 % | p95 % | worst % |", "|---|---|---|---|---|---|---|---|"]
    for row in result_rows(document):
        lines.append(f"| {row['law']} | {row['reference']} | {row['unstable']}/{row['n']} | "
                     f"{100 * row['moved_fraction']:.1f} % | {row['outside_reach']} | "
                     f"{_fmt(row['p50'])} | {_fmt(row['p95'])} | {_fmt(row['worst'])} |")
    return "\n".join(lines) + "\n"


__all__ = ["Draw", "Family", "MAX_REDRAWS", "draw_family", "family_dirs", "family_names",
           "find_family", "keep_chord", "load_family", "markdown_section", "plant_reach",
           "resonance_gap_db", "result_rows", "summary_rows", "summary_text"]
