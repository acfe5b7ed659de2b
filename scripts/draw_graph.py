#!/usr/bin/env python3
"""Draw the ROS graph of pea_stage.graph (nodes, topics, services, backends) as a
Mermaid diagram and a table into docs/graph.md (GitHub renders Mermaid), and the
diagram into README.md between its graph markers.

    python scripts/draw_graph.py           # write docs/graph.md and README.md's block
    python scripts/draw_graph.py --check   # exit 1 if either is not what it draws

test/test_graph.py runs ``--check`` and checks the table against the nodes' code.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from pea_stage.graph import NODES, RECORDED_BY_DEFAULT, WAYS_TO_RUN  # noqa: E402

OUT = ROOT / "docs" / "graph.md"
README = ROOT / "README.md"
BEGIN = "<!-- graph:begin (scripts/draw_graph.py writes this block) -->"
END = "<!-- graph:end -->"


def _id(name: str) -> str:
    return "t_" + name.strip("/~").replace("/", "_")


def _short(type_: str) -> str:
    return type_.rsplit("/", 1)[-1]


def _edge(note: str) -> str:
    return f' -.->|"{note}"|' if note else " -->"


def mermaid() -> list[str]:
    lines = ["flowchart LR"]
    topics: dict[str, str] = {}
    for node in NODES.values():
        for endpoint in node.publishes + node.subscribes:
            topics.setdefault(endpoint.name, endpoint.type)
    for name, graph_node in NODES.items():
        lines.append(f'  {name}["<b>{name}</b><br/><small>{graph_node.role}</small>"]')
    for name, type_ in topics.items():
        lines.append(f'  {_id(name)}(["{name}<br/><small>{_short(type_)}</small>"])')
    for name, graph_node in NODES.items():
        for endpoint in graph_node.publishes:
            lines.append(f"  {name}{_edge(endpoint.when)} {_id(endpoint.name)}")
        for endpoint in graph_node.subscribes:
            lines.append(f"  {_id(endpoint.name)}{_edge(endpoint.when)} {name}")
        if graph_node.follows_clock and "/clock" in topics:
            lines.append(f"  {_id('/clock')}{_edge(graph_node.follows_clock + ', use_sim_time')}"
                         f" {name}")
    # the recorder's default topics (its `topics` parameter)
    for topic in RECORDED_BY_DEFAULT:
        if topic in topics:
            lines.append(f"  {_id(topic)} -.-> recorder")
    for name, graph_node in NODES.items():
        if graph_node.backends:
            label = " | ".join(graph_node.backends)
            lines.append(f'  {name}_backend[/"backend: {label}"/]')
            lines.append(f"  {name} === {name}_backend")
    return lines


def _endpoints(endpoints) -> list[str]:
    return [f"`{e.name}` ({_short(e.type)}{', ' + e.when if e.when else ''})"
            for e in endpoints]


def _cell(items: list[str]) -> str:
    return "<br>".join(items) or "–"


def document() -> str:
    out = ["# The ROS graph", "",
           "Drawn by `scripts/draw_graph.py` from `pea_stage/graph.py`, which "
           "test/test_graph.py checks against every node's `create_publisher`, "
           "`create_subscription` and `create_service` call; do not edit by hand. Solid "
           "arrows always exist, dotted ones under the condition on them; relative names "
           "resolve in the node's namespace. The topics' contract (units, QoS, stamps): "
           "[ros_interface.md](ros_interface.md).", "",
           "```mermaid", *mermaid(), "```", "",
           "| node | publishes | subscribes | services | backends |",
           "|---|---|---|---|---|"]
    for name, node in NODES.items():
        publishes = _endpoints(node.publishes)
        subscribes = _endpoints(node.subscribes)
        if node.dynamic:
            (publishes if node.dynamic.startswith("publishes") else subscribes).append(
                node.dynamic)
        if node.follows_clock:
            subscribes.append(f"`/clock` through use_sim_time ({node.follows_clock})")
        backends = ", ".join(f"`{b}`" for b in node.backends) or "–"
        out.append(f"| `{name}` | {_cell(publishes)} | {_cell(subscribes)} | "
                   f"{_cell(_endpoints(node.services))} | {backends} |")
    out += ["", "The three ways to run the loop (recorder, replay and live join any of them):", ""]
    out += [f"- {way}: {', '.join(f'`{n}`' for n in nodes)}" for way, nodes in WAYS_TO_RUN.items()]
    return "\n".join(out) + "\n"


def readme(text: str) -> str:
    """``text`` (README.md) with the diagram between BEGIN and END."""
    head, found, rest = text.partition(BEGIN)
    _, found_end, tail = rest.partition(END)
    if not (found and found_end):
        raise SystemExit(f"README.md has no {BEGIN} ... {END} block")
    return head + BEGIN + "\n```mermaid\n" + "\n".join(mermaid()) + "\n```\n" + END + tail


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--check", action="store_true",
                        help="exit 1 if docs/graph.md differs from the drawing")
    args = parser.parse_args(argv)
    wanted = {OUT: document(), README: readme(README.read_text())}
    if args.check:
        stale = [path.name for path, text in wanted.items()
                 if not path.is_file() or path.read_text() != text]
        if stale:
            print(f"{' and '.join(stale)} not what scripts/draw_graph.py draws: run it",
                  file=sys.stderr)
            return 1
        return 0
    for path, text in wanted.items():
        if not path.is_file() or path.read_text() != text:
            path.write_text(text)
            print(f"wrote {path.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
