"""The scheduler end to end: reconstruction, batch invariance, taps, reset, custom blocks, swaps, subgraphs."""

from __future__ import annotations

import textwrap
from pathlib import Path

import numpy as np
import pytest
import soundfile as sf

import flowears
from flowears.block import Clock, RunContext, StreamMeta
from flowears.blocks.dsp import Istft, Stft
from flowears.testing import assert_matches_golden, run_block

ROOT = Path(__file__).resolve().parents[2]
PASSTHROUGH = ROOT / "graphs" / "passthrough.yaml"


def _relative_error(y: np.ndarray, x: np.ndarray) -> float:
    return float(np.abs(y - x).max() / np.abs(x).max())


@pytest.mark.parametrize("frame", [1024, 2048])
def test_passthrough_reconstructs_for_t1_and_t64(tmp_path, noise_wav, frame):
    path, x = noise_wav
    outs = {}
    for batch in (1, 64):
        result = flowears.run(PASSTHROUGH, args={"input": str(path), "output": f"out{batch}.wav", "frame": frame},
                              batch=batch, output_dir=tmp_path, taps=["stft.spectra", "istft.samples"])
        y, rate = sf.read(tmp_path / f"out{batch}.wav", dtype="float32")
        assert rate == 48000 and y.shape == x.shape
        assert _relative_error(y, x) < 1e-6
        outs[batch] = (y, result.taps)
    np.testing.assert_array_equal(outs[1][0], outs[64][0])
    for tap in ("stft.spectra", "istft.samples"):
        assert np.array_equal(outs[1][1][tap], outs[64][1][tap]), tap


def test_zero_frame_batches_are_fine():
    meta = StreamMeta(sample_rate=16000.0, hop=128)
    stft = Stft(frame=256)
    out = run_block(stft, {"samples": np.zeros((0, 3, 128), np.float32)}, meta.with_("test"))
    assert out["spectra"].shape == (0, 3, 129)
    istft = Istft()
    meta2 = stft.derive(meta)
    out = run_block(istft, {"spectra": np.zeros((0, 3, 129), np.complex64)}, meta2)
    assert out["samples"].shape == (0, 3, 128)


def test_stft_frames_follow_the_documented_convention():
    rng = np.random.default_rng(1)
    x = rng.standard_normal((2, 4 * 64)).astype(np.float32)
    stft = Stft(frame=128)
    meta = StreamMeta(sample_rate=8000.0, hop=64)
    spectra = run_block(stft, {"samples": x.reshape(2, 4, 64).transpose(1, 0, 2)}, meta, batch=3)["spectra"]
    from flowears.blocks.dsp.windows import analysis_window

    w = analysis_window("power_complementary", 128, 64)
    padded = np.concatenate([np.zeros((2, 64), np.float32), x], axis=1)
    for l in range(4):  # frame l covers [(l+1)H - N, (l+1)H)
        want = np.fft.rfft(padded[:, l * 64:l * 64 + 128] * w, axis=-1)
        np.testing.assert_allclose(spectra[l], want, rtol=1e-4, atol=1e-4)


def test_reset_then_rerun_gives_the_same_output():
    meta = StreamMeta(sample_rate=16000.0, hop=128)
    x = np.random.default_rng(2).standard_normal((9, 2, 128)).astype(np.float32)
    stft = Stft(frame=512)
    ctx = RunContext("stft", {"samples": meta}, {"spectra": stft.derive(meta)}, {"M": 2, "H": 128, "K": 257},
                     0, Path("."), Clock())
    stft.ctx = ctx
    stft.start(ctx)
    first = stft.process(samples=x)["spectra"]
    stft.reset()
    again = stft.process(samples=x)["spectra"]
    np.testing.assert_array_equal(first, again)


