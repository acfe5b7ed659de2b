"""The ROS-free pieces of the nodes: reference buffer, loop timing, plant backend,
and the trajectory's experiments built from parameters."""

import math

import numpy as np
import pytest
from reference_stage import SimulatedBackend

from pea_stage.core.model import SimulatedStage, StageModel, TrigDisturbance
from pea_stage.core.reference import ReferenceSample
from pea_stage.nodes.loop_timing import LoopTiming
from pea_stage.nodes.reference_buffer import ReferenceBuffer
from pea_stage.params import defaults


def test_reference_buffer_exact_lookup_interpolation_and_holds():
    buffer = ReferenceBuffer()
    buffer.add(1000, ReferenceSample(1.0, 10.0, 100.0))
    buffer.add(2000, ReferenceSample(3.0, 30.0, 300.0))
    assert buffer.exact(1000) == (1.0, 10.0, 100.0)
    assert buffer.exact(1500) is None  # lockstep waits instead of guessing
    assert buffer.at(1500) == pytest.approx((2.0, 20.0, 200.0))
    assert buffer.at(0) == (1.0, 0.0, 0.0)  # before the start: first position, at rest
    assert buffer.at(9000) == (3.0, 0.0, 0.0)  # after the end: last position, at rest
    assert ReferenceBuffer().at(5) is None


def test_reference_buffer_prunes_old_points_but_keeps_the_newest():
    buffer = ReferenceBuffer(keep_ns=100)
    for t in range(0, 1000, 10):
        buffer.add(t, ReferenceSample(float(t), 0.0, 0.0))
    buffer.prune(2000)
    assert len(buffer) == 1 and buffer.last_time == 990


def test_loop_timing_reports_rate_jitter_and_overruns():
    timing = LoopTiming(0.001)
    t = 0.0
    for k in range(1000):
        t += 0.001 if k % 100 else 0.003  # every 100th period is late by 2 ms
        timing.record(t, 0.0001)
    report = timing.report()
    assert report["target_rate_hz"] == 1000.0
    assert report["overruns_total"] == 9  # the first late one precedes the first record
    assert report["jitter_max_us"] == pytest.approx(2000.0, rel=1e-6)
    assert report["jitter_p50_us"] == pytest.approx(0.0, abs=1e-6)
    assert report["achieved_rate_hz"] == pytest.approx(999 / (999e-3 + 9 * 2e-3), rel=1e-9)
    assert timing.report()["achieved_rate_hz"] == 0.0  # the window was reset


def test_simulated_backend_equals_the_core_stage_and_carries_fractions():
    model, disturbance = StageModel(), TrigDisturbance()
    backend = SimulatedBackend(model, period=1e-4, substeps=2, disturbance=disturbance, x0=1.0)
    stage = SimulatedStage(model, period=1e-4, substeps=2, disturbance=disturbance, x0=1.0)
    backend.apply(2.0)
    for _ in range(7):
        backend.advance(0.5e-4)  # half periods: every second call advances one period
    for _ in range(3):
        stage.advance(2.0)
    assert backend.read() == (stage.x, stage.v)
    with pytest.raises(ValueError):
        backend.apply(math.nan)


@pytest.mark.parametrize("experiment, duration", [
    ("step", 12.0), ("step_series", 14 * 12.0), ("complex", 16.0), ("sine", 10.0),
    ("triangle", 10.0),
])
def test_every_experiment_is_built_from_parameters(experiment, duration):
    from pea_stage.nodes.trajectory import build_reference

    reference = build_reference(defaults("trajectory") | {"experiment": experiment})
    assert reference.duration == duration
    samples = np.array([reference.sample(t) for t in np.linspace(0, duration, 101)])
    assert np.all(np.isfinite(samples)) and np.ptp(samples[:, 0]) > 0 or experiment == "step"


def test_loop_timing_counts_stalls_and_measurement_gaps():
    timing = LoopTiming(0.001, stall_after=0.010)
    t = 0.0
    for gap in [0.001] * 10 + [0.050] + [0.001] * 10 + [0.300] + [0.001] * 5 + [0.009]:
        t += gap
        timing.record(t, 0.0001)
    for age in (0.0005, 0.004, 0.011, 0.2, 0.3, 0.0007, 0.02, 0.0005, 0.010):
        timing.record_measurement_age(age)
    report = timing.report()
    assert report["stalls_total"] == 2  # 50 and 300 ms; 9 ms is not a stall
    assert report["longest_gap_ms"] == pytest.approx(300.0)
    assert report["measurement_gaps_total"] == 2  # 0.011 → 0.3 is one episode, 0.02 another
    assert report["longest_measurement_gap_ms"] == pytest.approx(300.0)
    assert report["jitter_max_us"] == pytest.approx(299_000.0)
    summary = timing.summary()
    assert summary["stalls_total"] == 2 and summary["longest_gap_ms"] == pytest.approx(300.0)
    assert timing.report()["longest_gap_ms"] == pytest.approx(300.0)  # whole run, not window
    assert LoopTiming(0.002).stall_after == pytest.approx(0.020)  # default: 10 periods
    inside = LoopTiming(0.001, stall_after=0.010)  # a stall inside a callback counts too
    for start, duration in ((0.000, 0.0001), (0.001, 0.2), (0.2011, 0.0001)):
        inside.record(start, duration)
    assert inside.total_stalls == 1 and inside.longest_gap == pytest.approx(0.2009)


def _self_assignments(function) -> dict[str, int]:
    """attribute → the first line of ``function`` that assigns ``self.<attribute>``."""
    import ast
    found: dict[str, int] = {}
    for node in ast.walk(function):
        targets = node.targets if isinstance(node, ast.Assign) else \
            [node.target] if isinstance(node, (ast.AnnAssign, ast.AugAssign)) else []
        for target in targets:
            for item in ast.walk(target):
                if isinstance(item, ast.Attribute) and isinstance(item.value, ast.Name) \
                        and item.value.id == "self":
                    found[item.attr] = min(found.get(item.attr, node.lineno), node.lineno)
    return found


@pytest.mark.parametrize("module, name", [("controller", "ControllerNode"),
                                          ("plant", "PlantNode")])
def test_a_node_names_every_attribute_in_init_before_its_configuration_runs(module, name):
    """Each attribute a method of the node assigns is first named in __init__; those the
    configuration (_configure, run by the ParameterGuard) assigns, before the guard."""
    import ast
    from pathlib import Path
    path = Path(__file__).parent.parent / "pea_stage" / "nodes" / f"{module}.py"
    tree = ast.parse(path.read_text(encoding="utf-8"))
    node_class = next(n for n in tree.body if isinstance(n, ast.ClassDef) and n.name == name)
    methods = {f.name: f for f in node_class.body if isinstance(f, ast.FunctionDef)}
    init = methods.pop("__init__")
    guard = next(n.lineno for n in ast.walk(init) if isinstance(n, ast.Call)
                 and getattr(n.func, "id", "") == "ParameterGuard")
    declared = _self_assignments(init)
    configuring = {"_configure"} | {
        n.func.attr for n in ast.walk(methods["_configure"]) if isinstance(n, ast.Call)
        and isinstance(n.func, ast.Attribute) and getattr(n.func.value, "id", "") == "self"}
    assert configuring and guard
    for method_name, method in methods.items():
        for attribute in _self_assignments(method):
            assert attribute in declared, f"{name}.{method_name} sets {attribute}"
            if method_name in configuring:
                assert declared[attribute] < guard, \
                    f"{name}.{attribute} (set by {method_name}) is named after the guard"
