"""Live tuning: the tunable parameters of a graph as the page lists them, and the log of changes."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from flowears.scheduler import Retune


def describe_tunables(checked: Any) -> list[dict[str, Any]]:
    """Every tunable parameter of the graph's blocks, with its value, unit, bounds and doc.

    Returns
    -------
    list of dict
        ``{block, type, param, kind, value, default, unit, bounds, doc, ge, gt, le, lt, choices, group}``
        in the graph's order; ``kind`` is the declared type's name (``float``, ``list[float]``...).
    """
    out = []
    for b in checked.order:
        block = checked.blocks[b]
        values = block.param_values()
        for name, decl in block.tunable_params().items():
            out.append({"block": b, "type": block.type_name, "param": name, "kind": decl.type_name(),
                        "value": _plain(values[name]), "default": _plain(decl.default), "unit": decl.unit,
                        "bounds": decl.bounds_text(), "doc": decl.doc, "ge": decl.ge, "gt": decl.gt,
                        "le": decl.le, "lt": decl.lt,
                        "choices": list(decl.choices) if decl.choices is not None else None,
                        "group": decl.group})
    return out


@dataclass
class TuningLog:
    """The changes applied while the graph ran, one entry per parameter, in the order applied."""

    entries: list[dict[str, Any]] = field(default_factory=list)
    refused: list[dict[str, Any]] = field(default_factory=list)

    def add(self, retune: Retune, t: float) -> list[dict[str, Any]]:
        """Record an applied or refused :class:`~flowears.scheduler.Retune` (``t``: its frame's time, s).

        Returns
        -------
        list of dict
            The new entries of applied changes: ``{frame, t, block, param, value, previous}``.
        """
        if retune.error:
            self.refused.append({"frame": retune.frame, "block": retune.block, "changes": _plain(retune.changes),
                                 "error": retune.error})
            return []
        new = [{"frame": retune.frame, "t": round(t, 6), "block": retune.block, "param": name,
                "value": _plain(value), "previous": _plain((retune.previous or {}).get(name))}
               for name, value in (retune.applied or {}).items()]
        self.entries.extend(new)
        return new

    def overlay_sets(self) -> dict[str, Any]:
        """The last value of each parameter changed, as ``--set`` keys (``block.param``)."""
        return {f"{e['block']}.{e['param']}": e["value"] for e in self.entries}


def _plain(value: Any) -> Any:
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    if hasattr(value, "item") and callable(value.item):
        return value.item()
    if value is not None and not isinstance(value, bool | int | float | str):
        return str(value)
    return value
