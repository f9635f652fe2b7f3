"""Graphs of the granular blocks: src -> window -> fft -> ifft -> ola -> wav is the STFT passthrough, bit for bit,
and a block between the FFT and the rest, or another window, is a one-line change."""

from __future__ import annotations

import textwrap
from pathlib import Path

import numpy as np
import pytest
import soundfile as sf

import flowears
from flowears import api

ROOT = Path(__file__).resolve().parents[3]
PASSTHROUGH = ROOT / "graphs" / "passthrough.yaml"

COMPOSED = """\
flowears: 1
args:
  input: {default: demo}
  output: {default: composed.wav}
  frame: {default: 1024}
blocks:
  src:  {type: io.FileSource, path: "${input}", hop: 512}
  win:  {type: dsp.Window, frame: "${frame}"%s}
  fft:  {type: dsp.Fft}
  ifft: {type: dsp.Ifft}
  ola:  {type: dsp.OverlapAdd}
  out:  {type: io.WavSink, path: "${output}"}
connect:
  - src -> win -> fft -> ifft -> ola -> out
"""

LOW_PASS = '''\
import numpy as np
from flowears import Block, In, Out, Param
from flowears.ports import Spectra


class LowPass(Block):
    """Zeroes every bin from `cutoff` up."""

    spectra = In(Spectra("M", "K"))
    out = Out(Spectra("M", "K"))
    cutoff = Param(int, default=100, ge=0, doc="first bin zeroed")

    def process(self, spectra):
        y = spectra.copy()
        y[..., self.cutoff:] = 0
        return {"out": y}
'''


def _composed(tmp_path: Path, window: str = "") -> Path:
    graph = tmp_path / "composed.yaml"
    graph.write_text(COMPOSED % (f", window: {window}" if window else ""))
    return graph


@pytest.mark.parametrize("batch", [1, 64])
@pytest.mark.parametrize("frame", [1024, 2048])
def test_composed_passthrough_is_the_stft_passthrough_bit_for_bit(tmp_path, noise_wav, batch, frame):
    path, x = noise_wav
    args = {"input": str(path), "frame": frame}
    fused = flowears.run(PASSTHROUGH, args={**args, "output": "fused.wav"}, batch=batch, output_dir=tmp_path,
                         taps=["stft.spectra", "istft.samples"], processes=1)
    composed = flowears.run(_composed(tmp_path), args={**args, "output": "composed.wav"}, batch=batch,
                            output_dir=tmp_path, taps=["fft.spectra", "ola.samples"], processes=1)
    y, rate = sf.read(tmp_path / "composed.wav", dtype="float32")
    want, _ = sf.read(tmp_path / "fused.wav", dtype="float32")
    assert rate == 48000 and y.shape == x.shape
    assert y.tobytes() == want.tobytes()
    assert composed.taps["fft.spectra"].tobytes() == fused.taps["stft.spectra"].tobytes()
    assert composed.taps["ola.samples"].tobytes() == fused.taps["istft.samples"].tobytes()
    assert np.abs(y - x).max() < 1e-6 * np.abs(x).max()      # and it is the input


def test_composed_graph_has_the_stft_metadata(tmp_path, noise_wav):
    path, _ = noise_wav
    fused = flowears.load(PASSTHROUGH, args={"input": str(path)})
    composed = flowears.load(_composed(tmp_path), args={"input": str(path)})
    pairs = [(("stft", "spectra"), ("fft", "spectra")), (("istft", "samples"), ("ola", "samples"))]
    for (a, pa), (b, pb) in pairs:
        want, got = fused.out_specs[a][pa], composed.out_specs[b][pb]
        assert (got.kind, got.dtype, got.shape) == (want.kind, want.dtype, want.shape)
        assert got.meta == want.meta          # rate, hop, frame length, window, delay, array
    assert composed.out_specs["win"]["frames"].shape == (8, 1024)
    assert composed.out_specs["fft"]["spectra"].shape == (8, 513)
    meta = composed.out_specs["ola"]["samples"].meta
    assert (meta.frame_length, meta.window, meta.delay) == (1024, "power_complementary", 512)


def test_another_window_is_one_line_and_still_reconstructs(tmp_path, noise_wav):
    path, x = noise_wav
    flowears.run(_composed(tmp_path, "hann"), args={"input": str(path)}, output_dir=tmp_path, processes=1)
    y, _ = sf.read(tmp_path / "composed.wav", dtype="float32")
    assert np.abs(y - x).max() < 1e-5                  # OverlapAdd synthesizes with hann's dual
    with_stft = tmp_path / "hann_stft.yaml"
    with_stft.write_text(PASSTHROUGH.read_text().replace('frame: "${frame}"}', 'frame: "${frame}", window: hann}'))
    flowears.run(with_stft, args={"input": str(path), "output": "stft.wav"}, output_dir=tmp_path, processes=1)
    assert sf.read(tmp_path / "stft.wav", dtype="float32")[0].tobytes() == y.tobytes()


def test_a_block_between_the_fft_and_the_rest(tmp_path):
    rate, n, low, high = 48000, 1024, 20, 300          # two tones on bins 20 and 300 of a 1024-point frame
    t = np.arange(2 * rate) / rate
    tones = {b: np.sin(2 * np.pi * b * rate / n * t) for b in (low, high)}
    x = (0.3 * (tones[low] + tones[high]))[:, None].repeat(2, axis=1).astype(np.float32)
    sf.write(tmp_path / "tones.wav", x, rate, subtype="FLOAT")
    (tmp_path / "low_pass.py").write_text(LOW_PASS)
    graph = tmp_path / "gated.yaml"
    graph.write_text(textwrap.dedent("""\
        flowears: 1
        blocks:
          src:  {type: io.FileSource, path: tones.wav, hop: 512}
          win:  {type: dsp.Window, frame: 1024}
          fft:  {type: dsp.Fft}
          gate: {type: ./low_pass.py:LowPass, cutoff: 100}
          ifft: {type: dsp.Ifft}
          ola:  {type: dsp.OverlapAdd}
          out:  {type: io.WavSink, path: gated.wav}
        connect:
          - src -> win -> fft -> gate -> ifft -> ola -> out
        """))
    assert api.check(graph) == []
    flowears.run(graph, output_dir=tmp_path, processes=1)
    y, _ = sf.read(tmp_path / "gated.wav", dtype="float32")
    assert y.shape == x.shape
    mid = slice(rate // 4, -rate // 4)                 # away from the edges of the recording
    for ch in range(2):
        gain = {b: 2 * np.mean(y[mid, ch] * tones[b][mid]) / 0.3 for b in (low, high)}
        assert abs(gain[low] - 1) < 1e-3, gain         # the low tone passes, aligned with the input
        assert abs(gain[high]) < 1e-3, gain            # the high one is gone
