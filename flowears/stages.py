"""Running a graph's blocks in several processes, one pipeline stage each.

The interpreter lock keeps a Python process on one core: threads gained nothing on the ManyEars
graph (measured: the same wall time, 50 % more CPU), because its blocks make many small numpy
calls, each one a hand-over of the lock.  Processes do not share that lock.  The blocks, in
topological order, are cut into consecutive *stages* of about equal cost (:func:`partition`, from
each block's ``cost`` hint); the main process reads the sources and runs the first stage, and each
later stage runs in a forked process that receives, for every batch, the arrays its blocks need
from earlier stages, and passes on what later stages need.  While stage 2 works on batch k,
stage 1 works on batch k + 1.  Each block runs in one process, on its batches in order, so results
are bit-identical to one process.

A stage's blocks are started in the process that runs them (files are opened there) and stopped
there, also after an error or Ctrl-C, so every output file ends complete.  Forked stages ignore
SIGINT, SIGTERM and SIGHUP (a terminal or a service manager may send them to the whole process group):
the main process decides when input stops, drains the pipeline and sends the end.  A stage never
outlives the main process: the kernel sends it SIGUSR1 when its parent dies, however it died (even
SIGKILL), and the stage then stops its blocks, so their files end complete, and exits.
"""

from __future__ import annotations

import ctypes
import multiprocessing
import os
import pickle
import signal
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field
from multiprocessing.connection import Connection
from typing import Any

import numpy as np

Arrays = dict[tuple[str, str], np.ndarray]

PR_SET_PDEATHSIG = 1   # prctl option (linux/prctl.h)


class ParentDied(Exception):
    """Raised in a stage's process when the main process is gone (the parent-death signal)."""


def _on_parent_death(signum: int, frame: Any) -> None:
    raise ParentDied


def die_with_parent(parent: int) -> None:
    """Ask the kernel for SIGUSR1 when this process's parent dies (Linux), and handle it.

    ``parent`` is the pid the child was forked from: if it is already gone by now, the signal would never
    come, so the stage stops at once.
    """
    signal.signal(signal.SIGUSR1, _on_parent_death)
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(PR_SET_PDEATHSIG, signal.SIGUSR1, 0, 0, 0)
    except (OSError, AttributeError):  # not Linux: the pipe's end of file still stops the stage
        pass
    if os.getppid() != parent:
        raise ParentDied


M_TRIM_THRESHOLD, M_MMAP_THRESHOLD = -1, -3   # mallopt parameters (malloc.h)


def keep_freed_memory() -> None:
    """In a forked stage: let glibc's malloc keep and reuse freed blocks of up to 64 MB instead of giving each
    back to the system and mapping it anew (each batch's arrays of a few MB would otherwise cost a page fault
    per 4 KiB page, every batch: a tenth of a CPU-second of system time on a 10 s recording).  A stage's memory
    then stays at its largest batch's.  Not glibc: nothing changes."""
    try:
        libc = ctypes.CDLL(None)
        mallopt = libc.mallopt
    except (OSError, AttributeError):
        return
    mallopt(M_MMAP_THRESHOLD, 64 << 20)
    mallopt(M_TRIM_THRESHOLD, 256 << 20)


def partition(costs: list[float], parts: int) -> list[int]:
    """Cut a sequence of block costs into ``parts`` consecutive stages of balanced cost.

    Parameters
    ----------
    costs : list of float
        Cost of each block, in the order they run (relative units).
    parts : int
        Number of stages wanted; fewer come back when there are fewer blocks.

    Returns
    -------
    list of int
        Start index of each stage (the first is 0), chosen to minimise the largest stage's cost
        (exact, by dynamic programming over the cut positions).
    """
    n = len(costs)
    parts = max(1, min(parts, n))
    prefix = np.concatenate([[0.0], np.cumsum(costs)])
    # best[k][i]: the smallest largest-stage cost of cutting costs[:i] into k stages; cut[k][i]: last start.
    best = np.full((parts + 1, n + 1), np.inf)
    cut = np.zeros((parts + 1, n + 1), int)
    best[0][0] = 0.0
    for k in range(1, parts + 1):
        for i in range(k, n + 1):
            for j in range(k - 1, i):
                value = max(best[k - 1][j], prefix[i] - prefix[j])
                if value < best[k][i] - 1e-12:
                    best[k][i], cut[k][i] = value, j
    starts, i = [], n
    for k in range(parts, 0, -1):
        i = cut[k][i]
        starts.append(int(i))
    return sorted(starts)


