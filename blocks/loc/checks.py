"""What the localizers check before running: the band against itself and the stream, and the array's
geometry against the full-sphere search.

Every check here depends on parameters and stream metadata only, so it runs when the graph loads
(``check_params`` and ``derive``) and ``flowears check`` reports it at the parameter's file:line:col.

Geometry: the localizers search a full-sphere grid (an icosphere; they offer no ring or hemisphere
grid).  Microphones on one line cannot tell apart the directions on a cone around that line, so such
an array (two microphones are always one) is an error.  A planar array cannot tell a direction from
its mirror image through the plane: that is not an error but documented behaviour
(:mod:`.planar`): the localizers report every direction on the side the plane's normal points to, up
for a horizontal board, where a board on a robot listens.
"""

from __future__ import annotations

import numpy as np

from flowears.arrays import MicArray
from flowears.block import Block, BlockError, ParamProblems, RunContext, StreamMeta

COLLINEAR_TOLERANCE = 1e-3  # m: microphones this close to a line count as on it (as planar.PLANAR_TOLERANCE)


def check_band(block: Block, meta: StreamMeta) -> None:
    """Raise :class:`ParamProblems` if the band holds no frequency bin of the stream.

    ``f_high`` above Nyquist is clipped to it (documented); ``f_low`` at or above Nyquist, or a band
    narrower than the bin spacing that falls between two bins, leaves nothing to localize with.
    """
    fs, n = meta.sample_rate, meta.frame_length
    nyquist = fs / 2
    where = meta.origins.get("sample_rate")
    rate = f"{fs:g} Hz" + (f", from {where}" if where else "")
    if block.f_low >= nyquist:
        raise ParamProblems([("f_low", f"must be below the Nyquist frequency {nyquist:g} Hz of the stream "
                                       f"(sample rate {rate}); got {block.f_low:g} Hz")])
    k = np.arange(n // 2 + 1) * fs / n
    if not np.any((k >= block.f_low) & (k <= min(block.f_high, nyquist)) & (k > 0)):
        raise ParamProblems([("f_low", f"leaves no frequency bin below f_high: the band {block.f_low:g}-"
                                       f"{block.f_high:g} Hz falls between two bins, {fs / n:g} Hz apart "
                                       f"(sample rate {rate}; frame {n}); widen the band")])


def array_label(arr: MicArray) -> str:
    """The array's name and, when it came from a file, the file."""
    return f"{arr.name} ({arr.path})" if arr.path is not None else arr.name


def check_geometry(block: Block, arr: MicArray, meta: StreamMeta) -> None:
    """Raise if the array cannot localize over the full sphere: fewer than 3 microphones or all on one line.

    The problem is reported at the block's ``array`` parameter when it names the array, else at the
    block, naming where the stream's array came from.
    """
    centred = arr.positions - arr.positions.mean(axis=0)
    s = np.linalg.svd(centred, compute_uv=False)
    if arr.count >= 3 and s.size >= 2 and s[1] > COLLINEAR_TOLERANCE * max(1.0, np.sqrt(arr.count)):
        return
    what = f"has only {arr.count} microphones" if arr.count < 3 else f"has its {arr.count} microphones on one line"
    why = (f"{array_label(arr)} {what}: a full-sphere search cannot tell apart the directions on a cone around "
           "the line through them (they give the same delays), and this block offers no ring grid; use an array "
           "with 3 or more microphones not all on one line")
    if block.array is not None:
        raise ParamProblems([("array", why)])
    origin = meta.origins.get("array")
    raise BlockError(f"the array {why}" + (f" (the stream's array, from {origin})" if origin else ""))


def own_array_size(block: Block) -> dict[str, int]:
    """``sizes`` of a block with an ``array`` parameter: M is its microphone count, so the checker
    compares it with the spectra's channels before anything runs."""
    return {"M": block.array.count} if block.array is not None else {}


def stream_array(block: Block, meta: StreamMeta) -> MicArray:
    """The block's ``array`` parameter, else the stream's; a :class:`BlockError` if neither is known."""
    arr = block.array if block.array is not None else meta.array
    if arr is None:
        raise BlockError(f"{block.type_name} needs the microphone geometry: set its 'array' parameter "
                         "(a file of hardware/arrays/ or a list of [x, y, z]) or use a source that carries one")
    return arr


def array_for_run(block: Block, ctx: RunContext) -> MicArray:
    """The array a localizer runs with, checked against the stream and the spectra's channel count."""
    check_stream(block, ctx.meta)
    arr = stream_array(block, ctx.meta)
    if ctx.sizes.get("M") not in (None, arr.count):
        raise BlockError(f"{block.type_name}: the array {arr.name} has {arr.count} microphones but the "
                         f"spectra have {ctx.sizes['M']} channels")
    return arr


def check_stream(block: Block, meta: StreamMeta) -> None:
    """Raise a :class:`BlockError` unless the stream says its sample rate and frame length."""
    missing = [n for n in ("sample_rate", "frame_length") if getattr(meta, n) is None]
    if missing:
        raise BlockError(f"{block.type_name} needs {' and '.join(missing)} on its input stream "
                         "(connect it after an STFT)")
