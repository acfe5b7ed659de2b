"""pea_stage: closed-loop control of a piezoelectric nanopositioning stage.

The :mod:`pea_stage.core` subpackage is pure numpy (no rclpy); the node modules
convert ROS messages and parameters into core calls.

The names a user's script needs are importable from the package itself, e.g.::

    import pea_stage as ps
    stage = ps.load_stage("realistic").build(ps.StageModel(), period=1e-4)
    law = ps.build_law(ps.law_config("robust_ntsmc", 10_000.0))

They are loaded lazily, on first use (``ps.build_law`` imports pea_stage.core.laws
then, not ``import pea_stage``): the nodes import this package too, and their start
must not pay for the analysis, the tools or numba. ``__all__`` lists them; each comes
from the module named in :data:`API`.
"""

__version__ = "0.1.0"

API: dict[str, tuple[str, str]] = {
    # stages: the presets of config/stages and the published model
    "load_stage": ("pea_stage.stages", "load_stage"),
    "stage_names": ("pea_stage.stages", "stage_names"),
    "StageModel": ("pea_stage.core.model", "StageModel"),
    # laws: the law factory and the shipped params files (config/controller/<law>_<rate>.yaml)
    "build_law": ("pea_stage.core.laws", "build_law"),
    "POSITION_ONLY_LAWS": ("pea_stage.core.laws", "POSITION_ONLY_LAWS"),
    "law_config": ("pea_stage.tools.simulate", "law_config"),
    "law_gains": ("pea_stage.presets", "law_gains"),
    "find_law_file": ("pea_stage.presets", "find_law_file"),
    "preset_gains": ("pea_stage.presets", "preset_gains"),
    # references
    "published_complex": ("pea_stage.core.reference", "published_complex"),
    "StepReference": ("pea_stage.core.reference", "StepReference"),
    "TriangleReference": ("pea_stage.core.reference", "TriangleReference"),
    "SawtoothReference": ("pea_stage.core.reference", "SawtoothReference"),
    "sine": ("pea_stage.core.reference", "sine"),
    # offline closed loop: one run (what `simulate --law` runs), N runs at once
    "simulate_position_feedback": ("pea_stage.core.closed_loop", "simulate_position_feedback"),
    "tracking_case": ("pea_stage.core.tuning", "tracking_case"),
    "step_case": ("pea_stage.core.tuning", "step_case"),
    "simulate_batch": ("pea_stage.core.batch", "simulate_batch"),
    # metrics of a run (arrays or a recorded run)
    "tracking_metrics": ("pea_stage.core.metrics", "tracking_metrics"),
    "step_metrics": ("pea_stage.core.metrics", "step_metrics"),
    "report": ("pea_stage.analysis.report", "report"),
    # bags: open one, load a run from it (what `metrics BAG` reads)
    "open_bag": ("pea_stage.recording.reader", "open_bag"),
    "load_run": ("pea_stage.recording.runs", "load_run"),
    "measured_states": ("pea_stage.recording.runs", "measured_states"),
    # the benchmark suite: its grid, one case, the law presets it starts from
    "benchmark_grid": ("pea_stage.analysis.benchmark", "grid"),
    "run_case": ("pea_stage.analysis.benchmark", "run_case"),
    "law_spec": ("pea_stage.tools.law_presets", "law_spec"),
    # learned references for repeated scans (what `learn` runs)
    "design_learning": ("pea_stage.core.learning.design", "design"),
    "learn_offline": ("pea_stage.core.learning.run", "learn_offline"),
    # identification: the open-loop experiment and its fits (what `identify` runs)
    "identify": ("pea_stage.tools.identify", "identify"),
    "IdentifyOptions": ("pea_stage.tools.identify_experiment", "Options"),
}
"""Public name -> (module, attribute)."""

__all__ = ["__version__", *API]


def __getattr__(name: str):
    try:
        module, attribute = API[name]
    except KeyError:
        raise AttributeError(f"module 'pea_stage' has no attribute {name!r}") from None
    import importlib

    value = getattr(importlib.import_module(module), attribute)
    globals()[name] = value  # the next access is a plain lookup
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(API))