@dataclass
class StagePlan:
    """Which blocks each stage runs and which arrays flow into each stage.

    Attributes
    ----------
    blocks : list of list of str
        Block ids per stage, in topological order; stage 0 runs in the main process.
    needs : list of set of (str, str)
        For stage ``i >= 1``: the ``(block, port)`` outputs produced before stage ``i`` that stage
        ``i`` or a later one reads (stage ``i - 1`` sends them with each batch).
    """

    blocks: list[list[str]]
    needs: list[set[tuple[str, str]]] = field(default_factory=list)


def plan_stages(workers: list[str], wiring: dict[str, list[tuple[str, str, str]]], costs: dict[str, float],
                parts: int) -> StagePlan:
    """Cut ``workers`` (topological order) into stages; see :class:`StagePlan`."""
    starts = partition([costs[b] for b in workers], parts)
    bounds = starts + [len(workers)]
    blocks = [workers[a:b] for a, b in zip(bounds, bounds[1:])]
    stage_of = {b: i for i, stage in enumerate(blocks) for b in stage}
    needs: list[set[tuple[str, str]]] = [set() for _ in blocks]
    for b, inputs in wiring.items():
        if b not in stage_of:
            continue
        for _, src, port in inputs:
            produced = stage_of.get(src, -1)  # sources: read by the main process, before stage 0
            for i in range(produced + 1, stage_of[b] + 1):
                if i >= 1:
                    needs[i].add((src, port))
    return StagePlan(blocks, needs)


@dataclass
class BatchHeader:
    """The clock as it stood when a batch was read, so every stage's blocks see what one process would."""

    frames: int            # frames before this batch
    n: int                 # frames in this batch
    input_samples: int
    finished_input: bool


@dataclass
class StageReport:
    """What a forked stage sends back when it ends."""

    profile: dict[str, tuple[float, int]] = field(default_factory=dict)
    taps: dict[str, list[np.ndarray]] = field(default_factory=dict)
    error: str | None = None
    stop_errors: list[str] = field(default_factory=list)


