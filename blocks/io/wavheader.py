"""What a WAV file's header says about its data chunk, against the bytes really in the file.

libsndfile counts the frames of a WAV from the file size when the data chunk claims more than is there
(an interrupted recording), and silently; this reads the RIFF chunk list (a few hundred bytes) so the
source can say so.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from pathlib import Path

MAX_CHUNKS = 64          # a WAV has a handful before 'data'; more means garbage
STREAMING = 0xFFFFFFFF   # the size a streaming writer leaves: "to the end of the file"


@dataclass(frozen=True)
class DataChunk:
    """The data chunk of a WAV file.

    Attributes
    ----------
    declared : int
        Bytes of audio the header claims (the ds64 chunk's figure for RF64).
    present : int
        Bytes after the chunk's start really in the file (may include chunks that follow it).
    bytes_per_second : float
        From the format chunk (``0`` when it is missing or broken).
    """

    declared: int
    present: int
    bytes_per_second: float

    @property
    def truncated(self) -> bool:
        return self.declared > self.present

    @property
    def unfinished(self) -> bool:
        """The header was never brought up to date (0 bytes declared, audio present)."""
        return self.declared == 0 and self.present > 0

    def seconds(self, nbytes: int) -> float:
        return nbytes / self.bytes_per_second if self.bytes_per_second > 0 else 0.0


def data_chunk(path: str | Path) -> DataChunk | None:
    """Read the chunk list of a RIFF/RF64 WAVE file up to its data chunk.

    Returns
    -------
    DataChunk or None
        ``None`` for a file that is not WAV, a streaming size (0xFFFFFFFF without ds64), or a chunk list
        too damaged to follow (libsndfile then gives its own error).
    """
    try:
        with open(path, "rb") as f:
            head = f.read(12)
            if len(head) < 12 or head[:4] not in (b"RIFF", b"RF64", b"BW64") or head[8:12] != b"WAVE":
                return None
            size = Path(path).stat().st_size
            ds64 = None
            rate_bytes = 0.0
            pos = 12
            for _ in range(MAX_CHUNKS):
                f.seek(pos)
                hdr = f.read(8)
                if len(hdr) < 8:
                    return None
                cid, clen = hdr[:4], struct.unpack("<I", hdr[4:])[0]
                if cid == b"data":
                    declared = clen
                    if clen == STREAMING:
                        if ds64 is None:
                            return None
                        declared = ds64
                    return DataChunk(declared, size - pos - 8, rate_bytes)
                body = f.read(min(clen, 28))
                if cid == b"ds64" and len(body) >= 16:
                    ds64 = struct.unpack("<Q", body[8:16])[0]
                elif cid == b"fmt " and len(body) >= 14:
                    rate, avg, align = struct.unpack("<IIH", body[4:14])
                    rate_bytes = float(avg or rate * align)
                pos += 8 + clen + (clen & 1)  # chunks are padded to an even size
            return None
    except OSError:
        return None
