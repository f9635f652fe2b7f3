"""Which ports of a checked graph the monitor shows: the tracks, the potential sources, the sources' audio."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

Key = tuple[str, str]   # (block id, output port)


@dataclass
class Streams:
    """The ports the page draws from and what their frames mean.

    Attributes
    ----------
    tracks, potentials : (str, str) or None
        The output port of kind ``tracks`` (``(S, 5)`` per frame: id, x, y, z, activity) and of kind
        ``potentials`` (``(Q, 5)``: x, y, z, energy, probability), None when the graph has none.
    audio : dict of str to ((str, str), (str, str))
        Per-source audio the page can listen to, by label (the sink it feeds, e.g. ``"postfiltered"``):
        the ``(T, S, H)`` audio port and the tracks port whose slot ids name its rows.
    sample_rate : float or None
        Hz.
    hop : int
        Samples per frame.
    t0 : float
        Time of frame 0 of the tracks on the input timeline, s (the analysis frame's centre, as ``tracks.jsonl``).
    array : dict or None
        ``{"name", "positions"}`` (metres, the array's frame) for the sphere.
    """

    tracks: Key | None = None
    potentials: Key | None = None
    audio: dict[str, tuple[Key, Key]] = field(default_factory=dict)
    sample_rate: float | None = None
    hop: int = 1
    t0: float = 0.0
    array: dict | None = None

    @property
    def frame_rate(self) -> float | None:
        return self.sample_rate / self.hop if self.sample_rate else None

    def frame_time(self, frame: int) -> float:
        """Seconds on the input timeline of frame ``frame``."""
        return self.t0 + frame * self.hop / (self.sample_rate or 1.0)


def find_streams(checked: Any) -> Streams:
    """The monitor's :class:`Streams` of a checked graph: the first tracks and potentials ports in
    topological order, and every per-source audio port that a sink with a ``tracks`` input reads."""
    out = Streams()
    for b in checked.order:
        for port, spec in checked.out_specs[b].items():
            if spec.kind == "tracks" and out.tracks is None:
                out.tracks = (b, port)
                meta = spec.meta
                out.sample_rate, out.hop = meta.sample_rate, meta.hop or 1
                n = meta.frame_length or out.hop
                out.t0 = (out.hop - n / 2 - meta.delay) / (meta.sample_rate or 1.0)
                if meta.array is not None:
                    out.array = {"name": meta.array.name, "positions": meta.array.positions.tolist()}
            elif spec.kind == "potentials" and out.potentials is None:
                out.potentials = (b, port)
    for b in checked.order:
        edges = checked.in_edges[b]
        audio = next((e for e in edges.values() if checked.out_specs[e.src][e.src_port].kind == "source_audio"), None)
        tracks = next((e for e in edges.values() if checked.out_specs[e.src][e.src_port].kind == "tracks"), None)
        if audio is not None and tracks is not None:
            out.audio[b] = ((audio.src, audio.src_port), (tracks.src, tracks.src_port))
    if out.sample_rate is None:   # no tracks: take the rate from the first source
        first = next(iter(checked.out_specs[checked.sources[0]].values())).meta
        out.sample_rate, out.hop = first.sample_rate, first.hop or 1
        if first.array is not None and out.array is None:
            out.array = {"name": first.array.name, "positions": first.array.positions.tolist()}
    return out
