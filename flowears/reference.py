"""Documentation derived from the block declarations: the CLI's ``blocks``, the Markdown reference and the
JSON Schema of graph files."""

from __future__ import annotations

import inspect
from typing import Any

from flowears.block import Block
from flowears.graph import FORMAT_VERSION
from flowears.params import Param


def block_summary(cls: type[Block]) -> str:
    doc = inspect.getdoc(cls) or ""
    return doc.split("\n\n")[0].replace("\n", " ")


def _default_text(decl: Param) -> str:
    if decl.required:
        return "required"
    return repr(decl.default) if not isinstance(decl.default, str) else f'"{decl.default}"'


def block_text(cls: type[Block]) -> str:
    """What ``flowears blocks TYPE`` prints: doc, ports and parameters."""
    lines = [f"{cls.type_name}", "", inspect.getdoc(cls) or "(no documentation)", ""]
    # one column for every name of the block, so that long parameter names do not push their row out of line
    w = max([14, *(len(n) for n in (*cls.inputs, *cls.outputs, *cls.params))])
    tw = max([9, *(len(d.type_name()) for d in cls.params.values())])  # list[float] and the like
    for title, ports in (("inputs", cls.inputs), ("outputs", cls.outputs)):
        lines.append(f"{title}:")
        if not ports:
            lines.append("  (none)")
        for i, (name, port) in enumerate(ports.items()):
            tags = []
            if i == 0:
                tags.append("default")
            if port.optional:
                tags.append("optional")
            tag = f" [{', '.join(tags)}]" if tags else ""
            lines.append(f"  {name:<{w}} {port.type.describe():<36}{tag}")
            if port.doc:
                lines.append(f"  {'':<{w}} {port.doc}")
        lines.append("")
    lines.append("parameters:")
    if not cls.params:
        lines.append("  (none)")
    for heading, params in _by_group(cls):
        if heading:
            lines.append(f"  [{heading}]")
        for name, decl in params.items():
            unit = f" {decl.unit}" if decl.unit else ""
            extra = [b for b in (decl.bounds_text(),) if b]
            if decl.bind:
                extra.append(f"sets {decl.bind}")
            if decl.tunable:
                extra.append("tunable")
            lines.append(f"  {name:<{w}} {decl.type_name():<{tw}} = {_default_text(decl)}{unit}"
                         + (f"  ({'; '.join(extra)})" if extra else ""))
            if decl.doc:
                lines.append(f"  {'':<{w}} {decl.doc}")
            if decl.ignored:
                lines.append(f"  {'':<{w}} not used by {cls.type_name}: {decl.ignored}")
    return "\n".join(lines)


def _by_group(cls: type[Block]) -> list[tuple[str, dict[str, Param]]]:
    """The block's parameters: its own first (heading ""), then each group's under "name: Group doc"."""
    own = {n: d for n, d in cls.params.items() if not d.group}
    out: list[tuple[str, dict[str, Param]]] = [("", own)] if own else []
    for attr, uses in getattr(cls, "groups", {}).items():
        doc = (inspect.getdoc(uses.group) or "").split("\n")[0]
        heading = f"{attr}: {uses.group.__name__}" + (f" — {doc}" if doc else "")
        out.append((heading, {n: d for n, d in cls.params.items() if d.group == attr}))
    return out


def reference_markdown() -> str:
    """The block reference of ``docs/reference.md``, generated from the declarations."""
    from flowears.registry import library_blocks

    out = ["# Block reference", "",
           "Generated from the block declarations by `flowears reference`; do not edit by hand.", ""]
    blocks = library_blocks()
    for name in blocks:
        out.append(f"- [`{name}`](#{name.replace('.', '').lower()}) — {block_summary(blocks[name])}")
    out.append("")
    for name, cls in blocks.items():
        out += [f"## {name}", "", inspect.getdoc(cls) or "", ""]
        for title, ports in (("Inputs", cls.inputs), ("Outputs", cls.outputs)):
            if ports:
                out += [f"**{title}**", "", "| port | type | notes |", "| --- | --- | --- |"]
                for i, (pname, port) in enumerate(ports.items()):
                    notes = ", ".join(t for t, on in (("default", i == 0), ("optional", port.optional)) if on)
                    doc = f"{port.doc}" + (f" ({notes})" if notes else "")
                    out.append(f"| `{pname}` | `{port.type.describe()}` | {doc} |")
                out.append("")
        if cls.params:
            out += ["**Parameters**", "", "| name | type | default | unit | bounds | doc |",
                    "| --- | --- | --- | --- | --- | --- |"]
            for heading, params in _by_group(cls):
                if heading:
                    out.append(f"| *{heading}* | | | | | |")
                for pname, decl in params.items():
                    bounds = decl.bounds_text() + (f"; sets {decl.bind}" if decl.bind else "") + \
                        ("; tunable" if decl.tunable else "")
                    doc = decl.doc + (f" *Not used by {cls.type_name}: {decl.ignored}*" if decl.ignored else "")
                    out.append(f"| `{pname}` | {decl.type_name()} | `{_default_text(decl)}` | {decl.unit} | "
                               f"{bounds.strip('; ')} | {doc} |")
            out.append("")
    return "\n".join(out)


