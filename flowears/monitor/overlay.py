"""Overlay files: parameter values saved from the monitor's tuning, applied to a graph like ``--set``.

An overlay is the ``--set`` values of a run as YAML::

    flowears: 1
    graph: graphs/manyears.yaml      # what it was tuned on (informative)
    set:
      loc.e_t: 0.002
      sep.mu: 0.08

``flowears run GRAPH --overlay tuned.yaml`` and ``flowears check GRAPH --overlay tuned.yaml`` read it;
every value is checked as if the graph file held it, and a problem is reported at its line in the overlay.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

from flowears.diagnostics import Collector, GraphError, Pos
from flowears.yamlpos import TextFileError, YMap, key_pos_of, load_yaml, pos_of, read_text

TOP_KEYS = ("flowears", "graph", "set")


class OverlayError(GraphError):
    """An overlay file that cannot be read; each problem has its file:line:col."""


def read_overlay(path: str | Path) -> tuple[dict[str, Any], dict[str, Pos]]:
    """The ``block.param`` values of an overlay file and where each is written.

    Returns
    -------
    sets : dict of str to object
        As ``--set`` gives them.
    positions : dict of str to Pos
        The position of each value in the file, for messages.

    Raises
    ------
    OverlayError
        The file is not an overlay (with the line and column of each problem).
    """
    path = Path(path)
    try:
        text = read_text(path, "overlay file")
    except TextFileError as exc:  # missing, a folder, not text: say what it is
        errors = Collector()
        errors.error(str(exc), Pos(str(path), exc.line or 1, exc.col or 1), exc.hint)
        raise OverlayError(errors.items) from None
    return read_overlay_text(text, str(path))


def read_overlay_text(text: str, shown: str) -> tuple[dict[str, Any], dict[str, Pos]]:
    """:func:`read_overlay` of text (``shown``: the file name for messages)."""
    from flowears.diagnostics import did_you_mean

    errors = Collector()
    try:
        data = load_yaml(text, shown)
    except GraphError as exc:
        raise OverlayError(exc.diagnostics) from None
    if not isinstance(data, YMap):
        raise _one("an overlay is a mapping with 'set:' (block.param: value)", Pos(shown, 1, 1))
    for key in data:
        if key not in TOP_KEYS:
            errors.error(f"unknown key {key!r} in an overlay", key_pos_of(data, key),
                         did_you_mean(str(key), TOP_KEYS) or f"keys: {', '.join(TOP_KEYS)}")
    if "flowears" in data and data["flowears"] != 1:
        errors.error(f"overlay format {data['flowears']!r} is not known (this flowears reads 1)",
                     pos_of(data, "flowears"))
    values = data.get("set")
    sets: dict[str, Any] = {}
    positions: dict[str, Pos] = {}
    if values is None:
        values = YMap()
    if not isinstance(values, dict):
        errors.error("'set:' must map block.param to a value", pos_of(data, "set"))
        values = YMap()
    for key, value in values.items():
        node_id, _, param = str(key).rpartition(".")
        if not node_id or not param:
            errors.error(f"{key!r}: write block.param: value (e.g. loc.e_t: 0.002)", key_pos_of(values, key))
            continue
        sets[str(key)] = value
        positions[str(key)] = pos_of(values, key) or Pos(shown, 1, 1)
    if errors:
        raise OverlayError(errors.items)
    return sets, positions


def _one(message: str, pos: Pos) -> OverlayError:
    errors = Collector()
    errors.error(message, pos)
    return OverlayError(errors.items)


def overlay_text(sets: dict[str, Any], graph: str = "") -> str:
    """The YAML of an overlay holding ``sets`` (``block.param`` -> value)."""
    head = "# flowears overlay: apply with  flowears run GRAPH --overlay FILE  (flowears check takes it too)\n"
    data: dict[str, Any] = {"flowears": 1}
    if graph:
        data["graph"] = str(graph)
    data["set"] = {k: _plain(v) for k, v in sorted(sets.items())}
    return head + yaml.safe_dump(data, sort_keys=False, default_flow_style=False)


def write_overlay(path: str | Path, sets: dict[str, Any], graph: str = "") -> Path:
    """Write an overlay file (see :func:`overlay_text`)."""
    path = Path(path)
    path.write_text(overlay_text(sets, graph))
    return path


def _plain(value: Any) -> Any:
    """A value YAML can write plainly (numpy scalars and tuples become numbers and lists)."""
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    if hasattr(value, "item") and callable(value.item):
        return value.item()
    return value
