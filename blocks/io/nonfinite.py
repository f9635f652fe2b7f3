"""NaN and infinite input samples: found in one pass per block read, refused by default or set to 0 on request.

A broken driver or a float file from another tool can hold NaN or inf. Let through, they surface far
downstream (an index error in localization, NaN in every output); so every source checks what it reads.
"""

from __future__ import annotations

import numpy as np

from flowears.block import BlockError
from flowears.params import Param

CHOICES = ("error", "zero")


def nonfinite_param() -> Param:
    """The ``nonfinite`` parameter shared by the sources."""
    return Param(str, default="error", choices=CHOICES,
                 doc="NaN or infinite input samples: 'error' stops the run naming the channel and time; "
                     "'zero' sets them to 0 and counts them (repaired_samples, in run.json)")


class FiniteGuard:
    """Checks blocks of samples in reading order, and repairs them when asked.

    Parameters
    ----------
    mode : str
        ``"error"`` or ``"zero"``.
    rate : float
        Sample rate, Hz (for the times in the messages).

    Attributes
    ----------
    repaired : int
        Samples set to 0 so far (one per channel and time).
    first : tuple of int or None
        ``(sample index, channel)`` of the first repaired sample.
    """

    def __init__(self, mode: str, rate: float) -> None:
        self.mode, self.rate = mode, float(rate)
        self.repaired = 0
        self.first: tuple[int, int] | None = None
        self.said = False

    def where(self, index: int, channel: int) -> str:
        return f"channel {channel} (counting from 0) at {index / self.rate:.3f} s (sample {index})"

    def check(self, block: np.ndarray, start: int, what: str, fix: str,
              cause: str = "the input is damaged (a broken driver, or a tool that wrote NaN). Repair or "
                           "re-export it") -> np.ndarray:
        """Return ``block`` with no NaN or inf, or raise.

        Parameters
        ----------
        block : numpy.ndarray
            ``(n, M)`` float samples, modified in place when repaired.
        start : int
            Index of ``block[0]`` in the whole input, samples.
        what : str
            The input, for the message (``"rec.wav"``, ``"device hw:1,0"``).
        fix : str
            How to set the parameter, for the message (``"--set src.nonfinite=zero"``).
        cause : str
            What probably happened and what to do about it, for the message.

        Raises
        ------
        BlockError
            In ``"error"`` mode, naming the first bad sample's channel, time and value.
        """
        # A sum is one pass without a temporary; NaN and inf always reach it. A finite overflow of the
        # sum only costs the exact check below.
        if np.isfinite(block.sum()):
            return block
        bad = ~np.isfinite(block)
        if not bad.any():
            return block
        row = int(np.argmax(bad.any(axis=1)))
        ch = int(np.argmax(bad[row]))
        if self.mode == "zero":
            self.repaired += int(np.count_nonzero(bad))
            self.first = self.first or (start + row, ch)
            block[bad] = 0.0
            return block
        x = block[row, ch]
        value = "NaN" if np.isnan(x) else "+inf" if x > 0 else "-inf"
        count = int(np.count_nonzero(bad))
        more = (f", the first of {count} non-finite samples in {start / self.rate:.3f}-"
                f"{(start + len(block)) / self.rate:.3f} s" if count > 1 else "")
        i = start + row
        raise BlockError(f"{what}: channel {ch} (counting from 0) is {value} at {i / self.rate:.3f} s (sample "
                         f"{i}{more}); {cause}, or set nonfinite: zero ({fix}) to replace such samples with 0 "
                         f"and count them")

    def summary(self, what: str) -> str:
        """One line for the end of the run when samples were repaired ('' when none were, or once said)."""
        if not self.repaired or self.first is None or self.said:
            return ""
        self.said = True
        return (f"{what}: replaced {self.repaired} non-finite samples with 0 (nonfinite: zero); the first in "
                f"{self.where(*self.first)}")
