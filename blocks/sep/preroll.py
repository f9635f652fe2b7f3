"""Pre-roll: the separation chain runs a little late so that each source's audio starts before its track did.

A tracker shows a talker only once it has heard it for a while: its potentials must point at the talker,
then ``confirm_time`` of evidence must gather (0.1-0.3 s in reverberant rooms). Everything before that is
missing from the talker's separated audio, and it is the start of a sentence, which a listener and a
recognizer need most. Speech recognizers' voice-activity front ends keep a pre-roll buffer for the same
reason. :class:`Preroll` delays the microphone spectra and the tracks by ``time`` and, looking that far
ahead, starts each track in its slot up to ``time`` before it appeared, at the direction where it first
appeared. The tracks the graph writes or publishes stay as they are (no added latency); only the audio
is ``time`` late, and every sink that aligns with the input (``io.SourceWavs``) removes that delay.
"""

from __future__ import annotations

from collections import deque

import numpy as np

from flowears.block import Block, BlockError, RunContext, StreamMeta
from flowears.params import Param
from flowears.ports import In, Out, Spectra, Tracks


def preroll_tracks(tracks: np.ndarray, frames: int, lookahead: int) -> np.ndarray:
    """The first ``frames`` frames of ``tracks``, each empty slot filled from the next ``lookahead`` frames.

    A slot empty in frame ``i`` takes the track that next holds it, if that happens by frame ``i +
    lookahead`` and that id is nowhere in frame ``i`` (as it first appears there: id, direction, activity).
    Applied frame after frame, a track starts ``lookahead`` frames early and gaps in a slot shorter than
    ``lookahead`` are bridged.

    Parameters
    ----------
    tracks : numpy.ndarray
        ``(frames + lookahead, S, 5)`` tracks: id (-1 empty), x, y, z, activity.
    frames : int
        Frames to return.
    lookahead : int
        Frames looked ahead, >= 1.

    Returns
    -------
    numpy.ndarray
        ``(frames, S, 5)``.
    """
    n, s = tracks.shape[:2]
    out = tracks[:frames].copy()
    occupied = tracks[:, :, 0] >= 0
    # next[j, k]: the first frame >= j in which slot k is held (n: none)
    at = np.where(occupied, np.arange(n)[:, None], n)
    nxt = np.minimum.accumulate(at[::-1], axis=0)[::-1]
    ahead = nxt[1:frames + 1]                                               # (frames, S)
    fill = ~occupied[:frames] & (ahead - np.arange(frames)[:, None] <= lookahead)
    if not fill.any():
        return out
    rows, slots = np.nonzero(fill)
    cand = tracks[ahead[rows, slots], slots]                                # (R, 5)
    # an id already in another slot of that frame is not started twice
    elsewhere = (tracks[rows, :, 0] == cand[:, :1]).any(axis=1)
    keep = ~elsewhere
    out[rows[keep], slots[keep]] = cand[keep]
    return out