def test_taps_go_to_an_npz_file(tmp_path, noise_wav):
    path, _ = noise_wav
    tap_file = tmp_path / "taps.npz"
    result = flowears.run(PASSTHROUGH, args={"input": str(path)}, output_dir=tmp_path, taps=["stft.spectra"],
                          tap_file=tap_file)
    with np.load(tap_file) as z:
        assert z.files == ["stft.spectra"]
        np.testing.assert_array_equal(z["stft.spectra"], result.taps["stft.spectra"])
    # frames: ceil(n / hop) real frames plus the drain of the ISTFT delay (N - H = 512: one frame)
    assert result.taps["stft.spectra"].shape == (-(-62400 // 512) + 1, 8, 513)


def test_unknown_tap_is_a_clear_error(tmp_path, noise_wav):
    path, _ = noise_wav
    from flowears.scheduler import RunError

    with pytest.raises(RunError, match=r"--tap stft\.spectrum: block 'stft' has no connected port 'spectrum'.*"
                                       r"did you mean 'spectra'"):
        flowears.run(PASSTHROUGH, args={"input": str(path)}, output_dir=tmp_path, taps=["stft.spectrum"])


def test_golden_comparison(tmp_path, monkeypatch):
    taps = {"a.b": np.arange(6.0).reshape(2, 3)}
    golden = tmp_path / "g.npz"
    with pytest.raises(AssertionError, match="does not exist"):
        assert_matches_golden(taps, golden)
    monkeypatch.setenv("FLOWEARS_UPDATE_GOLDENS", "1")
    assert_matches_golden(taps, golden)
    monkeypatch.delenv("FLOWEARS_UPDATE_GOLDENS")
    assert_matches_golden({"a.b": taps["a.b"] + 1e-9}, golden)
    with pytest.raises(AssertionError):
        assert_matches_golden({"a.b": taps["a.b"] + 0.1}, golden)


CUSTOM = '''
import numpy as np
from flowears import Block, In, Out, Param
from flowears.ports import Samples


class Gate(Block):
    """Zeroes hops whose RMS is below a threshold."""

    samples = In(Samples("M", "H"))
    out = Out(Samples("M", "H"))
    threshold = Param(float, default=0.05, ge=0, doc="RMS threshold")

    def process(self, samples):
        rms = np.sqrt((samples ** 2).mean(axis=(1, 2), keepdims=True))
        return {"out": np.where(rms >= self.threshold, samples, 0).astype(np.float32)}
'''


def _graph(tmp_path: Path, gate_type: str, extra: str = "") -> Path:
    g = tmp_path / "gated.yaml"
    g.write_text(textwrap.dedent(f"""\
        flowears: 1
        args:
          input: {{default: in.wav}}
        blocks:
          src:  {{type: io.FileSource, path: "${{input}}", hop: 256}}
          gate: {{type: {gate_type}{extra}}}
          out:  {{type: io.WavSink, path: gated.wav}}
        connect:
          - src -> gate -> out
        """))
    return g


def test_custom_block_from_a_file(tmp_path):
    (tmp_path / "my_blocks.py").write_text(CUSTOM)
    x = np.zeros((256 * 6, 2), np.float32)
    x[256 * 2:256 * 4] = 0.5
    x[256 * 4:] = 0.01
    sf.write(tmp_path / "in.wav", x, 16000, subtype="FLOAT")
    graph = _graph(tmp_path, "./my_blocks.py:Gate", ", threshold: 0.1")
    flowears.run(graph, args={"input": str(tmp_path / "in.wav")}, output_dir=tmp_path)
    y, _ = sf.read(tmp_path / "gated.wav", dtype="float32")
    np.testing.assert_array_equal(y[256 * 2:256 * 4], x[256 * 2:256 * 4])
    assert not y[256 * 4:].any()
    text = __import__("flowears.reference", fromlist=["block_text"]).block_text(
        __import__("flowears.registry", fromlist=["resolve"]).resolve("./my_blocks.py:Gate", tmp_path))
    assert "threshold" in text and "RMS threshold" in text


def test_swapping_a_block_type_is_one_line(tmp_path):
    (tmp_path / "my_blocks.py").write_text(CUSTOM)
    x = (np.random.default_rng(3).standard_normal((256 * 4, 2)) * 0.2).astype(np.float32)
    sf.write(tmp_path / "in.wav", x, 16000, subtype="FLOAT")
    graph = _graph(tmp_path, "./my_blocks.py:Gate")
    flowears.run(graph, output_dir=tmp_path, args={"input": str(tmp_path / "in.wav")})
    gated, _ = sf.read(tmp_path / "gated.wav", dtype="float32")
    text = graph.read_text().replace("type: ./my_blocks.py:Gate", "type: dsp.Gain, db: -6")
    assert sum(a != b for a, b in zip(text.splitlines(), graph.read_text().splitlines())) == 1
    graph.write_text(text)
    flowears.run(graph, output_dir=tmp_path, args={"input": str(tmp_path / "in.wav")})
    halved, _ = sf.read(tmp_path / "gated.wav", dtype="float32")
    np.testing.assert_allclose(gated, x, atol=0)
    np.testing.assert_allclose(halved, x * 10 ** (-6 / 20), rtol=1e-6)


def test_subgraph_expands_into_namespaced_ids(tmp_path, noise_wav):
    path, x = noise_wav
    lib = tmp_path / "lib"
    lib.mkdir()
    (lib / "analysis.yaml").write_text(textwrap.dedent("""\
        flowears: 1
        args:
          frame: {default: 1024, doc: frame length}
        blocks:
          stft: {type: dsp.Stft, frame: "${frame}"}
          istft: {type: dsp.Istft}
        connect:
          - stft -> istft
        ports:
          samples: stft.samples
          resynth: istft.samples
        """))
    graph = tmp_path / "top.yaml"
    graph.write_text(textwrap.dedent("""\
        flowears: 1
        blocks:
          src: {type: io.FileSource, path: x.wav}
          front: {type: lib/analysis.yaml, frame: 2048}
          out: {type: io.WavSink, path: y.wav}
        connect:
          - src -> front
          - front.resynth -> out
        """).replace("x.wav", str(path)))
    checked = flowears.load(graph, sets={"front.stft.window": "power_complementary"})
    assert set(checked.blocks) == {"src", "front.stft", "front.istft", "out"}
    assert checked.blocks["front.stft"].frame == 2048
    result = flowears.run(checked, output_dir=tmp_path, taps=["front.stft.spectra"])
    assert result.taps["front.stft.spectra"].shape[-1] == 1025
    y, _ = sf.read(tmp_path / "y.wav", dtype="float32")
    assert _relative_error(y, x) < 1e-6


def test_args_and_sets_override(tmp_path, noise_wav):
    path, _ = noise_wav
    checked = flowears.load(PASSTHROUGH, args={"input": str(path), "frame": 2048}, sets={"src.hop": 256})
    assert checked.blocks["stft"].frame == 2048
    assert checked.blocks["src"].hop == 256
    with pytest.raises(flowears.GraphError, match=r"(?s)--set sfft\.frame: no block 'sfft'.*did you mean 'stft'"):
        flowears.load(PASSTHROUGH, args={"input": str(path)}, sets={"sfft.frame": 512})
    with pytest.raises(flowears.GraphError, match=r"(?s)has no argument 'inptu'.*did you mean 'input'"):
        flowears.load(PASSTHROUGH, args={"inptu": str(path)})


def test_entry_point_blocks_are_found(tmp_path, monkeypatch):
    (tmp_path / "fe_plugin_blocks.py").write_text(CUSTOM)
    dist = tmp_path / "fe_plugin-0.1.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: fe-plugin\nVersion: 0.1\n")
    (dist / "entry_points.txt").write_text("[flowears.blocks]\nplugin.Gate = fe_plugin_blocks:Gate\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    from flowears.registry import library_blocks, resolve

    library_blocks.cache_clear()
    try:
        cls = resolve("plugin.Gate", tmp_path)
        assert cls.__name__ == "Gate" and "plugin.Gate" in library_blocks()
    finally:
        library_blocks.cache_clear()


BROKEN = '''
import numpy as np
from flowears import Block, In, Out, Param
from flowears.ports import Samples


class Broken(Block):
    """Returns its output wrong in the way its ``how`` says."""

    samples = In(Samples("M", "H"))
    out = Out(Samples("M", "H"))
    how = Param(str, default="shape")

    def process(self, samples):
        if self.how == "shape":
            return {"out": samples[:, :, :-1]}
        if self.how == "frames":
            return {"out": np.concatenate([samples, samples])}
        if self.how == "dtype":
            return {"out": samples.astype(np.float64)}
        if self.how == "missing":
            return {}
        return [samples]
'''


@pytest.mark.parametrize("how, message", [
    ("shape", r"returned 'out' of shape \((\d+), 2, 255\), declared \(\1, 2, 256\) \(T, 2, 256\)"),
    ("frames", r"returned 'out' of shape \((\d+), 2, 256\), declared \(\d+, 2, 256\)"),
    ("dtype", r"returned 'out' as float64, declared float32"),
    ("missing", r"did not return its output 'out'"),
    ("list", r"\.process returned list, expected a dict of its outputs \['out'\]"),
])
def test_a_block_returning_the_wrong_outputs_is_named(tmp_path, how, message):
    from flowears.scheduler import RunError

    (tmp_path / "my_blocks.py").write_text(BROKEN)
    sf.write(tmp_path / "in.wav", np.zeros((256 * 4, 2), np.float32), 16000, subtype="FLOAT")
    graph = _graph(tmp_path, "./my_blocks.py:Broken", f", how: {how}")
    with pytest.raises(RunError, match=r"block 'gate' \(\./my_blocks\.py:Broken\) ?" + message):
        flowears.run(graph, args={"input": str(tmp_path / "in.wav")}, output_dir=tmp_path, processes=1)
