"""The block API: ports and parameters declared once on the class, and a small lifecycle.

A block's life: ``__init__(**params)`` validates parameters (each against its declaration, then together
in :meth:`Block.check_params`); the checker calls
``derive(meta)`` and ``sizes(meta)`` to learn what it outputs; the scheduler
calls ``start(ctx)`` once, ``process(**inputs)`` for every batch of T frames,
``reset()`` to return to the initial state, and ``stop()`` at the end (also
after an error or Ctrl-C, so files are closed complete).
"""

from __future__ import annotations

import copy
import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from flowears.groups import Uses
from flowears.params import REQUIRED, Param, ParamError
from flowears.ports import In, Out, Port


@dataclass(frozen=True)
class StreamMeta:
    """Stream metadata that travels along edges; derived, never repeated in graph files.

    Attributes
    ----------
    sample_rate : float or None
        Sampling rate of the audio the stream comes from, Hz.
    hop : int or None
        Samples between consecutive frames.
    frame_length : int or None
        Analysis frame length N, samples (None before the STFT).
    window : str or None
        Analysis window name.
    delay : int
        Latency of this stream relative to the input timeline, samples.
    array : object or None
        Microphone array geometry (:class:`flowears.arrays.MicArray`) when known.
    total_frames : int or None
        Frames the source will produce, when known (files), for progress reports.
    origins : dict
        For each field set, a text saying where its value came from.
    """

    sample_rate: float | None = None
    hop: int | None = None
    frame_length: int | None = None
    window: str | None = None
    delay: int = 0
    array: Any = None
    total_frames: int | None = None
    origins: dict = field(default_factory=dict, compare=False, hash=False)

    def with_(self, origin: str, **changes: Any) -> StreamMeta:
        """A copy with some fields changed, each recorded as coming from ``origin``."""
        origins = dict(self.origins)
        for key in changes:
            origins[key] = origin
        return dataclasses.replace(self, origins=origins, **changes)

    @property
    def frame_rate(self) -> float | None:
        if self.sample_rate is None or not self.hop:
            return None
        return self.sample_rate / self.hop


class BlockError(RuntimeError):
    """An error raised by a block with a message meant for the user."""


