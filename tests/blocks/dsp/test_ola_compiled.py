"""The ISTFT's window and overlap-add in C (blocks/dsp/_ola.c) give the numpy code's samples, bit for bit."""

from __future__ import annotations

import numpy as np
import pytest

from flowears.block import StreamMeta
from flowears.blocks import native
from flowears.blocks.dsp import Istft, SourceIstft
from flowears.testing import run_block

META = StreamMeta(sample_rate=48000.0, hop=256, frame_length=1024, window="power_complementary")


def _spectra(t: int, c: int, empty_rows: bool) -> np.ndarray:
    rng = np.random.default_rng(t + c)
    x = (rng.standard_normal((t, c, 513)) + 1j * rng.standard_normal((t, c, 513))).astype(np.complex64)
    if empty_rows:                       # empty source slots: all +0 spectra, skipped by the inverse FFT
        x[:, 1:] = 0
        x[5:9, 0] = 0
    return x


@pytest.mark.parametrize("cls, empty_rows", [(Istft, False), (SourceIstft, True), (SourceIstft, False)])
@pytest.mark.parametrize("batch", [1, 3, 64])
def test_compiled_overlap_add_same_bits(cls, empty_rows: bool, batch: int, monkeypatch: pytest.MonkeyPatch) -> None:
    if native.library() is None:
        pytest.skip("the C kernels are not built (pip install -e .)")
    spectra = _spectra(40, 6, empty_rows)
    compiled = run_block(cls(), {"spectra": spectra}, META, batch=batch)["samples"]
    monkeypatch.setattr(native, "library", lambda: None)
    numpy_path = run_block(cls(), {"spectra": spectra}, META, batch=1)["samples"]
    assert compiled.shape == numpy_path.shape and compiled.tobytes() == numpy_path.tobytes()
    assert np.abs(numpy_path).max() > 0
