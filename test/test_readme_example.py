"""The README's example runs: its Python block (the one after the marker) uses only the
public API (pea_stage.__all__), runs in a fresh interpreter, and prints the complex
signal's RMSE in % of p-p, which equals the same run done through the modules
`simulate --law robust_ntsmc --stage realistic` calls."""

import ast
import os
import re
import subprocess
import sys
from pathlib import Path

import pea_stage

ROOT = Path(__file__).resolve().parents[1]
MARKER = "<!-- example: test/test_readme_example.py runs the next block -->"
FIGURE = re.compile(r"RMSE ([0-9.]+(?:e-?[0-9]+)?) % of p-p")


def example() -> str:
    text = (ROOT / "README.md").read_text()
    assert MARKER in text, "README.md lost the example's marker"
    block = re.search(r"```python\n(.*?)```", text.split(MARKER, 1)[1], re.S)
    assert block, "no ```python block after the marker"
    return block.group(1)


def test_the_example_is_short_and_uses_only_the_public_api():
    code = example()
    assert len(code.strip().splitlines()) <= 10
    tree = ast.parse(code)
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            raise AssertionError(f"from {node.module} import …: use `import pea_stage as ps`")
        if isinstance(node, ast.Import):
            assert [a.name for a in node.names] == ["pea_stage"], ast.unparse(node)
    aliases = {a.asname or a.name for n in ast.walk(tree) if isinstance(n, ast.Import)
               for a in n.names}
    used = {n.attr for n in ast.walk(tree) if isinstance(n, ast.Attribute)
            and isinstance(n.value, ast.Name) and n.value.id in aliases}
    assert used and used <= set(pea_stage.__all__), used - set(pea_stage.__all__)


def test_the_example_runs_and_prints_the_simulators_figure(tmp_path):
    script = tmp_path / "example.py"
    script.write_text(example())
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [str(ROOT), *filter(None, [os.environ.get("PYTHONPATH")])]))
    done = subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                          timeout=600, cwd=tmp_path, env=env)
    assert done.returncode == 0, done.stderr
    match = FIGURE.search(done.stdout)
    assert match, done.stdout
    printed = float(match.group(1))
    assert 0.0 < printed < 1.0, printed  # the shipped law tracks to well under 1 % of p-p

    from pea_stage.tools import simulate

    config = simulate.law_config("robust_ntsmc", 10_000.0)
    row = simulate._law_job((config, "realistic", "complex", 15.5, 0.2))
    decimals = len(match.group(1).split(".")[1])
    assert printed == round(row["rmse_pct"], decimals), (printed, row["rmse_pct"])