class Block:
    """Base class of every block.

    Subclasses declare ports with :class:`~flowears.ports.In` and
    :class:`~flowears.ports.Out` and parameters with :class:`~flowears.params.Param`
    as class attributes.  The first declared input and output are the default
    ports used by chains (``a -> b``).
    """

    inputs: ClassVar[dict[str, In]] = {}
    outputs: ClassVar[dict[str, Out]] = {}
    params: ClassVar[dict[str, Param]] = {}
    groups: ClassVar[dict[str, Uses]] = {}   # parameter groups by attribute name (flowears.groups)
    type_name: ClassVar[str] = ""
    # Relative CPU time per frame at typical settings (a window-and-FFT is about 1): the scheduler
    # balances the pipeline stages of a multi-process run with it (flowears.stages).  Only speed
    # depends on it, never results.
    cost: ClassVar[float] = 1.0

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        ports: list[Port] = []
        params: dict[str, Param] = {}
        groups: dict[str, Uses] = {}
        for klass in reversed(cls.__mro__):
            for name, value in vars(klass).items():
                if isinstance(value, Port):
                    ports = [p for p in ports if p.name != name] + [value]
                elif isinstance(value, Param):
                    params[name] = value
                elif isinstance(value, Uses):
                    groups[name] = value
                    for pname, decl in value.block_params().items():
                        if pname in params and params[pname].group != name:
                            raise TypeError(f"{cls.__name__}: parameter {pname!r} of group {name!r} is "
                                            f"declared twice")
                        params[pname] = decl
        cls.groups = groups
        for pname, decl in params.items():  # group parameters read as the block's own too (self.f_high)
            if decl.group and not isinstance(cls.__dict__.get(pname), Param):
                setattr(cls, pname, decl)
        ports.sort(key=lambda p: p.order)
        cls.inputs = {p.name: p for p in ports if isinstance(p, In)}
        cls.outputs = {p.name: p for p in ports if isinstance(p, Out)}
        cls.params = params
        if not cls.__dict__.get("type_name"):
            cls.type_name = cls.__name__

    def __init__(self, _resolve: Any = None, **values: Any) -> None:
        self._param_values: dict[str, Any] = {}
        self._resolver = _resolve
        problems: list[tuple[str, str]] = []
        for name in values:
            if name not in self.params:
                problems.append((name, "unknown parameter"))
        for name, decl in self.params.items():
            if name in values:
                try:
                    self._param_values[name] = decl.convert(values[name], _resolve)
                except ParamError as exc:
                    problems += [(name, m) for m in exc.problems]
            elif decl.required:
                problems.append((name, "is required" + (f" ({decl.doc})" if decl.doc else "")))
            else:
                self._param_values[name] = decl.default
        if not problems:  # the cross-checks may read every value: only once each is valid
            self._groups = {name: uses.build(self._param_values) for name, uses in self.groups.items()}
            problems = [p for group in self._groups.values() for p in group.check()]
            if not problems:
                problems = list(self.check_params())
        if problems:
            raise ParamProblems(problems)
        self.ctx: RunContext | None = None

    def check_params(self) -> list[tuple[str, str]]:
        """Problems between parameter values that no single declaration can see (default: none).

        Called by ``__init__`` once every value is converted; ``flowears check`` reports each problem
        at its parameter's file:line:col.  What needs the stream (its rate, the array) belongs in
        :meth:`derive`, which may raise :class:`ParamProblems` for the same effect.

        Returns
        -------
        list of (str, str)
            ``(parameter name, message)``; the message follows ``parameter 'name'`` in the report,
            e.g. ``("f_low", "must be below f_high (4000 Hz); got 6000 Hz")``.
        """
        return []

    # ----------------------------------------------------------------- checking
    def derive(self, meta: StreamMeta) -> StreamMeta:
        """Metadata of the outputs from that of the inputs (default: unchanged).

        Sources receive an empty :class:`StreamMeta` and must fill it.
        """
        return meta

    def sizes(self, meta: StreamMeta) -> dict[str, int]:
        """Size symbols this block determines itself (e.g. ``{"K": N // 2 + 1}``)."""
        return {}

    # ------------------------------------------------------------------ running
    def start(self, ctx: RunContext) -> None:
        """Prepare to run: precompute tables, open files.  Called once after checking."""

    def process(self, **inputs: np.ndarray) -> dict[str, np.ndarray]:
        """Process a batch of T >= 0 frames (leading axis) and return every output port.

        The result must not depend on how the frames were batched.
        """
        raise NotImplementedError(f"{type(self).__name__}.process is not written")

    def reset(self) -> None:
        """Return to the state right after :meth:`start` (default: start again)."""
        if self.ctx is not None:
            self.start(self.ctx)

    def stop(self) -> None:
        """Release resources; outputs written so far must be complete and valid."""

    # --------------------------------------------------------------- utilities
    def find_file(self, path: str) -> Any:
        """An input path written in the graph: looked up beside the graph file, then in the working
        folder, then in the flowears folder; ``None`` when it is nowhere."""
        from flowears.paths import find_data_file

        if self._resolver is not None:
            return self._resolver(path)
        return find_data_file(path)

    def param_values(self) -> dict[str, Any]:
        return dict(self._param_values)

    # ------------------------------------------------------------- live tuning
    @classmethod
    def tunable_params(cls) -> dict[str, Param]:
        """The parameters declared ``tunable=True``: those :meth:`tune` may change while the graph runs."""
        return {name: decl for name, decl in cls.params.items() if decl.tunable and not decl.ignored}

    def check_tuning(self, changes: Mapping[str, Any]) -> dict[str, Any]:
        """Convert and check a change of tunable parameters, without applying it.

        The checks are a graph file's: each value against its declaration, then the parameter groups'
        :meth:`~flowears.groups.Group.check` and :meth:`check_params` on the values as they would be.
        The block itself is left untouched (the checks run on a shallow copy), so another thread may
        call this while the block runs.

        Parameters
        ----------
        changes : mapping of str to object
            New values by parameter name, as a graph file would give them.

        Returns
        -------
        dict
            The converted values.

        Raises
        ------
        ParamProblems
            Every problem, ``(parameter, message)``, the messages ``flowears check`` would print.
        """
        from flowears.diagnostics import did_you_mean

        problems: list[tuple[str, str]] = []
        converted: dict[str, Any] = {}
        for name, value in changes.items():
            decl = self.params.get(name)
            if decl is None:
                hint = did_you_mean(name, self.params)
                problems.append((name, "unknown parameter" + (f"; {hint}" if hint else "")))
            elif not decl.tunable or decl.ignored:
                problems.append((name, "is not tunable while running (give it with --set and run again)"))
            else:
                try:
                    converted[name] = decl.convert(value, self._resolver)
                except ParamError as exc:
                    problems += [(name, m) for m in exc.problems]
        if problems:
            raise ParamProblems(problems)
        probe = copy.copy(self)
        probe._param_values = {**self._param_values, **converted}
        probe._groups = {name: uses.build(probe._param_values) for name, uses in self.groups.items()}
        problems = [p for group in probe._groups.values() for p in group.check()]
        if not problems:
            problems = list(probe.check_params())
        if problems:
            raise ParamProblems(problems)
        return converted

    def tune(self, changes: Mapping[str, Any]) -> dict[str, Any]:
        """Change tunable parameters of a running block, all or none (the scheduler calls it between batches).

        Checked as :meth:`check_tuning` does; then the values and groups are replaced and
        :meth:`retuned` is told what changed.

        Returns
        -------
        dict
            The parameters whose value changed, with their new values.

        Raises
        ------
        ParamProblems
            Nothing was changed.
        """
        converted = self.check_tuning(changes)
        changed = {k: v for k, v in converted.items() if self._param_values.get(k) != v}
        if changed:
            values = {**self._param_values, **changed}
            self._groups = {name: uses.build(values) for name, uses in self.groups.items()}
            self._param_values = values
            if self.ctx is not None:  # before start there is nothing derived to update
                self.retuned(changed)
        return changed

    def retuned(self, changed: dict[str, Any]) -> None:
        """Tunable parameters changed between two batches (``changed``: name -> new value).

        Blocks that read their parameters in :meth:`process` need nothing here; a block that derived
        something from one in :meth:`start` (a table, a constant handed to its algorithm object)
        updates it here, keeping its state (adaptive filters, noise estimates) as it is.
        """

    def set_param(self, name: str, value: Any) -> None:
        """Change one tunable parameter while running (:meth:`tune` with one value)."""
        self.tune({name: value})


