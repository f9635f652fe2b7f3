"""Count the parameters of a graph's blocks: what each block type declares, and what the graph sets.

A knob that no measurement justifies is a cost (every user reads it, every sweep must cover it); issue 13
asks for the count of the standard graph before and after its tuning. Run::

    python benchmarks/graph_params.py                     # graphs/manyears.yaml
    python benchmarks/graph_params.py GRAPH [GRAPH...]

Per block: its type, the parameters the type declares (``flowears blocks TYPE``; a parameter a block
accepts and ignores, such as the particle filter's Kalman-only ones, is not counted), and the ones the
graph file sets; then the totals.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parent.parent


def count(graph: Path) -> list[tuple[str, str, int, int]]:
    """``(block id, type, declared, set in the graph)`` for every block of a graph file."""
    from flowears.registry import resolve

    spec = yaml.safe_load(graph.read_text())
    rows = []
    for block_id, block in spec["blocks"].items():
        cls = resolve(block["type"], graph.parent)
        declared = sum(1 for p in cls.params.values() if not getattr(p, "ignored", False))
        rows.append((block_id, block["type"], declared, sum(1 for k in block if k != "type")))
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("graphs", nargs="*", type=Path, default=[ROOT / "graphs" / "manyears.yaml"])
    args = ap.parse_args(argv)
    for graph in args.graphs:
        rows = count(graph)
        print(f"{graph}\n  {'block':<14}{'type':<20}{'declared':>9}{'set':>5}")
        for block_id, type_name, declared, given in rows:
            print(f"  {block_id:<14}{type_name:<20}{declared:>9}{given:>5}")
        print(f"  {'total':<34}{sum(r[2] for r in rows):>9}{sum(r[3] for r in rows):>5}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
