"""The scheduler: runs a checked graph frame-synchronously, in topological order.

Each step reads a batch of up to ``batch`` frames from the sources and hands
every block that batch once.  File runs cut the blocks into pipeline stages, one
process per core (:mod:`flowears.stages`); each block still sees its batches in
order, so results do not depend on the process count.  Live runs use one process.
At the end of input it feeds zero frames until the longest processing delay has
drained, so sinks can write every input sample, and then stops every block.
Ctrl-C (SIGINT), SIGTERM (``kill``, systemd, ``docker stop``, a ROS launch) and SIGHUP (a closed
terminal) all finish the current batch and stop the same way, so every output file is complete and
valid; a second signal stops at once (the files are still closed).
"""

from __future__ import annotations

import math
import os
import signal
import sys
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from flowears.block import BlockError, Clock, ParamProblems, RunContext, Source
from flowears.check import CheckedGraph
from flowears.diagnostics import did_you_mean
from flowears.progress import LiveMonitor, Progress
from flowears.stages import (
    BatchHeader,
    CorePinning,
    StagePlan,
    StageProcess,
    data_pipe,
    fork_available,
    keep_freed_memory,
    plan_stages,
    send,
)

LIVE_CATCH_UP = 16  # hops a live source may hand over at once when processing fell behind
PACED_BATCH = 0.05  # seconds of audio per batch of a --pace run: the page follows in steps this small
STOP_SIGNALS = tuple(getattr(signal, name) for name in ("SIGINT", "SIGTERM", "SIGHUP") if hasattr(signal, name))


class RunError(RuntimeError):
    """A run that could not start or that a block ended; the message names the block."""


@dataclass
class BlockProfile:
    """Time a block spent, in seconds, over ``calls`` calls."""

    seconds: float = 0.0
    calls: int = 0


@dataclass
class RunResult:
    """What a run produced and measured.

    Attributes
    ----------
    taps : dict of str to numpy.ndarray
        Each tapped port (``"block.port"``): its frames concatenated, leading axis T.
    frames : int
        Frames processed (including the drain at the end).
    input_samples : int
        Real input samples read.
    audio_seconds, wall_seconds : float
        Input duration and the run's wall-clock time (after every block started).
    setup_seconds : float
        Time the blocks' ``start`` took (tables, files), not counted in the real-time factor.
    stages : list of list of str
        The blocks of each pipeline stage (one process each; one stage: everything in one process).
        Block times in ``profile`` are wall-clock seconds inside the block's own process; with
        several stages they add up to more than the run's wall time, and ``"(scheduler)"`` holds
        the main process's time outside its blocks, waits for the next stage included.
    profile : dict of str to BlockProfile
        Time per block; ``"(scheduler)"`` holds the scheduler's own time.
    interrupted : bool
        Whether a signal (Ctrl-C, SIGTERM, SIGHUP) ended the run.
    stop_signal : int or None
        That signal's number (the command exits with 128 + it).
    live : dict or None
        The real-time report of a live run (per-hop times, latency, source status).
    """

    taps: dict[str, np.ndarray] = field(default_factory=dict)
    frames: int = 0
    input_samples: int = 0
    audio_seconds: float = 0.0
    wall_seconds: float = 0.0
    profile: dict[str, BlockProfile] = field(default_factory=dict)
    interrupted: bool = False
    stop_signal: int | None = None
    live: dict | None = None
    sample_rate: float | None = None
    setup_seconds: float = 0.0
    stages: list[list[str]] = field(default_factory=list)

    @property
    def real_time_factor(self) -> float:
        """Wall-clock seconds per second of input (below 1: faster than real time; NaN without input)."""
        return self.wall_seconds / self.audio_seconds if self.audio_seconds else math.nan

    def profile_table(self) -> str:
        """The ``--profile`` table: time per block, share and real-time factor."""
        total = sum(p.seconds for p in self.profile.values()) or 1e-12
        rows = [f"{'block':<24} {'calls':>7} {'total s':>9} {'ms/call':>9} {'share':>7} {'RTF':>8}"]
        for name, p in sorted(self.profile.items(), key=lambda kv: -kv[1].seconds):
            rtf = p.seconds / self.audio_seconds if self.audio_seconds else math.nan
            per = 1e3 * p.seconds / p.calls if p.calls else 0.0
            rows.append(f"{name:<24} {p.calls:>7} {p.seconds:>9.3f} {per:>9.3f} {p.seconds / total:>7.1%} "
                        f"{rtf:>8.4f}")
        rows.append(f"{'total':<24} {'':>7} {self.wall_seconds:>9.3f} {'':>9} {'':>7} "
                    f"{self.real_time_factor:>8.4f}")
        rows.append(f"{self.audio_seconds:.2f} s of audio in {self.wall_seconds:.2f} s: real-time factor "
                    f"{self.real_time_factor:.4f} (start-up {self.setup_seconds:.2f} s not counted)")
        if len(self.stages) > 1:
            rows.append(f"{len(self.stages)} processes, pipelined over batches (block times add up to more than "
                        f"the wall time): " + " | ".join(", ".join(stage) for stage in self.stages))
        return "\n".join(rows)


