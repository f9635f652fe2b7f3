"""Type checking: build the blocks, then unify kinds, sizes and metadata over every edge.

Everything is checked before anything runs, and every problem is reported at
once with its file position, the block and port, and where each side's value
came from.
"""

from __future__ import annotations

import heapq
from dataclasses import dataclass
from typing import Any

import numpy as np

from flowears.block import Block, BlockError, ParamProblems, StreamMeta
from flowears.diagnostics import Collector, did_you_mean
from flowears.graph import Edge, Graph, Node
from flowears.params import ParamError
from flowears.paths import find_data_file


@dataclass
class PortSpec:
    """The resolved type of an output port: concrete per-frame shape and metadata."""

    kind: str
    dtype: Any
    shape: tuple[int, ...]
    dim_origins: tuple[str, ...]
    meta: StreamMeta
    fields: tuple[str, ...] = ()


@dataclass
class CheckedGraph:
    """A graph whose blocks are built and whose edges are all typed; ready to run."""

    graph: Graph
    blocks: dict[str, Block]
    order: list[str]
    in_edges: dict[str, dict[str, Edge]]
    out_specs: dict[str, dict[str, PortSpec]]
    in_meta: dict[str, dict[str, StreamMeta]]
    sizes: dict[str, dict[str, int]]

    @property
    def sources(self) -> list[str]:
        return [b for b in self.order if not self.blocks[b].inputs]

    @property
    def nx_graph(self) -> Any:
        """The block graph as a ``networkx.DiGraph`` (for drawing; networkx is imported only here)."""
        import networkx as nx

        g = nx.DiGraph()
        g.add_nodes_from(self.graph.nodes)
        g.add_edges_from((e.src, dst) for dst, edges in self.in_edges.items() for e in edges.values())
        return g


def topological_order(successors: dict[str, set[str]]) -> list[str]:
    """The nodes of an acyclic graph, each after its predecessors, the smallest name first among the ready ones.

    Kahn's algorithm with a heap: the order networkx's ``lexicographical_topological_sort`` gives, without
    importing networkx (a third of a second) for one sort.  ``successors`` maps every node to its successors.
    """
    indegree = dict.fromkeys(successors, 0)
    for nexts in successors.values():
        for n in nexts:
            indegree[n] += 1
    ready = [n for n, d in indegree.items() if d == 0]
    heapq.heapify(ready)
    order = []
    while ready:
        node = heapq.heappop(ready)
        order.append(node)
        for n in successors[node]:
            indegree[n] -= 1
            if indegree[n] == 0:
                heapq.heappush(ready, n)
    return order


def simple_cycles(successors: dict[str, set[str]], rank: dict[str, int]) -> list[list[str]]:
    """Every elementary cycle of a directed graph, each once, starting at its node of lowest ``rank``.

    A depth-first search from each node that visits only nodes of higher rank (graph files have a few dozen
    blocks and few cycles, if any): each cycle is found once, from its lowest node.  Cycles come in the order
    of their first node's rank, then of the search.
    """
    cycles = []
    for start in sorted(successors, key=rank.__getitem__):
        path, on_path = [start], {start}
        stack = [iter(sorted(successors[start], key=rank.__getitem__))]
        while stack:
            nxt = next(stack[-1], None)
            if nxt is None:
                stack.pop()
                on_path.discard(path.pop())
            elif nxt == start:
                cycles.append(list(path))
            elif nxt not in on_path and rank[nxt] > rank[start]:
                path.append(nxt)
                on_path.add(nxt)
                stack.append(iter(sorted(successors[nxt], key=rank.__getitem__)))
    return cycles


def param_sizes(block: Block) -> dict[str, int]:
    """Size symbols set by parameters declared with ``bind=``."""
    out = {}
    for name, decl in block.params.items():
        if decl.bind:
            value = block.param_values().get(name)
            if value is not None:
                out[decl.bind] = int(value)
    return out


