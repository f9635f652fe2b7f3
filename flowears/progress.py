"""What a run tells the person watching: a progress bar for files, a real-time report for devices."""

from __future__ import annotations

import time
from collections import deque
from typing import IO, Any

import numpy as np


class Progress:
    """A one-line progress bar with the real-time factor, drawn only on a terminal.

    Parameters
    ----------
    stream : file
        Where to draw (standard error).
    total_frames : int or None
        Frames the input holds, when known.
    hop : int
        Samples per frame.
    sample_rate : float or None
        Hz.
    enabled : bool
        Draw at all (False when the output is not a terminal).
    """

    def __init__(self, stream: IO[str], total_frames: int | None, hop: int, sample_rate: float | None,
                 enabled: bool) -> None:
        self.stream, self.total, self.hop, self.rate = stream, total_frames, hop, sample_rate or 1.0
        self.enabled = enabled
        self._last = 0.0
        self._drawn = False

    def update(self, frames: int, elapsed: float) -> None:
        if not self.enabled or elapsed - self._last < 0.1:
            return
        self._last = elapsed
        audio = frames * self.hop / self.rate
        rtf = elapsed / audio if audio else 0.0
        if self.total:
            share = min(frames / self.total, 1.0)
            bar = "#" * int(30 * share) + "." * (30 - int(30 * share))
            total_s = self.total * self.hop / self.rate
            line = f"\r[{bar}] {share:5.1%} {audio:7.1f}/{total_s:.1f} s  RTF {rtf:.3f}"
        else:
            line = f"\r{audio:8.1f} s processed  RTF {rtf:.3f}"
        self.stream.write(line)
        self.stream.flush()
        self._drawn = True

    def notice(self, text: str) -> None:
        self.stream.write(("\n" if self._drawn else "") + text + "\n")
        self._drawn = False

    def close(self) -> None:
        if self._drawn:
            self.stream.write("\n")
            self.stream.flush()


KEPT_WARNINGS = 20  # falling-behind warnings kept in the live report (all are counted and printed)


class LiveMonitor:
    """The real-time report of a live run: processing time per hop against the hop's duration.

    The scheduler calls :meth:`hop_done` after every batch, once per pipeline stage when the graph runs in
    several processes; every ``every`` seconds a line goes to ``stream`` with the real-time factor (whole
    run), the median and 99th percentile of the per-hop processing time (last minute), the latency and the
    sound cards' overflow and underflow counts.  With stages, each must keep up with the hop on its own:
    the figures are those of the busiest stage, and the latency adds up the stages'.  When processing
    takes longer than the hop, it says so.
    """

    def __init__(self, stream: IO[str], hop: int, sample_rate: float | None, every: float,
                 stages: int = 1, hint: str = "") -> None:
        self.stream, self.hop, self.rate, self.every = stream, hop, sample_rate or 1.0, every
        self.hop_seconds = hop / self.rate
        self.hint = hint  # appended to the falling-behind warning (what the user could do)
        # Percentiles over the last minute of hops (a run may last hours); totals over the whole run.
        keep = max(1, int(60.0 / self.hop_seconds))
        self.procs: list[deque[float]] = [deque(maxlen=keep) for _ in range(max(1, stages))]
        self.totals = [0.0] * len(self.procs)
        self.overs = [0] * len(self.procs)
        self.frames = 0
        self._t0 = time.monotonic()
        self._next = self._t0 + every
        self._behind_said = 0.0
        self.warnings: list[str] = []
        self._warned = 0

    def notice(self, text: str) -> None:
        self.stream.write(text + "\n")
        self.stream.flush()

    def hop_done(self, frames: int, processing: float, waiting: float, sources: list[Any], stage: int = 0) -> None:
        """``frames`` hops took ``processing`` seconds in ``stage`` (0: the one that reads the sound card)."""
        per = processing / max(frames, 1)
        self.procs[stage].extend([per] * frames)
        self.totals[stage] += processing
        self.overs[stage] += frames if per > self.hop_seconds else 0
        if stage == 0:
            self.frames += frames
        now = time.monotonic()
        if per > self.hop_seconds and now - self._behind_said > self.every:
            self._behind_said = now
            where = f" in pipeline stage {stage + 1}" if len(self.procs) > 1 else ""
            msg = (f"live: processing is falling behind{where}: a hop took {per * 1e3:.1f} ms, its audio lasts "
                   f"{self.hop_seconds * 1e3:.1f} ms; the input buffer absorbs it until it overflows{self.hint}")
            self._warned += 1
            if len(self.warnings) < KEPT_WARNINGS:   # a live run may last for days: the report stays small
                self.warnings.append(msg)
            self.notice(msg)
        if stage == 0 and now >= self._next:
            self._next = now + self.every
            self.notice(self.line(sources))

    def stats(self, sources: list[Any]) -> dict:
        busiest = int(np.argmax(self.totals))
        procs = [np.fromiter(p, float) if p else np.zeros(1) for p in self.procs]
        proc = procs[busiest]
        audio = self.frames * self.hop_seconds
        status = {}
        for s in sources:
            if hasattr(s, "status"):
                status[s.ctx.block_id if s.ctx else s.type_name] = s.status()
        latencies = [v.get("latency", 0.0) or 0.0 for v in status.values()]
        fills = [v.get("buffer_fill", 0.0) or 0.0 for v in status.values()]
        medians = [float(np.median(p)) for p in procs]
        latency = max(latencies, default=0.0) + max(fills, default=0.0) + sum(medians)
        out = {
            "audio_seconds": audio,
            "real_time_factor": float(self.totals[busiest] / audio) if audio else 0.0,
            "hop_ms": self.hop_seconds * 1e3,
            "processing_ms_median": medians[busiest] * 1e3,
            "processing_ms_p99": float(np.percentile(proc, 99) * 1e3),
            "hops_over_budget": int(max(self.overs)),
            "latency_ms": latency * 1e3,
            "sources": status,
            "warnings": list(self.warnings),
            "warnings_total": self._warned,
        }
        if len(procs) > 1:
            out["stages_processing_ms_median"] = [m * 1e3 for m in medians]
        return out

    def line(self, sources: list[Any]) -> str:
        st = self.stats(sources)
        over = sum(int(v.get("overflows", 0)) for v in st["sources"].values())
        under = sum(int(v.get("underflows", 0)) for v in st["sources"].values())
        stages = st.get("stages_processing_ms_median")
        per_stage = f" (stages {' | '.join(f'{m:.2f}' for m in stages)} ms)" if stages else ""
        return (f"live: {st['audio_seconds']:.1f} s  RTF {st['real_time_factor']:.3f}  hop {st['hop_ms']:.1f} ms: "
                f"median {st['processing_ms_median']:.2f} ms, p99 {st['processing_ms_p99']:.2f} ms{per_stage}  "
                f"latency {st['latency_ms']:.0f} ms  overflows {over}  underflows {under}")

    def final(self, sources: list[Any]) -> dict:
        st = self.stats(sources)
        self.notice(self.line(sources).replace("live:", "live run ended:"))
        for name, s in st["sources"].items():
            for event in s.get("events", [])[:20]:
                self.notice(f"  {name}: {event}")
            if s.get("end_reason"):
                self.notice(f"  {name}: {s['end_reason']}")
        return st