@dataclass
class Retune:
    """A change of tunable parameters of one block, asked for while the graph runs.

    The scheduler applies it between two batches (:meth:`flowears.block.Block.tune`) and fills in
    ``frame`` (the first frame processed with the new values) and ``applied`` or ``error``.
    """

    block: str
    changes: dict[str, Any]
    frame: int | None = None
    applied: dict[str, Any] | None = None
    previous: dict[str, Any] | None = None
    error: str | None = None


class RunObserver(Protocol):
    """What the scheduler asks of a watcher of the run (the browser monitor, :mod:`flowears.monitor`).

    Every call is made on the run's own thread, between batches; an observer hands work to other
    threads itself.  An observer makes the run stay in one process: the blocks it tunes and the
    outputs it reads are then all in this one.
    """

    def run_started(self, scheduler: Scheduler) -> None:
        """The blocks started; the first batch is next."""

    def take_tuning(self) -> list[Retune]:
        """Changes to apply before the next batch (usually none: this is called before every batch)."""

    def tuned(self, retune: Retune) -> None:
        """A change was applied (``retune.applied``) or refused (``retune.error``)."""

    def batch_done(self, frame: int, n: int, outputs: dict[str, dict[str, np.ndarray]]) -> None:
        """Every block processed frames ``frame .. frame + n - 1``; ``outputs[block][port]`` are ``(n, ...)``."""


@dataclass
class RunOptions:
    """How to run: batch size, taps, output folder, progress and live reports, pacing and an observer."""

    batch: int = 64
    taps: list[str] = field(default_factory=list)
    output_dir: Path = Path(".")
    progress: bool | None = None
    stream: Any = None
    live_report_every: float = 2.0
    max_frames: int | None = None
    processes: int | None = None  # pipeline stages for file runs; None: one per core, at most 4
    pace: bool = False  # read a file no faster than real time (demos, watching a recording)
    observer: RunObserver | None = None  # the monitor: tuning between batches, the outputs of each batch