class StageProcess:
    """A forked process running one stage: receives batches from the stage before, sends on.

    Parameters
    ----------
    index : int
        Stage number (1 and up).
    plan : StagePlan
    inbox : Connection
        Where batches arrive (the previous stage's outbox).
    step : callable
        ``step(block_id, outputs, header)`` runs one block on one batch, storing into ``outputs``;
        raises ``RuntimeError`` subclasses with a message for the user.
    start, stop : callable
        ``start(block_id)`` and ``stop(block_id)`` of one block in this process.
    taps : dict of str to (str, str)
        The run's taps; this stage records those produced by its blocks.
    clock : Clock
        The run's clock (this process's copy): set from each batch's header before its blocks run.
    cpu : int, optional
        The core to pin the stage's process to (:class:`CorePinning`).
    report_hops : bool
        Send the processing time of every batch back (live runs: the parent's real-time report), read
        with :meth:`take_hops`.
    """

    def __init__(self, index: int, plan: StagePlan, inbox: Connection, step: Callable, start: Callable,
                 stop: Callable, taps: dict[str, tuple[str, str]], clock: Any, cpu: int | None = None,
                 report_hops: bool = False) -> None:
        self.index, self.plan, self.inbox, self.cpu = index, plan, inbox, cpu
        self.report_hops = report_hops
        self._hops: list[tuple[int, float]] = []    # (frames, seconds) of batches done, not yet taken
        self.step, self.start_block, self.stop_block, self.clock = step, start, stop, clock
        self.taps = {t: bp for t, bp in taps.items() if bp[0] in plan.blocks[index]}
        self.last = index == len(plan.blocks) - 1
        self.outbox: Connection | None = None       # this stage's sending end, used in its process
        self.next_inbox: Connection | None = None   # the receiving end, for the next stage
        if not self.last:
            self.next_inbox, self.outbox = data_pipe(enlarge=not report_hops)
        self.results_recv, self.results_send = multiprocessing.Pipe(duplex=False)
        self.process = multiprocessing.get_context("fork").Process(
            target=self._main, name=f"flowears-stage-{index}", daemon=True)

    def launch(self) -> None:
        """Fork the stage's process; the parent keeps only the ends it reads."""
        self._parent = os.getpid()
        self.process.start()
        self.results_send.close()
        self.inbox.close()
        if self.outbox is not None:
            self.outbox.close()

    # --------------------------------------------------------------- in the child
    def _main(self) -> None:
        # the main process handles Ctrl-C and termination, and sends the end down the pipeline
        for signum in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
            signal.signal(signum, signal.SIG_IGN)
        report = StageReport(taps={t: [] for t in self.taps})
        mine = self.plan.blocks[self.index]
        started: list[str] = []
        profile: dict[str, list[float]] = {b: [0.0, 0] for b in mine}
        try:
            die_with_parent(self._parent)
            keep_freed_memory()
            if self.cpu is not None:
                os.sched_setaffinity(0, {self.cpu})
            self._run(report, mine, started, profile)
        except ParentDied:
            report.error = "the main process died"
        finally:
            signal.signal(signal.SIGUSR1, signal.SIG_IGN)   # closing the files must not be cut short
            for b in started:
                try:
                    self.stop_block(b)
                except Exception as exc:  # keep closing the others: each file must end valid
                    report.stop_errors.append(f"block {b!r} failed to stop: {exc}")
        report.profile = {b: (s, int(c)) for b, (s, c) in profile.items()}
        if report.error:
            report.taps = {}
        try:
            self.results_send.send(("done", report))
            self.results_send.close()
        except OSError:  # nobody is left to read the report
            pass

    def _run(self, report: StageReport, mine: list[str], started: list[str], profile: dict) -> None:
        """Start this stage's blocks, then run them on every batch until the end, an abort or an error."""
        failed = False
        try:
            for b in mine:
                self.start_block(b)
                started.append(b)
        except Exception as exc:
            report.error, failed = str(exc), True
            self.results_send.send(report)
        forward = self.plan.needs[self.index + 1] if not self.last else set()
        while True:
            try:
                message = receive(self.inbox)
            except EOFError:  # the main process died: stop cleanly
                break
            kind = message[0]
            if kind != "batch":
                self._send_on(message)
                break
            if failed:
                continue  # keep reading so the stage before never blocks; the error has been reported
            _, header, arrays = message
            self.clock.frames, self.clock.input_samples = header.frames, header.input_samples
            self.clock.finished_input = header.finished_input
            outputs: dict[str, dict[str, np.ndarray]] = {}
            for (src, port), arr in arrays.items():
                outputs.setdefault(src, {})[port] = arr
            t_batch = time.perf_counter()
            try:
                for b in mine:
                    t0 = time.perf_counter()
                    self.step(b, outputs, header)
                    profile[b][0] += time.perf_counter() - t0
                    profile[b][1] += 1
            except Exception as exc:
                report.error = str(exc) if isinstance(exc, RuntimeError) else traceback.format_exc()
                failed = True
                self.results_send.send(report)
                self._send_on(("abort",))
                continue
            for tap, (b, port) in self.taps.items():
                report.taps[tap].append(np.array(outputs[b][port]))
            self._send_on(("batch", header, {key: outputs[key[0]][key[1]] for key in forward}))
            if self.report_hops and not header.finished_input:
                self.results_send.send(("hop", header.n, time.perf_counter() - t_batch))

    def _send_on(self, message: tuple) -> None:
        if self.outbox is not None:
            try:
                send(self.outbox, message)
            except (BrokenPipeError, OSError):
                pass

    # -------------------------------------------------------------- in the parent
    def poll_error(self) -> str | None:
        """An error the stage reported while running, if any (non-blocking); batch timings are kept."""
        while getattr(self, "_final", None) is None and self.results_recv.poll():
            got = self._recv()
            if isinstance(got, StageReport) and got.error:
                self._error = got.error
                return got.error
            if isinstance(got, tuple) and got[0] == "hop":
                self._hops.append((got[1], got[2]))
            elif isinstance(got, tuple):  # the final report came early: keep it for finish()
                self._final = got[1]
                if got[1].error:
                    return got[1].error
        return getattr(self, "_error", None)

    def take_hops(self) -> list[tuple[int, float]]:
        """The ``(frames, seconds)`` of the batches this stage finished since the last call (``report_hops``)."""
        hops, self._hops = self._hops, []
        return hops

    def _recv(self) -> Any:
        try:
            return self.results_recv.recv()
        except EOFError:
            return ("done", StageReport(error=f"the process of stage {self.index} "
                                              f"(blocks {', '.join(self.plan.blocks[self.index])}) died"))

    def finish(self, timeout: float = 30.0) -> StageReport:
        """Wait for the stage's final report (after the end or an abort went down the pipeline)."""
        report = getattr(self, "_final", None)
        deadline = time.monotonic() + timeout
        while report is None:
            if not self.results_recv.poll(max(0.0, deadline - time.monotonic())):
                self.process.terminate()
                report = StageReport(error=f"stage {self.index} did not finish within {timeout:.0f} s; stopped it")
                break
            got = self._recv()
            if isinstance(got, tuple) and got[0] == "hop":
                self._hops.append((got[1], got[2]))
            elif isinstance(got, tuple):
                report = got[1]
            elif got.error:
                self._error = got.error
        self.process.join(5.0)
        if getattr(self, "_error", None) and not report.error:
            report.error = self._error
        return report