def resolve_sizes(block: Block, inputs: dict[str, np.ndarray], meta: StreamMeta) -> dict[str, int]:
    """Sizes of a block's symbols from its parameters, its ``sizes()`` and input arrays (for tests).

    Raises
    ------
    ValueError
        When an input array's shape contradicts the declaration or another input.
    """
    sizes: dict[str, Any] = {**param_sizes(block), **block.sizes(meta)}
    for name, arr in inputs.items():
        port = block.inputs.get(name)
        if port is None:
            raise ValueError(f"{block.type_name} has no input {name!r}; inputs: {', '.join(block.inputs)}")
        decl = port.type.shape
        if port.type.kind == "any":
            continue
        if arr.ndim != len(decl) + 1:
            raise ValueError(f"{block.type_name}.{name}: expected {len(decl) + 1} axes (T, {decl}), "
                             f"got shape {arr.shape}")
        for dim, actual in zip(decl, arr.shape[1:]):
            if isinstance(dim, int):
                if dim != actual:
                    raise ValueError(f"{block.type_name}.{name}: axis {dim} must be {dim}, got {actual}")
            elif dim in sizes and sizes[dim] != actual:
                raise ValueError(f"{block.type_name}.{name}: {dim}={actual} but {dim}={sizes[dim]} elsewhere")
            else:
                sizes[dim] = int(actual)
    return sizes


def _build(node: Node, errors: Collector) -> Block | None:
    if node.cls is None:
        return None

    def resolver(path: str):
        return find_data_file(path, node.base_dir)

    from flowears.graph import REPORTED

    params = {k: v for k, v in node.params.items() if not _contains(v, REPORTED)}
    reported = set(node.params) - set(params)
    try:
        return node.cls(_resolve=resolver, **params)
    except ParamProblems as exc:
        _report_params(node, exc, errors, reported)
    except (BlockError, ParamError, ValueError) as exc:
        errors.error(f"block {node.id!r} ({node.type_name}): {exc}", node.pos, chain=node.chain)
    return None


def _report_params(node: Node, exc: ParamProblems, errors: Collector,
                   reported: set[str] | frozenset[str] = frozenset()) -> None:
    """Each ``(name, message)`` of ``exc`` at the position of that parameter (else of the block)."""
    for name, message in exc.problems:
        if name in reported:
            continue
        where = node.param_pos.get(name, node.pos)
        decl = node.cls.params.get(name)
        if decl is None:
            hint = did_you_mean(name, node.cls.params) or \
                f"parameters of {node.type_name}: {', '.join(node.cls.params) or 'none'}"
            errors.error(f"block {node.id!r} ({node.type_name}): unknown parameter {name!r}", where, hint,
                         node.chain)
        else:
            bounds = decl.bounds_text()
            hint = f"{name}: {decl.type_name()}" + (f", {bounds}" if bounds else "") + \
                (f" — {decl.doc}" if decl.doc else "")
            errors.error(f"block {node.id!r} ({node.type_name}): parameter {name!r} {message}", where, hint,
                         node.chain)


def _contains(value: Any, marker: Any) -> bool:
    if value is marker:
        return True
    if isinstance(value, dict):
        return any(_contains(v, marker) for v in value.values())
    if isinstance(value, list):
        return any(_contains(v, marker) for v in value)
    return False


