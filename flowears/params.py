"""Parameter declarations: type, default, bounds, unit and doc, stated once on the block class."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any


class _Required:
    def __repr__(self) -> str:
        return "REQUIRED"


REQUIRED: Any = _Required()


class ParamError(ValueError):
    """A parameter value that does not fit its declaration; the message says what would."""


@dataclass
class Param:
    """A block parameter.

    Parameters
    ----------
    type : type
        ``int``, ``float``, ``str``, ``bool``, ``list``, ``dict``, or a class with a
        ``from_param(value, resolve)`` classmethod (e.g. :class:`flowears.arrays.MicArray`),
        where ``resolve(path)`` turns a path written in the graph file into a real path.
    default : object
        Default value; omit for a required parameter.
    ge, gt, le, lt : float, optional
        Bounds for numbers (inclusive and exclusive).
    choices : sequence, optional
        Allowed values.
    unit : str
        Physical unit shown in the reference (``"Hz"``, ``"s"``, ``"deg"``...).
    doc : str
        One-line description.
    tunable : bool
        Whether the value may change while the graph runs.
    bind : str, optional
        Name of a size symbol this parameter sets (e.g. ``"Q"``).
    nullable : bool
        Whether ``null`` is allowed (meaning "derive it").
    output : {"", "file", "dir"}
        The value names a path the block writes (a file, or a folder of files); relative paths go to
        the run's output folder.  The run refuses outputs that would overwrite its inputs or an earlier
        run, and ``flowears check`` checks that they can be written (:mod:`flowears.outputs`).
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
    name: str = field(default="", repr=False)

    def __set_name__(self, owner: type, name: str) -> None:
        self.name = name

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
        return getattr(self.type, "__name__", str(self.type))

    def convert(self, value: Any, resolve: Any = None) -> Any:
        """Check and convert a value from a graph file; raise :class:`ParamError` if it does not fit."""
        if value is None:
            if self.nullable or self.default is None:
                return None
            raise ParamError(f"needs a {self.type_name()}, got null")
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
        elif t is str:
            if not isinstance(value, str):
                if isinstance(value, int | float) and not isinstance(value, bool):
                    value = str(value)
                else:
                    raise ParamError(f"needs a string, got {value!r}")
        elif t is list:
            if not isinstance(value, list):
                raise ParamError(f"needs a list, got {value!r}")
        elif t is dict:
            if not isinstance(value, dict):
                raise ParamError(f"needs a mapping, got {value!r}")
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
        parts = []
        for bound, word in ((self.ge, ">="), (self.gt, ">"), (self.le, "<="), (self.lt, "<")):
            if bound is not None:
                parts.append(f"{word} {bound}")
        if self.choices is not None:
            parts.append("one of " + ", ".join(map(str, self.choices)))
        return ", ".join(parts)