class CorePinning:
    """Each stage on a core of its own for the run; the main process's own affinity comes back after.

    Linux wakes the reader of a pipe on the writer's core ("wake affine"), which suits a cache-hot
    hand-over but here kept both stages on one core most of the time: measured on 2 cores, the ManyEars
    graph's two stages took 1.1 s of wall time unpinned, about what one process takes, and 0.6 s
    pinned.  Pinning happens only when there is a core for every stage.
    """

    def __init__(self, stages: int) -> None:
        self.cores: list[int] | None = None
        self._saved: set[int] | None = None
        if hasattr(os, "sched_getaffinity"):
            available = sorted(os.sched_getaffinity(0))
            if len(available) >= stages:
                self.cores = available[:stages]
                self._saved = set(available)

    def core(self, stage: int) -> int | None:
        return self.cores[stage] if self.cores else None

    def __enter__(self) -> CorePinning:
        if self.cores:
            os.sched_setaffinity(0, {self.cores[0]})
        return self

    def __exit__(self, *exc: object) -> None:
        if self._saved:
            os.sched_setaffinity(0, self._saved)


F_SETPIPE_SZ = 1031          # fcntl command (linux/fcntl.h)
PIPE_BYTES = 1 << 20         # the pipeline's pipes: 1 MiB (Linux's default most for a user), not 64 KiB


def data_pipe(enlarge: bool = True) -> tuple[Connection, Connection]:
    """A one-way pipe ``(receiving end, sending end)`` for the batches between two stages.

    For file runs (``enlarge``) it is enlarged to ``PIPE_BYTES`` where the system allows (Linux): a batch of 64
    frames of the ManyEars graph is about 3 MB, which a 64 KiB pipe passes in 48 pieces, each a wake-up of the
    other process (measured: a tenth of a CPU-second of system time on a 10 s recording).  A live run keeps the
    default: its batches are one hop, and 1 MiB would hold dozens of hops of a stage that falls behind, audio
    delayed instead of the source's overflow being seen and counted.
    """
    recv, snd = multiprocessing.Pipe(duplex=False)
    if not enlarge:
        return recv, snd
    try:
        import fcntl

        fcntl.fcntl(snd.fileno(), F_SETPIPE_SZ, PIPE_BYTES)
    except (ImportError, OSError, ValueError):  # not Linux, or a lower limit: the default size
        pass
    return recv, snd


def send(conn: Connection, message: tuple) -> None:
    """Send one message down the pipeline: the message pickled without its arrays' data, then each array's bytes.

    The arrays go out of band (pickle protocol 5): their memory is written to the pipe as it is, with no
    pickled copy of it (a batch of 64 frames of the ManyEars graph is about 3 MB); an array that is not one
    C-order block is made one first, as pickling it in band would (the receiver gets the same C-order array).
    """
    message = tuple(_contiguous(part) for part in message)
    buffers: list[pickle.PickleBuffer] = []
    head = pickle.dumps(message, protocol=5, buffer_callback=buffers.append)
    views = [b.raw() for b in buffers]
    sizes = np.array([len(views), *(v.nbytes for v in views)], np.int64)
    conn.send_bytes(sizes.tobytes() + head)
    for v in views:
        conn.send_bytes(v)


def receive(conn: Connection) -> Any:
    """A message of :func:`send`; its arrays are writable and own the memory they were received into."""
    data = memoryview(conn.recv_bytes())
    count = int(np.frombuffer(data[:8], np.int64)[0])
    sizes = np.frombuffer(data[8:8 * (count + 1)], np.int64).tolist()
    buffers = []
    for n in sizes:
        buf = bytearray(n)
        if n:
            conn.recv_bytes_into(buf)
        else:
            conn.recv_bytes()
        buffers.append(buf)
    return pickle.loads(data[8 * (count + 1):], buffers=buffers)


def _contiguous(part: Any) -> Any:
    """``part`` with its arrays (directly or in a dict's values) in C order."""
    if isinstance(part, np.ndarray):
        return part if part.flags.c_contiguous else np.ascontiguousarray(part)
    if isinstance(part, dict):
        return {k: _contiguous(v) for k, v in part.items()}
    return part


def fork_available() -> bool:
    """Whether stages can be forked here (POSIX)."""
    return hasattr(os, "fork") and "fork" in multiprocessing.get_all_start_methods()