def check_graph(graph: Graph, errors: Collector | None = None) -> CheckedGraph:
    """Build every block and type every edge; raise :class:`~flowears.diagnostics.GraphError` with all problems."""
    own = errors is None
    errors = Collector() if errors is None else errors
    blocks: dict[str, Block] = {}
    for node_id, node in graph.nodes.items():
        block = _build(node, errors)
        if block is not None:
            blocks[node_id] = block
    in_edges: dict[str, dict[str, Edge]] = {n: {} for n in graph.nodes}
    successors: dict[str, set[str]] = {n: set() for n in graph.nodes}
    for edge in graph.edges:
        src, dst = graph.nodes[edge.src], graph.nodes[edge.dst]
        ok = True
        for node, port, direction in ((src, edge.src_port, "out"), (dst, edge.dst_port, "in")):
            if node.cls is None:  # its type is unknown, already reported
                graph.dangling |= {edge.src, edge.dst}
                ok = False
                continue
            ports = node.cls.outputs if direction == "out" else node.cls.inputs
            if not port:
                if not ports:
                    errors.error(f"block {node.id!r} ({node.type_name}) has no {direction}put ports", edge.pos,
                                 "sources have no inputs and sinks no outputs", edge.chain)
                    ok = False
                elif direction == "out":
                    edge.src_port = next(iter(ports))
                else:
                    edge.dst_port = next(iter(ports))
            elif port not in ports:
                other = node.cls.inputs if direction == "out" else node.cls.outputs
                hint = did_you_mean(port, ports) or f"{direction}puts of {node.type_name}: " \
                                                    f"{', '.join(ports) or 'none'}"
                if port in other:
                    hint = f"{port!r} is an {'input' if direction == 'out' else 'output'} of {node.id!r}"
                errors.error(f"block {node.id!r} ({node.type_name}) has no {direction}put port {port!r}",
                             edge.pos, hint, edge.chain)
                graph.dangling.add(edge.dst)
                ok = False
        if not ok:
            continue
        previous = in_edges[edge.dst].get(edge.dst_port)
        if previous is not None:
            errors.error(f"input {edge.dst}.{edge.dst_port} is connected twice: from "
                         f"{previous.src}.{previous.src_port} and from {edge.src}.{edge.src_port}", edge.pos,
                         f"an input takes one edge (the first is at {previous.pos}); outputs may fan out",
                         edge.chain)
            continue
        in_edges[edge.dst][edge.dst_port] = edge
        successors[edge.src].add(edge.dst)
    for node_id, node in graph.nodes.items():
        if node.cls is None or node_id in graph.dangling or graph.incomplete:
            continue
        for name, port in node.cls.inputs.items():
            if not port.optional and name not in in_edges[node_id]:
                errors.error(f"required input {node_id}.{name} ({port.type.describe()}) is not connected",
                             node.pos, f"add a connection like 'SOMEBLOCK.PORT -> {node_id}.{name}'", node.chain)
    for cycle in simple_cycles(successors, {n: i for i, n in enumerate(graph.nodes)}):
        names = " -> ".join([*cycle, cycle[0]])
        first = graph.nodes[cycle[0]]
        errors.error(f"the graph has a cycle: {names}", first.pos,
                     "flowears graphs are acyclic: a feedback path needs a delay block", first.chain)
    if not graph.nodes:
        errors.error("the graph has no blocks", None)
    if errors:
        if own:
            errors.raise_if_any()
        return CheckedGraph(graph, blocks, [], in_edges, {}, {}, {})
    checked = CheckedGraph(graph, blocks, topological_order(successors), in_edges, {}, {}, {})
    _propagate(checked, errors)
    if own:
        errors.raise_if_any()
    return checked


def _describe_meta_origin(meta: StreamMeta, key: str) -> str:
    return meta.origins.get(key, "unknown origin")