class Preroll(Block):
    """Delays the spectra and the tracks by ``time`` and starts each track up to ``time`` before it appeared.

    Put it between the tracker and the separation chain (``sep.Gss``, ``sep.PostFilter``, the source sinks):
    a source's separated and post-filtered audio then starts ``time`` before its track does, where the first
    words of a talker are, and a gap shorter than ``time`` within a track is bridged. The cost is ``time`` of
    latency on the audio only; tracks taken from the tracker itself are not delayed.
    """

    cost = 0.2  # relative CPU per frame, for flowears.stages

    spectra = In(Spectra("M", "K"), doc="microphone spectra (from dsp.Stft)")
    tracks = In(Tracks("S"), doc="tracked sources (from the tracker)")
    delayed = Out(Spectra("M", "K"), doc="the spectra, ``time`` late")
    prerolled = Out(Tracks("S"), doc="the tracks, ``time`` late, each starting up to ``time`` before it appeared")

    time = Param(float, default=0.2, ge=0, le=2, unit="s",
                 doc="pre-roll: how long before its track a source's audio starts (the audio's added latency)")

    def _frames(self, meta: StreamMeta) -> int:
        if not self.time:
            return 0
        if meta.frame_rate is None:
            raise BlockError(f"{self.type_name}: time is in seconds, but the stream has no hop and sample rate; "
                             "connect a source that gives them, or set time to 0")
        return int(round(self.time * meta.frame_rate))

    def derive(self, meta: StreamMeta) -> StreamMeta:
        frames = self._frames(meta)
        return meta.with_(f"{self.type_name} time={self.time:g}", delay=meta.delay + frames * (meta.hop or 0))

    def start(self, ctx: RunContext) -> None:
        self._lookahead = self._frames(ctx.meta)
        self.reset()

    def reset(self) -> None:
        self._spectra: np.ndarray | None = None    # (L, M, K) ring of the last L frames, not yet given out
        self._tracks: np.ndarray | None = None     # (L, S, 5) ring of their tracks
        self._head = 0                             # where the oldest of them is, in both rings
        self._held: deque[list[bool]] = deque()    # each held frame's occupied slots, oldest first
        self._count: list[int] = []                # per slot: held frames in which it is occupied

    def process(self, spectra: np.ndarray, tracks: np.ndarray) -> dict[str, np.ndarray]:
        look = self._lookahead
        t = spectra.shape[0]
        if not look or not t:
            return {"delayed": spectra, "prerolled": tracks}
        if self._spectra is None:     # the stream starts with L frames of silence and no tracks
            self._spectra = np.zeros((look,) + spectra.shape[1:], dtype=spectra.dtype)
            self._tracks = np.full((look,) + tracks.shape[1:], -1.0)
            self._held = deque([[False] * tracks.shape[1]] * look)
            self._count = [0] * tracks.shape[1]
        # one frame (live): preroll_tracks only when the frame going out has an empty slot held later
        window = None
        if t > 1 or self._slide(tracks[0, :, 0].tolist()):
            window = np.concatenate([self._in_order(self._tracks), tracks])
        head = self._head
        gone, self._head = _shift(self._tracks, tracks, head)
        delayed, _ = _shift(self._spectra, spectra, head)
        if t > 1:
            occupied = self._in_order(self._tracks)[:, :, 0] >= 0
            self._held = deque(occupied.tolist())
            self._count = occupied.sum(axis=0).tolist()
        return {"delayed": delayed, "prerolled": gone if window is None else preroll_tracks(window, t, look)}

    def _in_order(self, ring: np.ndarray) -> np.ndarray:
        head = self._head
        return np.concatenate([ring[head:], ring[:head]]) if head else ring

    def _slide(self, ids: list[float]) -> bool:
        """Count one new frame's occupied slots in and the oldest's out; whether a slot empty in the oldest is
        held in one of the frames after it (then :func:`preroll_tracks` has something to fill)."""
        new = [i >= 0 for i in ids]
        old = self._held.popleft()
        self._count = [c - o + n for c, o, n in zip(self._count, old, new)]
        self._held.append(new)
        return any(c and not o for o, c in zip(old, self._count))


def _shift(ring: np.ndarray, new: np.ndarray, head: int) -> tuple[np.ndarray, int]:
    """Push ``new`` ``(T, ...)`` frames through a ring of L frames whose oldest is at ``head``: the T frames that
    come out (the oldest held, then the first new ones when T > L) and the ring's new head."""
    t, look = new.shape[0], ring.shape[0]
    if t >= look:
        out = np.concatenate([ring[head:], ring[:head], new[:t - look]])
        ring[:] = new[t - look:]
        return out, 0
    if t == 1:                        # live: the oldest frame goes out, the new one takes its place
        out = ring[head:head + 1].copy()
        ring[head] = new[0]
    else:
        at = (head + np.arange(t)) % look
        out = ring[at]
        ring[at] = new
    return out, (head + t) % look
