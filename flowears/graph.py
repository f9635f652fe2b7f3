"""Graph files: parsing, argument substitution, subgraph expansion and overrides.

The format (see ``docs/graph-format.md``)::

    flowears: 1
    doc: what the graph does
    args:
      input: {default: demo, doc: audio file}
    blocks:
      src:  {type: io.FileSource, path: "${input}"}
      stft: {type: dsp.Stft, frame: 1024}
    connect:
      - src -> stft          # default ports
      - stft.spectra -> out.data
    ports:                   # only in subgraphs: exported ports
      spectra: stft.spectra
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from flowears.diagnostics import Collector, GraphError, Pos, did_you_mean
from flowears.registry import UnknownBlockType, resolve
from flowears.yamlpos import TextFileError, YList, YMap, key_pos_of, load_yaml, pos_of, read_text

FORMAT_VERSION = 1
TOP_KEYS = ("flowears", "doc", "args", "blocks", "connect", "ports", "seed")
ARG_KEYS = ("default", "doc")
ID_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
SUBST_RE = re.compile(r"\$\{([^}]*)\}")


@dataclass
class Node:
    """A block instance of an expanded graph."""

    id: str
    type_name: str
    cls: Any
    params: dict[str, Any]
    param_pos: dict[str, Pos]
    pos: Pos | None
    base_dir: Path
    chain: list[Pos] = field(default_factory=list)


@dataclass
class Edge:
    """A connection ``src.src_port -> dst.dst_port`` of an expanded graph."""

    src: str
    src_port: str
    dst: str
    dst_port: str
    pos: Pos | None
    chain: list[Pos] = field(default_factory=list)

    def __str__(self) -> str:
        return f"{self.src}.{self.src_port} -> {self.dst}.{self.dst_port}"


@dataclass
class ArgDecl:
    name: str
    default: Any
    doc: str
    pos: Pos | None
    required: bool


@dataclass
class Graph:
    """An expanded graph: nodes keyed by (namespaced) id and edges between their ports."""

    file: Path
    doc: str
    args: dict[str, ArgDecl]
    arg_values: dict[str, Any]
    nodes: dict[str, Node]
    edges: list[Edge]
    exports: dict[str, tuple[str, str, Pos | None]]
    seed: int = 0
    # Blocks whose connections could not all be read: their "input not connected" errors would only
    # repeat an error already reported.
    dangling: set = field(default_factory=set)
    incomplete: bool = False


_MISSING = object()


class _Reported:
    """Stands for a value whose error is already reported (an unknown ${arg})."""

    def __repr__(self) -> str:
        return "<error reported>"


REPORTED = _Reported()


def _type_is_graph(type_name: str) -> bool:
    return type_name.endswith((".yaml", ".yml"))


class _Loader:
    def __init__(self, errors: Collector) -> None:
        self.errors = errors

    # ------------------------------------------------------------------ files
    def load(self, file: Path, given_args: dict[str, Any], arg_pos: dict[str, Pos], chain: list[Pos],
             stack: tuple[Path, ...], prefix: str = "") -> Graph | None:
        file = Path(file)
        shown = _display(file)
        try:
            text = read_text(Path(shown), "graph file")
        except TextFileError as exc:  # missing, a folder, an audio file, not UTF-8: say which
            pos = Pos(shown, exc.line, exc.col) if exc.line else chain[0] if chain else None
            self.errors.error(str(exc), pos, exc.hint, chain=chain if exc.line else chain[1:])
            return None
        try:
            data = load_yaml(text, shown)
        except GraphError as exc:
            for d in exc.diagnostics:
                d.chain = chain
            self.errors.extend(exc.diagnostics)
            return None
        top = Pos(shown, 1, 1)
        if not isinstance(data, YMap):
            self.errors.error("a graph file must be a mapping with 'flowears: 1', 'blocks:' and 'connect:'",
                              top, chain=chain)
            return None
        unknown_top = [k for k in data if k not in TOP_KEYS]
        for key in data:
            if key not in TOP_KEYS:
                self.errors.error(f"unknown top-level key {key!r}", key_pos_of(data, key),
                                  did_you_mean(key, TOP_KEYS) or f"allowed keys: {', '.join(TOP_KEYS)}",
                                  chain)
        version = data.get("flowears", _MISSING)
        if version is _MISSING:
            self.errors.error("missing 'flowears: 1' (the graph format version)", top, chain=chain)
        elif version != FORMAT_VERSION:
            self.errors.error(f"graph format version {version!r} is not supported", pos_of(data, "flowears"),
                              f"this flowears reads 'flowears: {FORMAT_VERSION}'", chain)
        args, values = self._args(data, given_args, arg_pos, shown, chain)
        seed = self._subst(data.get("seed", 0), values, data, "seed", chain)
        if not isinstance(seed, int) or isinstance(seed, bool):
            self.errors.error(f"seed must be an integer, got {seed!r}", pos_of(data, "seed"), chain=chain)
            seed = 0
        graph = Graph(file, str(data.get("doc", "") or ""), args, values, {}, [], {}, seed)
        graph.incomplete = bool(unknown_top)
        subgraphs: dict[str, Graph] = {}
        blocks = data.get("blocks", _MISSING)
        if blocks is _MISSING or blocks is None:
            self.errors.error("missing 'blocks:' (a mapping of block id to {type: ..., parameters})", top,
                              chain=chain)
            blocks = YMap()
        elif not isinstance(blocks, YMap):
            self.errors.error("'blocks:' must be a mapping of block id to {type: ..., parameters}",
                              pos_of(data, "blocks"), chain=chain)
            blocks = YMap()
        for bid, spec in blocks.items():
            self._block(graph, bid, spec, blocks, values, file, chain, stack, prefix, subgraphs)
        self._connections(graph, data, subgraphs, prefix, chain)
        self._exports(graph, data, subgraphs, prefix, chain)
        return graph

    # ------------------------------------------------------------------ args
    def _args(self, data: YMap, given: dict[str, Any], given_pos: dict[str, Pos], shown: str,
              chain: list[Pos]) -> tuple[dict[str, ArgDecl], dict[str, Any]]:
        decls: dict[str, ArgDecl] = {}
        raw = data.get("args", None) or YMap()
        if not isinstance(raw, dict):
            self.errors.error("'args:' must be a mapping of name to {default: ..., doc: ...}",
                              pos_of(data, "args"), chain=chain)
            raw = YMap()
        for name, spec in raw.items():
            p = key_pos_of(raw, name)
            if not (isinstance(name, str) and ID_RE.match(name)):
                self.errors.error(f"argument name {name!r} must be a plain identifier", p, chain=chain)
                continue
            if isinstance(spec, dict):
                for key in spec:
                    if key not in ARG_KEYS:
                        self.errors.error(f"argument {name!r}: unknown key {key!r}", key_pos_of(spec, key),
                                          did_you_mean(key, ARG_KEYS) or "an argument has 'default' and 'doc'",
                                          chain)
                required = "default" not in spec
                decls[name] = ArgDecl(name, spec.get("default"), str(spec.get("doc", "") or ""), p, required)
            else:
                decls[name] = ArgDecl(name, spec, "", p, False)
        values: dict[str, Any] = {}
        for name, value in given.items():
            if name not in decls:
                self.errors.error(f"graph {shown} has no argument {name!r}", given_pos.get(name),
                                  did_you_mean(name, decls) or
                                  (f"its arguments: {', '.join(decls)}" if decls else "it declares no args:"),
                                  chain)
            else:
                values[name] = value
        for name, decl in decls.items():
            if name not in values:
                if decl.required:
                    self.errors.error(f"argument {name!r} is required" + (f" ({decl.doc})" if decl.doc else ""),
                                      decl.pos, f"give it with -a {name}=VALUE", chain)
                values[name] = decl.default
        return decls, values

    def _subst(self, value: Any, values: dict[str, Any], container: Any, key: Any, chain: list[Pos]) -> Any:
        """Replace ``${name}`` by argument values (a whole value keeps its type)."""
        if isinstance(value, str):
            whole = SUBST_RE.fullmatch(value)
            if whole:
                return self._arg(whole.group(1), values, container, key, chain)

            def repl(m: re.Match) -> str:
                return str(self._arg(m.group(1), values, container, key, chain))

            return SUBST_RE.sub(repl, value)
        if isinstance(value, dict):
            return {k: self._subst(v, values, value, k, chain) for k, v in value.items()}
        if isinstance(value, list):
            return [self._subst(v, values, value, i, chain) for i, v in enumerate(value)]
        return value

    def _arg(self, name: str, values: dict[str, Any], container: Any, key: Any, chain: list[Pos]) -> Any:
        if name in values:
            return values[name]
        self.errors.error(f"unknown argument ${{{name}}}", pos_of(container, key),
                          did_you_mean(name, values) or "declare it under args:", chain)
        return REPORTED

    # ---------------------------------------------------------------- blocks
    def _block(self, graph: Graph, bid: Any, spec: Any, blocks: YMap, values: dict[str, Any], file: Path,
               chain: list[Pos], stack: tuple[Path, ...], prefix: str, subgraphs: dict[str, Graph]) -> None:
        p = key_pos_of(blocks, bid)
        if not (isinstance(bid, str) and ID_RE.match(bid)):
            self.errors.error(f"block id {bid!r} must be a plain identifier (letters, digits, _)", p,
                              "ids of blocks inside subgraphs get their prefix automatically", chain)
            return
        if not isinstance(spec, dict):
            self.errors.error(f"block {bid!r} must be a mapping like {{type: dsp.Stft, frame: 1024}}",
                              pos_of(blocks, bid), chain=chain)
            return
        if "type" not in spec:
            self.errors.error(f"block {bid!r} has no 'type:'", p, "`flowears blocks` lists the block types",
                              chain)
            return
        type_name = spec["type"]
        if not isinstance(type_name, str):
            self.errors.error(f"block {bid!r}: type must be a string, got {type_name!r}", pos_of(spec, "type"),
                              chain=chain)
            return
        params = {k: self._subst(v, values, spec, k, chain) for k, v in spec.items() if k != "type"}
        param_pos = {k: key_pos_of(spec, k) for k in params}
        full_id = prefix + bid
        if _type_is_graph(type_name):
            sub_file = (file.parent / type_name).resolve()
            if sub_file in stack:
                cycle = " -> ".join(_display(f) for f in (*stack, sub_file))
                self.errors.error(f"subgraph {type_name!r} includes itself: {cycle}", pos_of(spec, "type"),
                                  chain=chain)
                return
            sub = self.load(sub_file, params, param_pos, [pos_of(spec, "type"), *chain],
                            (*stack, sub_file), full_id + ".")
            if sub is not None:
                subgraphs[bid] = sub
                graph.nodes.update(sub.nodes)
                graph.edges.extend(sub.edges)
                graph.dangling |= sub.dangling
                graph.incomplete |= sub.incomplete
            return
        try:
            cls = resolve(type_name, file.parent)
        except UnknownBlockType as exc:
            self.errors.error(f"block {bid!r}: {exc}", pos_of(spec, "type"), exc.hint, chain)
            cls = None
        graph.nodes[full_id] = Node(full_id, type_name, cls, params, param_pos, p, file.parent, list(chain))

    # ----------------------------------------------------------- connections
    def _endpoint(self, term: str, graph: Graph, subgraphs: dict[str, Graph], prefix: str, pos: Pos | None,
                  chain: list[Pos], direction: str) -> tuple[str, str | None] | None:
        bid, _, port = term.partition(".")
        if bid not in subgraphs and prefix + bid not in graph.nodes:
            names = [n[len(prefix):] for n in graph.nodes if n.startswith(prefix) and "." not in n[len(prefix):]]
            names += list(subgraphs)
            self.errors.error(f"connection names unknown block {bid!r}", pos,
                              did_you_mean(bid, names) or f"blocks: {', '.join(sorted(names))}", chain)
            return None
        if bid in subgraphs:
            sub = subgraphs[bid]
            wanted = "in" if direction == "in" else "out"
            exports = {n: e for n, e in sub.exports.items() if _export_dir(sub, e) == wanted}
            if not port:
                if not exports:
                    self.errors.error(f"subgraph {bid!r} exports no {wanted}put port", pos,
                                      "add it under 'ports:' in the subgraph file", chain)
                    return None
                port = next(iter(exports))
            if port not in sub.exports:
                self.errors.error(f"subgraph {bid!r} has no exported port {port!r}", pos,
                                  did_you_mean(port, sub.exports) or
                                  f"its ports: {', '.join(sub.exports) or 'none'}", chain)
                return None
            node_id, node_port, _ = sub.exports[port]
            return node_id, node_port
        return prefix + bid, port or None

    def _connections(self, graph: Graph, data: YMap, subgraphs: dict[str, Graph], prefix: str,
                     chain: list[Pos]) -> None:
        conns = data.get("connect", _MISSING)
        if conns is _MISSING or conns is None:
            conns = YList()
        if not isinstance(conns, list):
            self.errors.error("'connect:' must be a list of 'a.port -> b.port' strings", pos_of(data, "connect"),
                              chain=chain)
            return
        for i, item in enumerate(conns):
            ipos = pos_of(conns, i)
            if not isinstance(item, str) or "->" not in item:
                self.errors.error(f"a connection must be a string like 'src -> stft' or 'a.out -> b.in', "
                                  f"got {item!r}", ipos, chain=chain)
                continue
            terms = [t.strip() for t in item.split("->")]
            offsets = _term_offsets(item)
            ends = []
            ok = True
            for j, term in enumerate(terms):
                tpos = Pos(ipos.file, ipos.line, ipos.col + offsets[j]) if ipos else None
                if not term or not re.fullmatch(r"[A-Za-z_]\w*(\.[A-Za-z_]\w*)?", term):
                    self.errors.error(f"bad connection term {term!r} in {item!r}", tpos,
                                      "write block or block.port, separated by ->", chain)
                    ok = False
                    continue
                if 0 < j < len(terms) - 1 and "." in term:
                    self.errors.error(f"{term!r}: a block in the middle of a chain uses its default ports",
                                      tpos, "split the chain in two connections to name ports", chain)
                    ok = False
                    continue
                ends.append((term, tpos))
            if not ok:
                graph.dangling |= {prefix + t.split(".")[0] for t in terms if t}
                continue
            for j in range(len(ends) - 1):
                (a, apos), (b, bpos) = ends[j], ends[j + 1]
                src = self._endpoint(a, graph, subgraphs, prefix, apos, chain, "out")
                dst = self._endpoint(b, graph, subgraphs, prefix, bpos, chain, "in")
                if src is None or dst is None:
                    graph.dangling |= {prefix + a.split(".")[0], prefix + b.split(".")[0]}
                    for sub_id in (a.split(".")[0], b.split(".")[0]):
                        if sub_id in subgraphs:
                            graph.dangling |= set(subgraphs[sub_id].nodes)
                    continue
                graph.edges.append(Edge(src[0], src[1] or "", dst[0], dst[1] or "", apos, list(chain)))

    def _exports(self, graph: Graph, data: YMap, subgraphs: dict[str, Graph], prefix: str,
                 chain: list[Pos]) -> None:
        ports = data.get("ports", None)
        if ports is None:
            return
        if not isinstance(ports, dict):
            self.errors.error("'ports:' must map exported names to block.port", pos_of(data, "ports"),
                              chain=chain)
            return
        for name, target in ports.items():
            p = pos_of(ports, name)
            if not isinstance(target, str) or not re.fullmatch(r"[A-Za-z_]\w*\.[A-Za-z_]\w*", target):
                self.errors.error(f"exported port {name!r} must name block.port, got {target!r}", p,
                                  chain=chain)
                continue
            bid, port = target.split(".")
            if prefix + bid not in graph.nodes:
                self.errors.error(f"exported port {name!r} names unknown block {bid!r}", p,
                                  did_you_mean(bid, [n[len(prefix):] for n in graph.nodes]), chain)
                continue
            graph.exports[name] = (prefix + bid, port, p)


def _export_dir(graph: Graph, export: tuple[str, str, Pos | None]) -> str:
    node = graph.nodes.get(export[0])
    if node is None or node.cls is None:
        return "?"
    if export[1] in node.cls.inputs:
        return "in"
    if export[1] in node.cls.outputs:
        return "out"
    return "?"


def _term_offsets(item: str) -> list[int]:
    offsets, start = [], 0
    for part in item.split("->"):
        lead = len(part) - len(part.lstrip())
        offsets.append(start + lead)
        start += len(part) + 2
    return offsets


def _display(path: Path) -> str:
    try:
        return str(Path(path).resolve().relative_to(Path.cwd()))
    except ValueError:
        return str(path)


def load_graph(file: str | Path, args: dict[str, Any] | None = None, sets: dict[str, Any] | None = None,
               errors: Collector | None = None, set_pos: dict[str, Pos] | None = None) -> Graph:
    """Read a graph file, substitute arguments, expand subgraphs and apply ``--set`` overrides.

    Parameters
    ----------
    file : path
        The graph file.
    args : dict, optional
        Graph arguments (``-a name=value``).
    sets : dict, optional
        Parameter overrides keyed ``"block.param"`` (``--set``); block ids may be namespaced
        (``front.stft.frame``).
    set_pos : dict of str to Pos, optional
        Where some of ``sets`` were written (an overlay file, :mod:`flowears.monitor.overlay`); the others
        come from the command line.

    Raises
    ------
    GraphError
        With every problem found.
    """
    own = errors is None
    errors = Collector() if errors is None else errors
    cli = Pos("<command line>", 1, 1)
    loader = _Loader(errors)
    path = Path(file)
    graph = loader.load(path, dict(args or {}), {k: cli for k in (args or {})}, [], (path.resolve(),))
    if graph is None:
        errors.raise_if_any()
        raise GraphError(errors.items)
    for key, value in (sets or {}).items():
        where = (set_pos or {}).get(key, cli)
        said = "--set " if where is cli else ""
        node_id, _, param = key.rpartition(".")
        if not node_id or not param:
            errors.error(f"{said}{key}: write {said or ''}block.param{'=' if said else ': '}value", where)
            continue
        node = graph.nodes.get(node_id)
        if node is None:
            errors.error(f"{said}{key}: no block {node_id!r}", where, did_you_mean(node_id, graph.nodes))
            continue
        node.params[param] = value
        node.param_pos[param] = where
    if own:
        errors.raise_if_any()
    return graph
