"""Typed parameter groups: a few related settings declared once, checked together, passed as one object.

A group is a small class whose parameters are :class:`~flowears.params.Param` class attributes, e.g. the
frequency band of a localizer::

    class Band(Group):
        '''The frequencies localized.'''
        f_low = Param(float, default=100.0, ge=0, unit="Hz", doc="lowest frequency")
        f_high = Param(float, default=4000.0, gt=0, unit="Hz", doc="highest frequency")

        def check(self):
            return [("f_low", f"must be below f_high ({self.f_high:g} Hz)")] if self.f_low >= self.f_high else []

A block takes it with :class:`Uses`: ``band = Uses(Band)``.  Graph files keep writing the group's
parameters as the block's own (``f_high: 6000``, ``--set loc.f_high=5000``), so every block of a family
that uses the same groups accepts the same lines, and swapping one for another is a change of ``type:``.
Each value is converted and bounded by its declaration when the graph loads, :meth:`Group.check` then
sees them together, and every problem is reported at its parameter's file:line:col.  The block reads
``self.band``: a frozen ``Band`` with ``f_low`` and ``f_high``, handed as it is to the algorithm
(``srp_phat(..., band=self.band)``), which never sees a dict or a list of positional numbers.

Groups are plain Python too: ``Band(f_high=6000)`` checks its values the same way and raises
:class:`~flowears.params.ParamError` naming the bad ones.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any, ClassVar

from flowears.params import REQUIRED, Param, ParamError


class Group:
    """Base class of parameter groups; subclasses declare :class:`Param` class attributes.

    Instances are immutable; :meth:`replace` makes a changed copy.
    """

    params: ClassVar[dict[str, Param]] = {}

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        params: dict[str, Param] = {}
        for klass in reversed(cls.__mro__):
            for name, value in vars(klass).items():
                if isinstance(value, Param):
                    params[name] = value
        cls.params = params

    def __init__(self, _resolve: Any = None, **values: Any) -> None:
        problems: list[str] = []
        converted: dict[str, Any] = {}
        for name in values:
            if name not in self.params:
                problems.append(f"{type(self).__name__} has no parameter {name!r} "
                                f"(it has {', '.join(self.params)})")
        for name, decl in self.params.items():
            if name in values:
                try:
                    converted[name] = decl.convert(values[name], _resolve)
                except ParamError as exc:
                    problems += [f"{name} {m}" for m in exc.problems]
            elif decl.required:
                problems.append(f"{name} is required")
            else:
                converted[name] = decl.default
        object.__setattr__(self, "_values", converted)
        if not problems:
            problems = [f"{name} {message}" for name, message in self.check()]
        if problems:
            raise ParamError(problems)

    @classmethod
    def trusted(cls, values: Mapping[str, Any]) -> Group:
        """A group from values already converted and checked (by the block that declares it)."""
        group = object.__new__(cls)
        object.__setattr__(group, "_values", {name: values[name] for name in cls.params})
        return group

    def check(self) -> list[tuple[str, str]]:
        """Problems between this group's values: ``(parameter name, message)`` (default: none)."""
        return []

    def __getattr__(self, name: str) -> Any:
        try:
            return object.__getattribute__(self, "_values")[name]
        except KeyError:
            raise AttributeError(f"{type(self).__name__} has no parameter {name!r}") from None

    def __setattr__(self, name: str, value: Any) -> None:
        raise dataclasses.FrozenInstanceError(f"{type(self).__name__} is immutable; use .replace({name}=...)")

    def asdict(self) -> dict[str, Any]:
        """The values by parameter name."""
        return dict(self._values)

    def replace(self, **changes: Any) -> Group:
        """A copy with some values changed (converted and checked)."""
        return type(self)(**{**self._values, **changes})

    def __eq__(self, other: object) -> bool:
        return type(other) is type(self) and other._values == self._values

    def __hash__(self) -> int:
        return hash((type(self), tuple(repr(v) for v in self._values.values())))

    def __repr__(self) -> str:
        return f"{type(self).__name__}({', '.join(f'{k}={v!r}' for k, v in self._values.items())})"


class Uses:
    """Declares that a block takes a parameter group: its parameters become the block's own.

    Parameters
    ----------
    group : type of Group
    defaults : dict, optional
        Other defaults for this block (e.g. ``{"f_high": 6000.0}``); each is checked by its declaration.
    ignored : dict of str to str, optional
        Parameters of the group this block accepts but does not use, each with the reason, so that a
        graph written for a sibling of the family still loads (e.g. a model only the Kalman filter
        has); shown in ``flowears blocks`` and the reference.
    """

    def __init__(self, group: type[Group], defaults: Mapping[str, Any] | None = None,
                 ignored: Mapping[str, str] | None = None) -> None:
        self.group = group
        self.defaults = dict(defaults or {})
        self.ignored = dict(ignored or {})
        unknown = (set(self.defaults) | set(self.ignored)) - set(group.params)
        if unknown:
            raise TypeError(f"Uses({group.__name__}): no parameter {', '.join(sorted(unknown))} in the group")
        self.name = ""

    def __set_name__(self, owner: type, name: str) -> None:
        self.name = name

    def block_params(self) -> dict[str, Param]:
        """The group's parameters as the block declares them (its defaults and ignores applied)."""
        out = {}
        for name, decl in self.group.params.items():
            changes: dict[str, Any] = {"group": self.name}
            if name in self.defaults:
                decl.convert(self.defaults[name])  # a default that does not fit is the block author's error
                changes["default"] = self.defaults[name]
            if name in self.ignored:
                changes["ignored"] = self.ignored[name]
            copy = dataclasses.replace(decl, **changes)
            copy.name = name
            out[name] = copy
        return out

    def __get__(self, obj: Any, objtype: type | None = None) -> Any:
        if obj is None:
            return self
        groups = obj.__dict__.get("_groups")
        if groups is None or self.name not in groups:
            raise AttributeError(f"group {self.name!r} is not built on this block")
        return groups[self.name]

    def build(self, values: Mapping[str, Any]) -> Group:
        return self.group.trusted(values)


def group_problems(uses: Uses, values: Mapping[str, Any]) -> list[tuple[str, str]]:
    """What :meth:`Group.check` finds in a block's values for ``uses``' group."""
    return list(uses.build(values).check())


__all__ = ["Group", "Uses", "REQUIRED"]