def _propagate(checked: CheckedGraph, errors: Collector) -> None:
    graph = checked.graph
    for node_id in checked.order:
        node, block = graph.nodes[node_id], checked.blocks[node_id]
        edges = checked.in_edges[node_id]
        if any(e.src not in checked.out_specs for e in edges.values()):
            continue  # an upstream block failed; its error is reported already
        in_meta = {port: checked.out_specs[e.src][e.src_port].meta for port, e in edges.items()}
        merged = StreamMeta()
        first_port = None
        for port, meta in in_meta.items():
            if first_port is None:
                merged, first_port = meta, port
                continue
            for key in ("sample_rate", "hop"):
                a, b = getattr(merged, key), getattr(meta, key)
                if a is not None and b is not None and a != b:
                    ea, eb = edges[first_port], edges[port]
                    errors.error(f"block {node_id!r}: inputs disagree on {key.replace('_', ' ')}: "
                                 f"{first_port} has {a} (from {ea.src}.{ea.src_port}: "
                                 f"{_describe_meta_origin(merged, key)}) but {port} has {b} "
                                 f"(from {eb.src}.{eb.src_port}: {_describe_meta_origin(meta, key)})",
                                 eb.pos, "both inputs must come from streams of the same rate and hop",
                                 eb.chain)
            if merged.array is None and meta.array is not None:
                merged = merged.with_(meta.origins.get("array", port), array=meta.array)
            if meta.delay > merged.delay:
                merged = merged.with_(meta.origins.get("delay", port), delay=meta.delay)
        checked.in_meta[node_id] = in_meta
        try:
            derived = block.derive(merged)
            own_sizes = block.sizes(merged)
        except ParamProblems as exc:  # a parameter that does not fit the stream: at that parameter
            _report_params(node, exc, errors)
            continue
        except (BlockError, ValueError, ParamError, OSError) as exc:
            errors.error(f"block {node_id!r} ({node.type_name}): {exc}", node.pos, chain=node.chain)
            continue
        sizes: dict[str, tuple[int, str]] = {}
        for sym, value in param_sizes(block).items():
            decl = next(d for d in block.params.values() if d.bind == sym)
            where = node.param_pos.get(decl.name, node.pos)
            sizes[sym] = (value, f"parameter {node_id}.{decl.name} at {where}")
        for sym, value in own_sizes.items():
            sizes.setdefault(sym, (int(value), f"derived by {node_id} ({node.type_name})"))
        failed = False
        for port_name, edge in edges.items():
            port = node.cls.inputs[port_name]
            spec = checked.out_specs[edge.src][edge.src_port]
            want = port.type
            src_desc = f"{edge.src}.{edge.src_port}"
            if want.kind != "any" and want.kind != spec.kind:
                errors.error(f"cannot connect {src_desc} ({spec.kind}) to {node_id}.{port_name} "
                             f"(expects {want.kind})", edge.pos,
                             f"{node_id}.{port_name} takes {want.describe()}; `flowears blocks "
                             f"{node.type_name}` shows its ports", edge.chain)
                failed = True
                continue
            if want.kind == "any":
                continue
            if want.dtype is not None and spec.dtype is not None and np.dtype(want.dtype) != np.dtype(spec.dtype):
                errors.error(f"{src_desc} gives {np.dtype(spec.dtype).name} but {node_id}.{port_name} expects "
                             f"{np.dtype(want.dtype).name}", edge.pos, chain=edge.chain)
                failed = True
                continue
            if len(want.shape) != len(spec.shape):
                errors.error(f"{src_desc} gives frames of shape {spec.shape} but {node_id}.{port_name} expects "
                             f"{want.shape}", edge.pos, chain=edge.chain)
                failed = True
                continue
            for dim, actual, origin in zip(want.shape, spec.shape, spec.dim_origins):
                if isinstance(dim, int):
                    if dim != actual:
                        errors.error(f"{node_id}.{port_name}: axis must be {dim}, but {src_desc} gives "
                                     f"{actual} ({origin})", edge.pos, chain=edge.chain)
                        failed = True
                    continue
                if dim in sizes and sizes[dim][0] != actual:
                    errors.error(f"size mismatch at {node_id}.{port_name}: {dim} = {sizes[dim][0]} "
                                 f"({sizes[dim][1]}) but {src_desc} gives {dim} = {actual} ({origin})",
                                 edge.pos, _size_hint(dim), edge.chain)
                    failed = True
                elif dim not in sizes:
                    sizes[dim] = (actual, f"{origin}, via {src_desc}")
        if failed:
            continue
        specs: dict[str, PortSpec] = {}
        for port_name, port in node.cls.outputs.items():
            meta = derived.get(port_name, merged) if isinstance(derived, dict) else derived
            shape, origins = [], []
            for dim in port.type.shape:
                if isinstance(dim, int):
                    shape.append(dim)
                    origins.append(f"fixed by {node.type_name}")
                elif dim in sizes:
                    shape.append(sizes[dim][0])
                    origins.append(sizes[dim][1])
                else:
                    errors.error(f"block {node_id!r} ({node.type_name}) cannot tell the size {dim} of its output "
                                 f"{port_name!r}", node.pos, _size_hint(dim), node.chain)
                    failed = True
            specs[port_name] = PortSpec(port.type.kind, port.type.dtype, tuple(shape), tuple(origins), meta,
                                        port.type.fields)
        if failed:
            continue
        checked.out_specs[node_id] = specs
        checked.sizes[node_id] = {k: v for k, (v, _) in sizes.items()}


def _size_hint(dim: str) -> str:
    return {
        "M": "M is the number of microphones: set by the input file's channels or the array file",
        "K": "K = N/2 + 1 frequency bins, set by the STFT's frame length",
        "H": "H is the hop in samples, set by the source",
        "Q": "Q is the number of potential sources, set by the localizer",
        "S": "S is the number of track slots, set by the tracker",
        "N": "N is the frame length, set by the STFT",
    }.get(dim, f"the size {dim} must come from a parameter or an upstream block")
