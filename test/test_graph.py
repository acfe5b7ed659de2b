"""pea_stage.graph against the nodes' own code: every create_publisher,
create_subscription and create_service call of pea_stage/nodes, parsed with ast (no
rclpy needed), is in the table with its type, and the table has nothing else; the
drawing in docs/graph.md is what scripts/draw_graph.py draws now."""

import ast
import subprocess
import sys
from pathlib import Path

import pytest

from pea_stage import graph

ROOT = Path(__file__).resolve().parents[1]
NODES_DIR = ROOT / "pea_stage" / "nodes"
KINDS = {"create_publisher": "publishes", "create_subscription": "subscribes",
         "create_service": "services"}


def message_types(tree: ast.Module) -> dict[str, str]:
    """Local name -> ``package/msg/Name`` for ``from package.msg import Name [as alias]``."""
    found = {}
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module and \
                node.module.rsplit(".", 1)[-1] in ("msg", "srv"):
            for alias in node.names:
                found[alias.asname or alias.name] = \
                    f"{node.module.replace('.', '/')}/{alias.name}"
    return found


def calls(path: Path) -> dict[str, set]:
    """{publishes|subscribes|services: {(name, type)}} of the file's calls; a name or a
    type that is not a literal (a message class from a bag, a topic from a parameter)
    is "dynamic"."""
    tree = ast.parse(path.read_text(), str(path))
    types = message_types(tree)
    found = {kind: set() for kind in KINDS.values()}
    for node in ast.walk(tree):
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) \
                and node.func.attr in KINDS:
            kind = KINDS[node.func.attr]
            type_arg, name_arg = node.args[0], node.args[1]
            name = name_arg.value if isinstance(name_arg, ast.Constant) else "dynamic"
            type_ = types.get(type_arg.id, "dynamic") if isinstance(type_arg, ast.Name) \
                else "dynamic"
            found[kind].add((name, type_))
    return found


def test_every_module_that_makes_a_call_belongs_to_a_node():
    claimed = {source for node in graph.NODES.values() for source in node.sources}
    for path in sorted(NODES_DIR.glob("*.py")):
        if any(found for found in calls(path).values()):
            assert path.name in claimed, f"{path.name} creates topics but no node of " \
                                         "pea_stage.graph.NODES lists it in its sources"
    for source in claimed:
        assert (NODES_DIR / source).is_file(), source


@pytest.mark.parametrize("name", sorted(graph.NODES))
def test_the_table_is_the_nodes_calls(name):
    node = graph.NODES[name]
    found = {kind: set() for kind in KINDS.values()}
    for source in node.sources:
        for kind, endpoints in calls(NODES_DIR / source).items():
            found[kind] |= endpoints
    for kind in KINDS.values():
        literal = {e for e in found[kind] if "dynamic" not in e}
        table = {(e.name, e.type) for e in getattr(node, kind)}
        assert literal == table, f"{name} {kind}: code {sorted(literal)}, table {sorted(table)}"
        dynamic = found[kind] - literal
        if dynamic:
            assert node.dynamic, f"{name} {kind} topics chosen at run time: say so in `dynamic`"
    assert (NODES_DIR / f"{name}.py").is_file()


def test_the_executables_are_the_table():
    setup = (ROOT / "setup.py").read_text()
    for name in graph.NODES:
        assert f'"{name} = pea_stage.nodes.{name}:main"' in setup, name


def test_the_recorder_default_and_the_backends_are_the_codes():
    from pea_stage.backends.registry import BUILTIN
    from pea_stage.params import RECORDER, STAGE

    topics = next(s for s in RECORDER if s.name == "topics").default
    assert tuple(topics) == graph.RECORDED_BY_DEFAULT
    assert graph.NODES["plant"].backends == tuple(BUILTIN)
    stage_backend = next(s for s in STAGE if s.name == "backend")
    for backend in graph.NODES["stage"].backends:
        assert backend in stage_backend.description


def test_docs_graph_is_what_the_script_draws():
    done = subprocess.run([sys.executable, "scripts/draw_graph.py", "--check"], cwd=ROOT,
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stdout + done.stderr
