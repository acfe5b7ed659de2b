"""The package's layers: core -> analysis -> recording -> nodes / tools; no import runs
up them. The recording (bag I/O) needs only the core: it builds the core's
RecordedRun and leaves the analysis to read it."""

import ast
import subprocess
import sys
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "pea_stage"
# what each layer may import from the package (besides itself)
ALLOWED = {
    "core": set(),
    "analysis": {"core", "stages", "presets"},  # the config readers (they import core only)
    "recording": {"core", "analysis"},
    "progress": set(),
    "stages": {"core", "presets"},  # the config readers, below analysis and backends
    "presets": {"core"},
    "backends": {"core", "stages"},  # the simulated stage, from its presets
}


def imported_subpackages(path: Path) -> set[str]:
    """The pea_stage.<first part> of every import in ``path`` (relative ones resolved)."""
    module = ".".join(path.relative_to(PACKAGE.parent).with_suffix("").parts)
    package = module.rsplit(".", 1)[0] if path.name != "__init__.py" else module
    found = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                names = [".".join(base + ([node.module] if node.module else []))]
            else:
                names = [node.module]
        else:
            continue
        for name in names:
            parts = name.split(".")
            if parts[0] == "pea_stage" and len(parts) > 1:
                found.add(parts[1])
            elif parts[0] in ("rclpy", "tqdm") and path.relative_to(PACKAGE).parts[0] == "core":
                found.add(parts[0])
    return found


@pytest.mark.parametrize("layer", sorted(ALLOWED))
def test_no_import_runs_up_the_layers(layer):
    module = PACKAGE / f"{layer}.py"
    files = [module] if module.is_file() else sorted((PACKAGE / layer).rglob("*.py"))
    assert files
    for path in files:
        extra = imported_subpackages(path) - ALLOWED[layer] - {layer}
        assert not extra, f"{path.relative_to(PACKAGE.parent)} imports {sorted(extra)}"


def test_recording_imports_no_analysis():
    for path in sorted((PACKAGE / "recording").rglob("*.py")):
        found = imported_subpackages(path)
        assert "analysis" not in found, f"{path.relative_to(PACKAGE.parent)} imports analysis"


def imported_modules(path: Path) -> set[str]:
    """The package's modules that ``path`` imports, at the top or inside a function
    (``from .x import y`` counts as module ``x``, or ``x.y`` when that is a module)."""
    module = ".".join(path.relative_to(PACKAGE.parent).with_suffix("").parts)
    package = module.rsplit(".", 1)[0] if path.name != "__init__.py" else module[: -len(".__init__")]
    found = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                name = ".".join(base + ([node.module] if node.module else []))
            else:
                name = node.module or ""
            found.update([name] + [f"{name}.{alias.name}" for alias in node.names])
        elif isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
    return {name for name in found if name.startswith("pea_stage.")}


def test_the_stage_modules_import_no_circle():
    """Between the modules of core/stage every import runs one way (parts <- plant)."""
    folder = PACKAGE / "core" / "stage"
    modules = {".".join(p.relative_to(PACKAGE.parent).with_suffix("").parts): p
               for p in folder.glob("*.py") if p.name != "__init__.py"}
    graph = {m: imported_modules(p) & set(modules) for m, p in modules.items()}

    def reaches(start: str, target: str, seen: set[str]) -> bool:
        for step in graph[start] - seen:
            if step == target or reaches(step, target, seen | {step}):
                return True
        return False

    circles = sorted(m for m in modules if reaches(m, m, set()))
    assert not circles, f"import circle through {circles}: {graph}"
    assert "pea_stage.core.stage.plant" not in graph["pea_stage.core.stage.parts"]


def test_the_check_sees_relative_imports():
    sample = PACKAGE / "analysis" / "tables.py"
    assert imported_subpackages(PACKAGE / "analysis" / "report.py") == {"core", "analysis"}
    assert "tools" not in imported_subpackages(sample)
    assert imported_subpackages(PACKAGE / "tools" / "metrics.py") >= {"analysis", "recording",
                                                                       "progress"}


def _printed(probe: str) -> list[str]:
    """What ``probe`` prints, run in a fresh interpreter (nothing imported yet)."""
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                          timeout=300, cwd=PACKAGE.parent)
    assert done.returncode == 0, done.stderr
    return done.stdout.split()


@pytest.mark.parametrize("node", ["plant", "controller", "trajectory", "recorder", "replay",
                                  "live"])
def test_a_node_that_compiles_nothing_at_start_does_not_import_numba(node):
    """numba is imported when a driver is first compiled (pea_stage.core.jit), not by
    the nodes' imports: it took ≈ 0.25 s of each node's ≈ 0.8 s start."""
    assert _printed(f"import sys, pea_stage.nodes.{node}; print('numba' in sys.modules)") \
        == ["False"]


def test_the_robust_law_compiles_its_step_when_it_is_made_not_at_its_first_sample():
    probe = ("import sys\n"
             "from pea_stage.core.robust_ntsmc import RobustNtsmc\n"
             "from pea_stage.core.kernels.law import law_step\n"
             "print('numba' in sys.modules, len(law_step.signatures))\n"
             "law = RobustNtsmc(period=1e-4)\n"
             "print('numba' in sys.modules, len(law_step.signatures))\n")
    assert _printed(probe) == ["False", "0", "True", "1"]