class Scheduler:
    """Runs a :class:`~flowears.check.CheckedGraph`.

    Parameters
    ----------
    checked : CheckedGraph
        A graph that passed :func:`flowears.check.check_graph`.
    options : RunOptions
    """

    def __init__(self, checked: CheckedGraph, options: RunOptions | None = None) -> None:
        self.g = checked
        self.opt = options or RunOptions()
        if self.opt.batch < 1:
            raise RunError(f"batch must be at least 1, got {self.opt.batch}")
        self.clock = Clock()
        self._interrupt = False
        self._signal: int | None = None
        self._taps = self._resolve_taps(self.opt.taps)
        self.sources = [b for b in checked.order if isinstance(checked.blocks[b], Source)]
        self.workers = [b for b in checked.order if b not in self.sources]
        if not self.sources:
            raise RunError("the graph has no source block (a block without inputs, such as io.FileSource)")
        self.live = any(getattr(checked.blocks[s], "live", False) for s in self.sources)
        processes = self.opt.processes if self.opt.processes is not None else min(os.cpu_count() or 1, 4)
        if processes < 1:
            raise RunError(f"processes must be at least 1, got {processes}")
        # Live runs stay in one process unless asked (--processes): each hop then goes through the whole
        # graph before the next is read. In stages, a hop's latency is the same (plus the hand-over), and
        # the next hop is read while the later stages work, so a graph that is too slow for one core keeps up.
        self.processes = 1 if self.live and self.opt.processes is None else processes
        if self.opt.observer is not None:
            self.processes = 1   # tuning and the monitor's view reach every block in this process
        first = checked.out_specs[self.sources[0]]
        meta = next(iter(first.values())).meta
        self.hop = meta.hop or 1
        self.sample_rate = meta.sample_rate
        self.total_frames = meta.total_frames
        delays = [s.meta.delay for specs in checked.out_specs.values() for s in specs.values()]
        self.drain_frames = -(-max(delays, default=0) // self.hop)
        # Gather, per block, where each input comes from: (source block, port).
        self._wiring = {b: [(port, e.src, e.src_port) for port, e in checked.in_edges[b].items()]
                        for b in checked.order}
        # per block, what each call's outputs are checked against: (port, shape after T, dtype or None)
        self._out_checks = {b: [(port, tuple(spec.shape), None if spec.dtype is None else np.dtype(spec.dtype))
                                for port, spec in specs.items()] for b, specs in checked.out_specs.items()}

    # ----------------------------------------------------------------- taps
    def _resolve_taps(self, taps: list[str]) -> dict[str, tuple[str, str]]:
        out = {}
        problems = []
        for tap in taps:
            node_id, _, port = tap.rpartition(".")
            if node_id not in self.g.blocks:
                problems.append(f"--tap {tap}: no block {node_id!r}. "
                                f"{did_you_mean(node_id, self.g.blocks) or 'write --tap block.port'}")
                continue
            block = self.g.blocks[node_id]
            if port in block.outputs:
                out[tap] = (node_id, port)
            elif port in block.inputs and port in self.g.in_edges[node_id]:
                e = self.g.in_edges[node_id][port]
                out[tap] = (e.src, e.src_port)
            else:
                ports = list(block.outputs) + list(self.g.in_edges[node_id])
                problems.append(f"--tap {tap}: block {node_id!r} has no connected port {port!r}. "
                                f"{did_you_mean(port, ports) or 'ports: ' + ', '.join(ports)}")
        if problems:
            raise RunError("\n".join(problems))
        return out

    # ---------------------------------------------------------------- signals
    def _on_signal(self, signum: int, frame: Any) -> None:
        if self._interrupt:
            raise KeyboardInterrupt
        self._interrupt, self._signal = True, signum
        name = signal.Signals(signum).name
        print(f"\nflowears: interrupted ({name}); finishing the current batch and closing outputs "
              f"(a second {'Ctrl-C' if name == 'SIGINT' else name} stops at once)", file=sys.stderr)

    # ------------------------------------------------------------------- run
    def _start_block(self, b: str, report: Any) -> None:
        g = self.g
        block = g.blocks[b]
        ctx = RunContext(b, g.in_meta.get(b, {}), {p: s.meta for p, s in g.out_specs[b].items()}, g.sizes[b],
                         g.graph.seed, Path(self.opt.output_dir), self.clock, report=report,
                         input_kinds={p: g.out_specs[e.src][e.src_port].kind for p, e in g.in_edges[b].items()})
        block.ctx = ctx
        try:
            block.start(ctx)
        except (BlockError, ValueError, OSError) as exc:
            raise RunError(f"block {b!r} ({block.type_name}) could not start: {exc}") from None

    def _plan(self) -> tuple[StagePlan | None, str]:
        """The stages of a multi-process run, or None to run everything here, and why not."""
        if self.processes < 2 or len(self.workers) < 2:
            return None, ""
        if not fork_available():
            return None, "this system cannot fork processes"
        if any(hasattr(self.g.blocks[b], "status") for b in self.workers):
            # a sound-card sink (a file played to a device) stays with the run's report
            return None, "a sound-card sink reports to the run"
        if threading.active_count() > 1:
            # forking a process that runs other threads can leave the child on a held lock
            return None, "the program runs other threads"
        costs = {b: float(getattr(self.g.blocks[b], "cost", 1.0)) for b in self.workers}
        plan = plan_stages(self.workers, self._wiring, costs, self.processes)
        return (plan, "") if len(plan.blocks) > 1 else (None, "")

    def run(self) -> RunResult:
        g, opt = self.g, self.opt
        result = RunResult(sample_rate=self.sample_rate)
        profile = {b: BlockProfile() for b in g.order}
        tapped: dict[str, list[np.ndarray]] = {t: [] for t in self._taps}
        stream = opt.stream if opt.stream is not None else sys.stderr
        show = opt.progress if opt.progress is not None else bool(getattr(stream, "isatty", lambda: False)())
        progress = Progress(stream, self.total_frames, self.hop, self.sample_rate, enabled=show and not self.live)
        # Live: ask for up to LIVE_CATCH_UP hops; a source that keeps up returns one (lowest latency), one that
        # fell behind returns what has piled up, so the graph catches up at batch efficiency.
        batch = min(opt.batch, LIVE_CATCH_UP) if self.live else opt.batch
        if opt.pace and not self.live and self.sample_rate:
            batch = min(batch, max(1, round(PACED_BATCH * self.sample_rate / self.hop)))
        plan, single = self._plan()
        if single and opt.processes is not None and opt.processes > 1:
            print(f"flowears: running in one process: {single}", file=stream)
        monitor = None
        if self.live:
            cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
            # only with a core to spare for the sound server and the card's callback: on 2 cores, with a JACK
            # server and a player running, two stages measured no faster than one (benchmarks/soak_live.py)
            hint = ("; --processes 2 runs the graph in two pipeline stages, one per core"
                    if plan is None and cores > 2 and opt.processes is None else "")
            monitor = LiveMonitor(stream, self.hop, self.sample_rate, opt.live_report_every,
                                  stages=1 if plan is None else len(plan.blocks), hint=hint)
        local = [b for b in g.order if plan is None or b in self.sources or b in plan.blocks[0]]
        stages: list[StageProcess] = []
        first = None
        started: list[str] = []
        old_handlers = {}
        if threading.current_thread() is threading.main_thread():
            old_handlers = {signum: signal.signal(signum, self._on_signal) for signum in STOP_SIGNALS}
        t_setup = time.perf_counter()
        t_start = t_setup
        self._drain = self.drain_frames
        self._frames_read = 0
        self._live_report = monitor
        self._t_start = t_start
        self._batch_seconds = 0.0
        failure: BaseException | None = None
        try:
            if plan is not None:
                # The pipeline's stage 0 keeps freed memory for the next batch, as the forked stages do
                # (flowears.stages.keep_freed_memory: no page faults a batch for its arrays of a few MB).
                keep_freed_memory()
                # Fork the later stages before anything starts here: each process opens only its own files.
                pinning = CorePinning(len(plan.blocks))
                inbox, first = data_pipe(enlarge=monitor is None)
                for index in range(1, len(plan.blocks)):
                    stage = StageProcess(index, plan, inbox, self._stage_step, partial(self._start_block,
                                         report=progress), lambda b: self.g.blocks[b].stop(), self._taps, self.clock,
                                         cpu=pinning.core(index), report_hops=monitor is not None)
                    stage.launch()
                    stages.append(stage)
                    inbox = stage.next_inbox
            for b in local:
                self._start_block(b, monitor or progress)
                started.append(b)
            t_start = self._t_start = time.perf_counter()
            result.setup_seconds = t_start - t_setup
            if opt.observer is not None:
                opt.observer.run_started(self)
            if plan is not None:
                with pinning:
                    self._loop_staged(batch, profile, tapped, progress, t_start, plan, first, stages, monitor)
            else:
                self._loop_sequential(batch, profile, tapped, progress, monitor, t_start)
            result.interrupted = self._interrupt
        except KeyboardInterrupt:
            result.interrupted = True
        except BaseException as exc:
            failure = exc
        finally:
            result.stop_signal = self._signal if result.interrupted else None
            if result.interrupted and result.stop_signal is None:
                result.stop_signal = signal.SIGINT
            # a signal now must not cut the closing of the files short: it is noted and stops at the end
            for signum in old_handlers:
                signal.signal(signum, self._on_late_signal)
            errors = []
            stage_error = None
            if first is not None:
                try:
                    send(first, ("end",) if failure is None else ("abort",))
                except (BrokenPipeError, OSError):
                    pass
                for stage in stages:
                    report = stage.finish()
                    if monitor is not None:
                        self._stage_hops(monitor, stage)
                    stage_error = stage_error or report.error
                    errors.extend(report.stop_errors)
                    for b, (seconds, calls) in report.profile.items():
                        profile[b] = BlockProfile(seconds, calls)
                    for tap, arrays in report.taps.items():
                        tapped[tap] = arrays
                first.close()
            for b in started:
                try:
                    g.blocks[b].stop()
                except Exception as exc:  # keep closing the others: each file must end valid
                    errors.append(f"block {b!r} failed to stop: {exc}")
            progress.close()
            result.wall_seconds = time.perf_counter() - t_start
            result.frames = self.clock.frames
            result.input_samples = self.clock.input_samples
            result.audio_seconds = self.clock.input_samples / self.sample_rate if self.sample_rate else 0.0
            result.taps = {t: np.concatenate(v, axis=0) if v else np.zeros((0,)) for t, v in tapped.items()}
            here = sum(profile[b].seconds for b in local)
            result.stages = [list(stage) for stage in plan.blocks] if plan is not None else [list(self.workers)]
            result.profile = {**profile, "(scheduler)": BlockProfile(max(result.wall_seconds - here, 0.0),
                                                                      self.clock.frames and 1)}
            if monitor is not None:
                result.live = monitor.final(self._reporters())
            if errors:
                print("flowears: " + "\n".join(errors), file=sys.stderr)
            for signum, handler in old_handlers.items():
                signal.signal(signum, handler)
        if failure is not None:
            raise failure
        if stage_error is not None:
            raise RunError(stage_error)
        return result

    def _on_late_signal(self, signum: int, frame: Any) -> None:
        self._signal = self._signal or signum
        print(f"\nflowears: {signal.Signals(signum).name} while closing the outputs; closing them first",
              file=sys.stderr)

    def _stage_step(self, b: str, outputs: dict, header: BatchHeader) -> None:
        """One block on one batch inside a forked stage (timed there)."""
        self._call(b, outputs, header.n, header.frames, BlockProfile())

    def _next_batch(self, batch: int, profile: dict) -> tuple[int, dict[str, dict[str, np.ndarray]]] | None:
        """Read the sources' next batch, or the zero frames of the drain; None when the run is over."""
        opt = self.opt
        if self._interrupt or (opt.max_frames is not None and self._frames_read >= opt.max_frames):
            # Stop reading, but drain the processing delay so outputs hold every sample read.
            self.clock.finished_input = True
        want = batch if opt.max_frames is None else max(1, min(batch, opt.max_frames - self._frames_read))
        outputs: dict[str, dict[str, np.ndarray]] = {}
        n = None if self.clock.finished_input else self._read_sources(want, outputs, profile)
        if n is None:
            self.clock.finished_input = True
            if self._drain <= 0:
                return None
            n = min(batch, self._drain)
            self._drain -= n
            for s in self.sources:
                outputs[s] = {p: np.zeros((n, *spec.shape), spec.dtype)
                              for p, spec in self.g.out_specs[s].items()}
        self._frames_read += n
        return n, outputs

    def _call(self, b: str, outputs: dict[str, dict[str, np.ndarray]], n: int, frame: int,
              prof: BlockProfile) -> None:
        """Run block ``b`` on one batch (its inputs from ``outputs``), check and store what it returns."""
        block = self.g.blocks[b]
        args = {port: outputs[src][sport] for port, src, sport in self._wiring[b]}
        t0 = time.perf_counter()
        try:
            got = block.process(**args)
        except (BlockError, ValueError, FloatingPointError, OSError) as exc:
            raise RunError(f"block {b!r} ({block.type_name}) failed at frame {frame}: {exc}") from exc
        prof.seconds += time.perf_counter() - t0
        prof.calls += 1
        outputs[b] = self._checked_outputs(b, got, n)

    def _loop_sequential(self, batch: int, profile: dict, tapped: dict, progress: Progress,
                         monitor: LiveMonitor | None, t_start: float) -> None:
        """Every block in topological order on one batch, then the next batch (live runs, ``processes=1``)."""
        observer = self.opt.observer
        for n, outputs, waited, t_ready in self._timed_batches(batch, profile):
            if observer is not None:
                self._retune(observer)
            for b in self.workers:
                self._call(b, outputs, n, self.clock.frames, profile[b])
            for tap, (b, port) in self._taps.items():
                tapped[tap].append(np.array(outputs[b][port]))
            self._batch_seconds = time.perf_counter() - t_ready
            if observer is not None:
                observer.batch_done(self.clock.frames, n, outputs)
            self.clock.frames += n
            if monitor is not None and not self.clock.finished_input:
                monitor.hop_done(n, time.perf_counter() - t_ready, waited, self._reporters())
            progress.update(self.clock.frames, time.perf_counter() - t_start)

    def _retune(self, observer: RunObserver) -> None:
        """Apply the observer's parameter changes at this frame boundary (each one all or nothing)."""
        for retune in observer.take_tuning():
            retune.frame = self.clock.frames
            block = self.g.blocks.get(retune.block)
            if block is None:
                retune.error = f"no block {retune.block!r}. {did_you_mean(retune.block, self.g.blocks)}".strip()
            else:
                before = block.param_values()
                try:
                    retune.applied = block.tune(retune.changes)
                    retune.previous = {k: before[k] for k in retune.applied}
                except ParamProblems as exc:
                    retune.error = str(exc)
                except (BlockError, ValueError) as exc:  # the block could not take it: the run goes on
                    retune.error = f"block {retune.block!r} ({block.type_name}) could not retune: {exc}"
            observer.tuned(retune)

    def run_state(self) -> dict[str, Any]:
        """The run as the live report sees it: elapsed time, audio read, real-time factor, latency, overflows.

        Call it on the run's thread (an observer's :meth:`RunObserver.batch_done`): it reads the live
        report's running figures.
        """
        elapsed = time.perf_counter() - self._t_start
        audio = self.clock.input_samples / self.sample_rate if self.sample_rate else 0.0
        state: dict[str, Any] = {
            "elapsed": elapsed, "audio_seconds": audio, "frames": self.clock.frames, "live": self.live,
            "finished_input": self.clock.finished_input, "paced": bool(self.opt.pace and not self.live),
            "real_time_factor": elapsed / audio if audio else None,
            "latency_ms": self._batch_seconds * 1e3, "stages": self.processes,
        }
        report = self._live_report
        if report is not None:
            stats = report.stats(self._reporters())
            sources = stats["sources"].values()
            state.update(real_time_factor=stats["real_time_factor"], latency_ms=stats["latency_ms"],
                         processing_ms_median=stats["processing_ms_median"],
                         processing_ms_p99=stats["processing_ms_p99"], hops_over_budget=stats["hops_over_budget"],
                         overflows=sum(int(v.get("overflows", 0)) for v in sources),
                         underflows=sum(int(v.get("underflows", 0)) for v in sources),
                         behind=stats["warnings"][-1] if stats["warnings_total"] else "")
        return state

    def _timed_batches(self, batch: int, profile: dict) -> Iterator[tuple[int, dict, float, float]]:
        """Yield each batch read as ``(n, outputs, seconds waited for it, time it was ready)``, until the end."""
        paced = self.opt.pace and not self.live and self.sample_rate
        while True:
            if paced:  # never ahead of the audio's own clock
                ahead = self._frames_read * self.hop / self.sample_rate - (time.perf_counter() - self._t_start)
                if ahead > 0:
                    time.sleep(ahead)
            t_wait = time.perf_counter()
            got = self._next_batch(batch, profile)
            t_ready = time.perf_counter()
            if got is None:
                return
            yield got[0], got[1], t_ready - t_wait, t_ready

    def _loop_staged(self, batch: int, profile: dict, tapped: dict, progress: Progress, t_start: float,
                     plan: StagePlan, first: Any, stages: list[StageProcess],
                     monitor: LiveMonitor | None = None) -> None:
        """Run stage 0 here and send each batch down the pipeline of forked stages (:mod:`flowears.stages`)."""
        here = set(self.sources) | set(plan.blocks[0])
        local_taps = {t: bp for t, bp in self._taps.items() if bp[0] in here}
        needs = plan.needs[1]
        for n, outputs, waited, t_ready in self._timed_batches(batch, profile):
            header = BatchHeader(self.clock.frames, n, self.clock.input_samples, self.clock.finished_input)
            for b in plan.blocks[0]:
                self._call(b, outputs, n, self.clock.frames, profile[b])
            for tap, (b, port) in local_taps.items():
                tapped[tap].append(np.array(outputs[b][port]))
            for stage in stages:
                error = stage.poll_error()
                if error:
                    raise RunError(error)
            try:
                send(first, ("batch", header, {key: outputs[key[0]][key[1]] for key in needs}))
            except (BrokenPipeError, OSError):
                raise RunError(stages[0].poll_error() or "the process of stage 1 stopped reading") from None
            self.clock.frames += n
            if monitor is not None:
                if not header.finished_input:
                    monitor.hop_done(n, time.perf_counter() - t_ready, waited, self._reporters())
                for stage in stages:
                    self._stage_hops(monitor, stage)
            progress.update(self.clock.frames, time.perf_counter() - t_start)

    def _stage_hops(self, monitor: LiveMonitor, stage: StageProcess) -> None:
        """Give the live report the batches a forked stage finished (their times were measured there)."""
        for frames, seconds in stage.take_hops():
            monitor.hop_done(frames, seconds, 0.0, self._reporters(), stage=stage.index)

    def _reporters(self) -> list:
        """Blocks with a ``status()`` for the live report: sound-card sources and sinks."""
        return [self.g.blocks[b] for b in self.g.order if hasattr(self.g.blocks[b], "status")]

    def _read_sources(self, want: int, outputs: dict, profile: dict) -> int | None:
        n = None
        for s in self.sources:
            block = self.g.blocks[s]
            t0 = time.perf_counter()
            try:
                got = block.read(want)
            except (BlockError, ValueError, OSError) as exc:
                raise RunError(f"source {s!r} ({block.type_name}) failed: {exc}") from exc
            profile[s].seconds += time.perf_counter() - t0
            profile[s].calls += 1
            if got is None:
                self.clock.finished_input = True
                return None
            got = self._checked_outputs(s, got, None)
            t = next(iter(got.values())).shape[0]
            if n is not None and t != n:
                raise RunError(f"sources gave different frame counts ({n} and {t} from {s!r}); "
                               f"sources of one graph must run in lockstep")
            n = t
            outputs[s] = got
        self.clock.input_samples = self.g.blocks[self.sources[0]].samples_read
        if all(self.g.blocks[s].exhausted for s in self.sources):
            self.clock.finished_input = True
        return n

    def _checked_outputs(self, b: str, got: Any, n: int | None) -> dict[str, np.ndarray]:
        if not isinstance(got, dict):
            raise RunError(f"block {b!r} ({self.g.blocks[b].type_name}).process returned {type(got).__name__}, "
                           f"expected a dict of its outputs {list(self.g.out_specs[b])}")
        for port, tail, dtype in self._out_checks[b]:
            arr = got.get(port)
            if arr is None:
                raise RunError(f"block {b!r} ({self.g.blocks[b].type_name}) did not return its output {port!r}")
            shape = arr.shape
            if shape[1:] != tail or not shape or (n is not None and shape[0] != n):
                want = (n if n is not None else (shape[0] if shape else "T"), *tail)
                raise RunError(f"block {b!r} ({self.g.blocks[b].type_name}) returned {port!r} of shape {shape}, "
                               f"declared {want} (T, {', '.join(map(str, tail))})")
            if dtype is not None and arr.dtype != dtype:
                raise RunError(f"block {b!r} ({self.g.blocks[b].type_name}) returned {port!r} as {arr.dtype}, "
                               f"declared {dtype.name}")
        return got
