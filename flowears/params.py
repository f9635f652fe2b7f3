"""Parameter declarations: type, default, bounds, unit and doc, stated once on the block class.

Besides scalars, a parameter may be a typed list (``Param(list[float], length=2, ge=0, names=("alpha",
"beta"))``: each item converted and bounded, the count checked) or a typed mapping (``Param(dict[str,
float])``, or ``Param(dict, fields=SomeBlock)`` whose keys are another declaration's parameters, each
value converted by that parameter).  Everything is checked when the graph loads, and every bad item is
reported by its index or key.
"""

from __future__ import annotations

import importlib
import typing
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any


class _Required:
    def __repr__(self) -> str:
        return "REQUIRED"


REQUIRED: Any = _Required()

# what an item of each type is called in messages: (one, several)
_NOUNS = {float: ("number", "numbers"), int: ("integer", "integers"), str: ("string", "strings"),
          bool: ("true or false", "true/false values"), list: ("list", "lists"), dict: ("mapping", "mappings")}


class ParamError(ValueError):
    """A parameter value that does not fit its declaration; the message says what would.

    Parameters
    ----------
    message : str or list of str
        One problem, or several (e.g. one per bad item of a list); ``problems`` always holds the list.
    """

    def __init__(self, message: str | list[str]) -> None:
        self.problems = [message] if isinstance(message, str) else list(message)
        super().__init__("; ".join(self.problems))