_JSON_TYPES = {int: "integer", float: "number", str: "string", bool: "boolean", list: "array", dict: "object"}
_SUBSTITUTION = {"type": "string", "pattern": r"\$\{"}  # a value may also be a ${arg}, which is a string


def _value_schema(decl: Param) -> dict[str, Any] | None:
    """The schema of a value that fits ``decl`` (None when JSON cannot say: e.g. an array file)."""
    t = _JSON_TYPES.get(decl.container or decl.type)
    if t is None:
        return None
    schema: dict[str, Any] = {"type": t}
    if decl.container is list:
        lo, hi = decl.length_range()
        if decl.item is not None:
            schema["items"] = _inner_schema(decl.item)
        if lo is not None:
            schema["minItems"] = lo
        if hi is not None:
            schema["maxItems"] = hi
        return schema
    if decl.container is dict:
        fields = decl.field_params()
        if fields is not None:
            schema["properties"] = {k: _inner_schema(p) for k, p in fields.items()}
            schema["additionalProperties"] = False
        elif decl.item is not None:
            schema["additionalProperties"] = _inner_schema(decl.item)
        return schema
    if decl.choices is not None:
        schema["enum"] = list(decl.choices)
    for key, bound in (("minimum", decl.ge), ("exclusiveMinimum", decl.gt), ("maximum", decl.le),
                       ("exclusiveMaximum", decl.lt)):
        if bound is not None:
            schema[key] = bound
    return schema


def _inner_schema(decl: Param) -> dict[str, Any]:
    """An item or field value: its schema, a substitution, or null where the declaration allows it."""
    value = _value_schema(decl)
    if value is None:
        return {}
    options = [value, _SUBSTITUTION] + ([{"type": "null"}] if decl.nullable or decl.default is None else [])
    return {"anyOf": options}


def _param_schema(decl: Param) -> dict[str, Any]:
    schema: dict[str, Any] = {"description": decl.doc + (f" [{decl.unit}]" if decl.unit else "")}
    value = _value_schema(decl)
    if value is not None:
        schema["anyOf"] = [value, _SUBSTITUTION]
        if decl.nullable or decl.default is None:
            schema["anyOf"].append({"type": "null"})
    elif decl.choices is not None:
        schema["enum"] = list(decl.choices)
    if not decl.required:
        schema["default"] = decl.default
    return schema


def graph_schema() -> dict[str, Any]:
    """A JSON Schema (draft 2020-12) for graph files, with every library block's parameters."""
    from flowears.registry import library_blocks

    variants = []
    for name, cls in library_blocks().items():
        props = {"type": {"const": name}}
        props.update({p: _param_schema(d) for p, d in cls.params.items()})
        variants.append({
            "if": {"properties": {"type": {"const": name}}, "required": ["type"]},
            "then": {"properties": props, "additionalProperties": False,
                     "required": ["type", *[p for p, d in cls.params.items() if d.required]]},
        })
    block_schema = {
        "type": "object", "required": ["type"],
        "properties": {"type": {"type": "string", "description": "block type: domain.Name, ./file.py:Name, "
                                "package.module:Name, or a subgraph file.yaml",
                                "examples": list(library_blocks())}},
        "allOf": variants,
    }
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": "flowears graph file",
        "type": "object",
        "required": ["flowears", "blocks"],
        "additionalProperties": False,
        "properties": {
            "flowears": {"const": FORMAT_VERSION, "description": "graph format version"},
            "doc": {"type": "string"},
            "seed": {"type": "integer", "description": "seed of every block's random generator"},
            "args": {"type": "object", "additionalProperties": {
                "anyOf": [{"type": "object", "properties": {"default": {}, "doc": {"type": "string"}},
                           "additionalProperties": False}, {"type": ["string", "number", "boolean", "null"]}]}},
            "blocks": {"type": "object", "propertyNames": {"pattern": "^[A-Za-z_][A-Za-z0-9_]*$"},
                       "additionalProperties": block_schema},
            "connect": {"type": "array", "items": {"type": "string", "pattern": "->"}},
            "ports": {"type": "object", "additionalProperties": {"type": "string",
                                                                 "pattern": r"^\w+\.\w+$"}},
        },
    }