class Source(Block):
    """A block without inputs that produces frames (files, devices, generators).

    Implement :meth:`read` instead of :meth:`process`.
    """

    def read(self, max_frames: int) -> dict[str, np.ndarray] | None:
        """Return up to ``max_frames`` frames for every output, or ``None`` at end of input."""
        raise NotImplementedError

    @property
    def samples_read(self) -> int:
        """Real input samples produced so far (excluding end-of-input padding)."""
        return getattr(self, "_samples_read", 0)

    @property
    def exhausted(self) -> bool:
        """Whether the last real sample has been read (a file at its end; default: not known until
        :meth:`read` returns ``None``).  The scheduler then marks the input finished before the blocks
        see the last batch, so sinks write no padding past the input's end."""
        return False


class ParamProblems(BlockError):
    """Every bad parameter at once: ``[(name, message)]``.

    Raised by ``Block.__init__`` (declarations and :meth:`Block.check_params`) and by a block's
    ``derive`` for problems that need the stream; the checker reports each at its parameter's position.
    """

    def __init__(self, problems: list[tuple[str, str]]) -> None:
        super().__init__("; ".join(f"parameter {n!r} {m}" for n, m in problems))
        self.problems = list(problems)


@dataclass
class RunContext:
    """What a running block may ask of the scheduler.

    Attributes
    ----------
    block_id : str
        The block's id in the graph (namespaced for subgraphs).
    inputs, outputs : dict of str to StreamMeta
        Metadata of each connected input and of each output.
    sizes : dict of str to int
        Resolved size symbols of the block's ports.
    seed : int
        Graph seed; use :meth:`rng` for random numbers so runs repeat.
    output_dir : pathlib.Path
        Where relative output paths go.
    clock : Clock
        Counts of frames and real input samples so far.
    report : object or None
        The run's reporter (None in tests): blocks may print notices through it.
    input_kinds : dict of str to str
        Kind of what arrives at each connected input (useful for ``any`` inputs).
    """

    block_id: str
    inputs: dict[str, StreamMeta]
    outputs: dict[str, StreamMeta]
    sizes: dict[str, int]
    seed: int
    output_dir: Any
    clock: Clock
    report: Any = None
    input_kinds: dict = field(default_factory=dict)

    @property
    def meta(self) -> StreamMeta:
        """The metadata of the first input, or of the first output for sources."""
        for group in (self.inputs, self.outputs):
            for value in group.values():
                return value
        return StreamMeta()

    def rng(self) -> np.random.Generator:
        """A generator seeded from the graph seed and this block's id."""
        key = [self.seed] + [ord(c) for c in self.block_id]
        return np.random.default_rng(key)

    def output_path(self, path: str) -> Any:
        from pathlib import Path

        p = Path(path)
        return p if p.is_absolute() else Path(self.output_dir) / p


@dataclass
class Clock:
    """Progress of a run, shared by all blocks."""

    frames: int = 0
    input_samples: int = 0
    finished_input: bool = False


__all__ = ["Block", "Source", "StreamMeta", "RunContext", "Clock", "BlockError", "ParamProblems",
           "Param", "REQUIRED"]