@dataclass
class Param:
    """A block parameter.

    Parameters
    ----------
    type : type
        ``int``, ``float``, ``str``, ``bool``; a typed list ``list[float]`` (``list[int]``...) or mapping
        ``dict[str, float]``; untyped ``list`` or ``dict``; or a class with a
        ``from_param(value, resolve)`` classmethod (e.g. :class:`flowears.arrays.MicArray`),
        where ``resolve(path)`` turns a path written in the graph file into a real path.
    default : object
        Default value; omit for a required parameter.
    ge, gt, le, lt : float, optional
        Bounds for numbers (inclusive and exclusive); for a typed list or mapping, bounds of each item.
    choices : sequence, optional
        Allowed values (of each item, for a typed list).
    unit : str
        Physical unit shown in the reference (``"Hz"``, ``"s"``, ``"deg"``...), of each item for lists.
    doc : str
        One-line description.
    tunable : bool
        Whether the value may change while the graph runs (:meth:`flowears.block.Block.tune`, the
        monitor's live tuning): checked as in a graph file, applied between two batches.  Not for a
        parameter that sets a size (``bind``) or names an output: those are fixed once the graph checks.
    bind : str, optional
        Name of a size symbol this parameter sets (e.g. ``"Q"``).
    nullable : bool
        Whether ``null`` is allowed (meaning "derive it").
    output : {"", "file", "dir"}
        The value names a path the block writes (a file, or a folder of files); relative paths go to
        the run's output folder.  The run refuses outputs that would overwrite its inputs or an earlier
        run, and ``flowears check`` checks that they can be written (:mod:`flowears.outputs`).
    length : int or tuple of (int or None, int or None), optional
        Lists: the number of items, exactly or as ``(least, most)`` (``(1, None)``: not empty).
        Defaults to ``len(names)`` when ``names`` is given.
    names : tuple of str, optional
        Lists: what each item means (``("alpha", "beta")``), shown in messages and the reference.
    fields : mapping of str to Param, class, or str, optional
        Mappings: the allowed keys and how each value is converted: a mapping of parameters, a class
        with a ``params`` mapping (a block class), or ``"module:Class"`` for one imported on first use.
    exclude : tuple of str
        Keys of ``fields`` not allowed here (set on the declaring block itself).
    group : str
        The parameter group it belongs to (:mod:`flowears.groups`; set by ``Uses``), "" for none.
    ignored : str
        Why the block accepts this parameter of a shared group but does not use it ("" when it does).
    """

    type: Any
    default: Any = REQUIRED
    ge: float | None = None
    gt: float | None = None
    le: float | None = None
    lt: float | None = None
    choices: tuple | None = None
    unit: str = ""
    doc: str = ""
    tunable: bool = False
    bind: str | None = None
    nullable: bool = False
    output: str = ""
    length: int | tuple[int | None, int | None] | None = None
    names: tuple[str, ...] | None = None
    fields: Any = field(default=None, repr=False)
    exclude: tuple[str, ...] = ()
    group: str = ""
    ignored: str = ""
    name: str = field(default="", repr=False)

    def __post_init__(self) -> None:
        origin, args = typing.get_origin(self.type), typing.get_args(self.type)
        self.container: type | None = origin if origin in (list, dict) else \
            (self.type if self.type in (list, dict) else None)
        # a typed list or mapping converts each item with this scalar declaration (the bounds are its)
        item_type = args[0] if origin is list and args else args[1] if origin is dict and len(args) == 2 else None
        self.item: Param | None = None
        if item_type is not None:
            self.item = Param(item_type, ge=self.ge, gt=self.gt, le=self.le, lt=self.lt, choices=self.choices,
                              unit=self.unit)
        if self.names is not None:
            self.names = tuple(self.names)
            if self.length is None:
                self.length = len(self.names)
        if self.container is not list and (self.length is not None or self.names is not None):
            raise TypeError("length= and names= are for list parameters")
        if self.fields is not None and self.container is not dict:
            raise TypeError("fields= is for dict parameters")
        if self.tunable and (self.bind or self.output):
            raise TypeError("a parameter that sets a size (bind=) or names an output cannot be tunable=True")
        self._fields: dict[str, Param] | None = None

    def __set_name__(self, owner: type, name: str) -> None:
        self.name = name
        # a default that does not fit its own declaration is the block author's error: say so at import
        if self.container is not None and self.default not in (REQUIRED, None) and self.fields is None:
            try:
                self.convert(self.default)
            except ParamError as exc:
                raise TypeError(f"{owner.__name__}.{name}: default {self.default!r} {exc}") from None

    def __get__(self, obj: Any, objtype: type | None = None) -> Any:
        if obj is None:
            return self
        try:
            return obj._param_values[self.name]
        except (AttributeError, KeyError):
            raise AttributeError(f"parameter {self.name!r} is not set on this block") from None

    @property
    def required(self) -> bool:
        return self.default is REQUIRED

    def type_name(self) -> str:
        if self.container is list and self.item is not None:
            return f"list[{self.item.type_name()}]"
        if self.container is dict and self.item is not None:
            return f"dict[str, {self.item.type_name()}]"
        return getattr(self.type, "__name__", str(self.type))

    # -------------------------------------------------------------------------------------- lists
    def length_range(self) -> tuple[int | None, int | None]:
        """Least and most items of a list (``None``: unbounded)."""
        if self.length is None:
            return None, None
        if isinstance(self.length, int):
            return self.length, self.length
        return self.length[0], self.length[1]

    def _noun(self, count: int | None) -> str:
        t = self.item.container or self.item.type if self.item is not None else None
        one, many = _NOUNS.get(t, (self.item.type_name(), self.item.type_name() + "s") if self.item else
                               ("item", "items"))
        return one if count == 1 else many

    def count_text(self) -> str:
        """How many items of what, e.g. ``2 numbers [alpha, beta]`` or ``at least 1 number``."""
        lo, hi = self.length_range()
        if lo is not None and lo == hi:
            text = f"{lo} {self._noun(lo)}"
        elif lo is not None and hi is not None:
            text = f"{lo} to {hi} {self._noun(hi)}"
        elif lo is not None:
            text = f"at least {lo} {self._noun(lo)}"
        elif hi is not None:
            text = f"at most {hi} {self._noun(hi)}"
        else:
            text = self._noun(None)
        return text + (f" [{', '.join(self.names)}]" if self.names else "")

    def _convert_list(self, value: Any, resolve: Any) -> list:
        if not isinstance(value, list | tuple):
            raise ParamError(f"needs a list of {self.count_text()}, got {value!r}")
        lo, hi = self.length_range()
        if (lo is not None and len(value) < lo) or (hi is not None and len(value) > hi):
            raise ParamError(f"needs {self.count_text()}, got {len(value)} ({list(value)!r})")
        if self.item is None:
            return list(value)
        out, problems = [], []
        for i, v in enumerate(value):
            try:
                out.append(self.item.convert(v, resolve))
            except ParamError as exc:
                label = f"item {i}" + (f" ({self.names[i]})" if self.names and i < len(self.names) else "")
                problems += [f"{label} {m}" for m in exc.problems]
        if problems:
            raise ParamError(problems)
        return out

    # ----------------------------------------------------------------------------------- mappings
    def _fields_source(self) -> Any:
        source = self.fields
        if isinstance(source, str):  # "module:Class", imported on first use (no import cycle at load)
            module, _, attr = source.partition(":")
            source = getattr(importlib.import_module(module), attr)
        return source

    def field_params(self) -> dict[str, Param] | None:
        """The allowed keys of a mapping and their declarations (``None``: any key)."""
        if self.fields is None:
            return None
        if self._fields is None:
            source = self._fields_source()
            params = source if isinstance(source, Mapping) else source.params
            self._fields = {k: p for k, p in params.items() if k not in self.exclude}
        return self._fields

    def fields_owner(self) -> str:
        """What the keys of ``fields`` are the parameters of, for messages."""
        source = self._fields_source()
        if isinstance(source, Mapping):
            return repr(self.name)
        if getattr(source, "_registered_name", ""):    # resolved by the registry: its graph-file name
            return source.type_name
        from flowears.registry import library_name

        return library_name(source) or getattr(source, "type_name", "") or source.__name__

    def _convert_dict(self, value: Any, resolve: Any) -> dict:
        if not isinstance(value, dict):
            raise ParamError(f"needs a mapping, got {value!r}")
        fields = self.field_params()
        out, problems = {}, []
        for key, v in value.items():
            decl = self.item
            if fields is not None:
                decl = fields.get(key)
                if decl is None:
                    problems.append(self._unknown_key(key, fields))
                    continue
            if decl is None:
                out[key] = v
                continue
            try:
                out[key] = decl.convert(v, resolve)
            except ParamError as exc:
                problems += [f"key {key!r} {m}" for m in exc.problems]
        if problems:
            raise ParamError(problems)
        return out

    def _unknown_key(self, key: Any, fields: dict[str, Param]) -> str:
        from flowears.diagnostics import did_you_mean

        if key in self.exclude:
            return f"key {key!r} is set by the block itself: give {key} as its own parameter, not in {self.name}"
        owner = self.fields_owner()
        hint = did_you_mean(key, fields) or f"keys: {', '.join(fields)}"
        return f"key {key!r} is not a parameter of {owner} ({hint})"

    # ---------------------------------------------------------------------------------- converting
    def convert(self, value: Any, resolve: Any = None) -> Any:
        """Check and convert a value from a graph file; raise :class:`ParamError` if it does not fit."""
        if value is None:
            if self.nullable or self.default is None:
                return None
            raise ParamError(f"needs a {self.type_name()}, got null")
        if self.container is list:
            return self._convert_list(value, resolve)
        if self.container is dict:
            return self._convert_dict(value, resolve)
        t = self.type
        if hasattr(t, "from_param"):
            return t.from_param(value, resolve)
        if t is bool:
            if not isinstance(value, bool):
                raise ParamError(f"needs true or false, got {value!r}")
        elif t is int:
            if isinstance(value, bool) or not isinstance(value, int):
                if isinstance(value, float) and value.is_integer():
                    value = int(value)
                else:
                    raise ParamError(f"needs an integer, got {value!r}")
        elif t is float:
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise ParamError(f"needs a number, got {value!r}")
            value = float(value)
            if value != value:
                raise ParamError("needs a number, got NaN")
        elif t is str:
            if not isinstance(value, str):
                if isinstance(value, int | float) and not isinstance(value, bool):
                    value = str(value)
                else:
                    raise ParamError(f"needs a string, got {value!r}")
        if self.choices is not None and value not in self.choices:
            raise ParamError(f"must be one of {', '.join(map(repr, self.choices))}; got {value!r}")
        if isinstance(value, int | float) and not isinstance(value, bool):
            for bound, ok, word in ((self.ge, lambda v, b: v >= b, ">="), (self.gt, lambda v, b: v > b, ">"),
                                    (self.le, lambda v, b: v <= b, "<="), (self.lt, lambda v, b: v < b, "<")):
                if bound is not None and not ok(value, bound):
                    unit = f" {self.unit}" if self.unit else ""
                    raise ParamError(f"must be {word} {bound}{unit}; got {value}{unit}")
        return value

    def bounds_text(self) -> str:
        """Bounds, choices, and for lists and mappings their items, as the reference shows them."""
        if self.container is list:
            lo, hi = self.length_range()
            parts = [self.count_text()] if (lo, hi) != (None, None) or self.names else []
            if self.item is not None and self.item.bounds_text():
                parts.append("each " + self.item.bounds_text())
            return "; ".join(parts)
        if self.container is dict:
            fields = self.field_params()
            if fields is not None:
                return f"keys: {', '.join(fields)} (parameters of {self.fields_owner()})"
            return "each " + self.item.bounds_text() if self.item is not None and self.item.bounds_text() else ""
        parts = []
        for bound, word in ((self.ge, ">="), (self.gt, ">"), (self.le, "<="), (self.lt, "<")):
            if bound is not None:
                parts.append(f"{word} {bound}")
        if self.choices is not None:
            parts.append("one of " + ", ".join(map(str, self.choices)))
        return ", ".join(parts)
