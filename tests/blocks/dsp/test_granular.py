"""dsp.Window, dsp.Fft, dsp.Ifft, dsp.OverlapAdd alone: shapes, metadata, known inputs, batch invariance."""

from __future__ import annotations

import numpy as np
import pytest

from flowears.block import Clock, RunContext, StreamMeta
from flowears.blocks.dsp import Fft, Ifft, Istft, OverlapAdd, Stft, Window
from flowears.blocks.dsp.windows import WINDOWS, analysis_window
from flowears.testing import run_block

RATE = 16000.0


def hops(x: np.ndarray, h: int) -> np.ndarray:
    """``(M, L h)`` samples as ``(L, M, h)`` frames of a sample stream."""
    m, total = x.shape
    return np.ascontiguousarray(x.reshape(m, total // h, h).transpose(1, 0, 2))


def unhop(y: np.ndarray) -> np.ndarray:
    """``(L, M, h)`` frames back to ``(M, L h)`` samples."""
    t, m, h = y.shape
    return y.transpose(1, 0, 2).reshape(m, t * h)


def noise(shape: tuple[int, ...], seed: int = 0) -> np.ndarray:
    return (np.random.default_rng(seed).standard_normal(shape) * 0.3).astype(np.float32)


def windowed(x: np.ndarray, n: int, h: int, window: str = "power_complementary", batch: int | None = None):
    meta = StreamMeta(sample_rate=RATE, hop=h)
    block = Window(frame=n, window=window)
    return run_block(block, {"samples": hops(x, h)}, meta, batch=batch)["frames"], block.derive(meta)


def spectra_of(x: np.ndarray, n: int, h: int, window: str = "power_complementary"):
    frames, meta = windowed(x, n, h, window)
    return run_block(Fft(), {"frames": frames}, meta)["spectra"], meta


# ------------------------------------------------------------------ dsp.Window
@pytest.mark.parametrize("window", WINDOWS)
def test_window_of_ones_is_the_window(window):
    n, h = 256, 64
    frames, meta = windowed(np.ones((2, 10 * h), np.float32), n, h, window)
    assert frames.shape == (10, 2, n) and frames.dtype == np.float32
    w = analysis_window(window, n, h).astype(np.float32)
    for l in range(n // h - 1, 10):                   # frames that lie wholly inside the input
        assert frames[l].tobytes() == np.stack([w, w]).tobytes()
    # the first frame has N - H zeros of history before its hop
    assert not frames[0, :, : n - h].any()
    np.testing.assert_array_equal(frames[0, :, n - h:], np.broadcast_to(w[n - h:], (2, h)))
    assert (meta.frame_length, meta.window, meta.hop, meta.delay) == (n, window, h, 0)


def test_window_frames_follow_the_stft_convention():
    n, h = 128, 32
    x = noise((3, 12 * h))
    frames, _ = windowed(x, n, h)
    w = analysis_window("power_complementary", n, h).astype(np.float32)
    padded = np.concatenate([np.zeros((3, n - h), np.float32), x], axis=1)
    for l in range(12):                                # frame l covers [(l+1)H - N, (l+1)H)
        assert frames[l].tobytes() == (padded[:, l * h:l * h + n] * w).tobytes()


def test_window_rejects_a_frame_that_is_not_a_multiple_of_the_hop():
    with pytest.raises(Exception, match="frame 300 is not a multiple of the source's hop 128"):
        Window(frame=300).derive(StreamMeta(sample_rate=RATE, hop=128))


# --------------------------------------------------------------------- dsp.Fft
def test_fft_of_a_cosine_peaks_at_its_bin():
    n, h, b = 512, 256, 37
    x = np.cos(2 * np.pi * b * np.arange(20 * h) / n).astype(np.float32)[None].repeat(2, axis=0)
    spectra, _ = spectra_of(x, n, h, window="hann")
    assert spectra.shape == (20, 2, n // 2 + 1) and spectra.dtype == np.complex64
    mag = np.abs(spectra[n // h:])                     # frames wholly inside the signal
    assert (mag.argmax(axis=-1) == b).all()
    # a hann-windowed cosine on a bin: N/4 at its bin, N/8 at each neighbour, nothing elsewhere
    np.testing.assert_allclose(mag[..., b], n / 4, rtol=1e-4)
    np.testing.assert_allclose(mag[..., [b - 1, b + 1]], n / 8, rtol=1e-4)
    far = np.delete(mag, [b - 1, b, b + 1], axis=-1)
    assert far.max() < 1e-3 * n


def test_fft_is_the_double_precision_rfft_rounded_to_complex64():
    frames = noise((9, 3, 64))
    meta = StreamMeta(sample_rate=RATE, hop=32, frame_length=64, window="rect")
    got = run_block(Fft(), {"frames": frames}, meta)["spectra"]
    want = np.fft.rfft(frames.astype(np.float64), axis=-1).astype(np.complex64)
    assert got.tobytes() == np.ascontiguousarray(want).tobytes()


def test_fft_sizes_come_from_the_frame_length():
    meta = StreamMeta(sample_rate=RATE, hop=256, frame_length=1024)
    assert Fft().sizes(meta) == {"K": 513}
    assert Fft().sizes(StreamMeta(sample_rate=RATE, hop=256)) == {}      # the check reports K unknown


# ------------------------------------------------------------------- dsp.Ifft
def test_ifft_of_fft_is_the_frames_to_float32_precision():
    n, h = 256, 128
    frames = noise((11, 4, n), seed=3)
    meta = StreamMeta(sample_rate=RATE, hop=h, frame_length=n, window="rect")
    spectra = run_block(Fft(), {"frames": frames}, meta)["spectra"]
    back = run_block(Ifft(), {"spectra": spectra}, meta)["frames"]
    assert back.shape == frames.shape and back.dtype == np.float32
    np.testing.assert_allclose(back, frames, rtol=0, atol=4 * np.finfo(np.float32).eps * np.abs(frames).max())


def test_ifft_skips_empty_rows_without_changing_a_bit():
    n, k = 128, 65
    rng = np.random.default_rng(4)
    spectra = (rng.standard_normal((30, 5, k)) + 1j * rng.standard_normal((30, 5, k))).astype(np.complex64)
    spectra[rng.random((30, 5)) > 0.2] = 0             # mostly empty rows: the skipping path
    spectra[2, 1] = -0.0                               # -0 is a real spectrum (its bits differ)
    meta = StreamMeta(sample_rate=RATE, hop=64, frame_length=n, window="power_complementary")
    got = run_block(Ifft(), {"spectra": spectra}, meta)["frames"]
    want = np.fft.irfft(spectra, n=n, axis=-1).astype(np.float32)
    assert got.tobytes() == want.tobytes()


def test_ifft_needs_a_frame_length():
    with pytest.raises(Exception, match="the input has no frame length: connect spectra that come from a dsp.Fft"):
        Ifft().derive(StreamMeta(sample_rate=RATE, hop=128))


# -------------------------------------------------------------- dsp.OverlapAdd
@pytest.mark.parametrize("window,n,h", [("power_complementary", 256, 128), ("power_complementary", 256, 64),
                                        ("hann", 256, 64), ("rect", 128, 64)])
def test_window_then_overlap_add_reconstructs_the_input_late_by_n_minus_h(window, n, h):
    x = noise((2, 40 * h), seed=5)
    frames, meta = windowed(x, n, h, window)
    ola = OverlapAdd()
    out_meta = ola.derive(meta)
    y = unhop(run_block(ola, {"frames": frames}, meta)["samples"])
    assert y.shape == x.shape and y.dtype == np.float32
    assert out_meta.delay == n - h and out_meta.frame_length == n and out_meta.window == window
    np.testing.assert_allclose(y[:, n - h:], x[:, : x.shape[1] - (n - h)], atol=2e-6)


def test_overlap_add_window_parameter_overrides_the_streams():
    n, h = 256, 64
    x = noise((1, 30 * h), seed=6)
    frames, meta = windowed(x, n, h, "hann")
    y = unhop(run_block(OverlapAdd(window="hann"), {"frames": frames}, meta.with_("test", window=None))["samples"])
    np.testing.assert_allclose(y[:, n - h:], x[:, : x.shape[1] - (n - h)], atol=2e-6)
    wrong = unhop(run_block(OverlapAdd(window="rect"), {"frames": frames}, meta)["samples"])
    assert np.abs(wrong[:, n - h:] - x[:, : x.shape[1] - (n - h)]).max() > 0.01   # not the dual: not x


def test_overlap_add_refuses_a_window_it_cannot_invert():
    meta = StreamMeta(sample_rate=RATE, hop=256, frame_length=256, window="hann")
    with pytest.raises(ValueError, match="cannot be inverted at hop 256"):
        OverlapAdd().derive(meta)


# --------------------------------------------------------- batch invariance
def _stream(n: int, h: int):
    x = noise((3, 64 * h), seed=7)
    meta = StreamMeta(sample_rate=RATE, hop=h)
    wmeta = Window(frame=n).derive(meta)
    frames = run_block(Window(frame=n), {"samples": hops(x, h)}, meta)["frames"]
    spectra = run_block(Fft(), {"frames": frames}, wmeta)["spectra"]
    ifr = run_block(Ifft(), {"spectra": spectra}, wmeta)["frames"]
    return {"window": (lambda: Window(frame=n), {"samples": hops(x, h)}, meta),
            "fft": (Fft, {"frames": frames}, wmeta),
            "ifft": (Ifft, {"spectra": spectra}, wmeta),
            "ola": (OverlapAdd, {"frames": ifr}, wmeta)}


@pytest.mark.parametrize("name", ["window", "fft", "ifft", "ola"])
def test_t1_and_t64_give_the_same_bits(name):
    make, inputs, meta = _stream(256, 64)[name]
    one = run_block(make(), inputs, meta, batch=1)
    many = run_block(make(), inputs, meta, batch=64)
    odd = run_block(make(), inputs, meta, batch=5)
    for port in one:
        assert one[port].tobytes() == np.ascontiguousarray(many[port]).tobytes(), port
        assert one[port].tobytes() == np.ascontiguousarray(odd[port]).tobytes(), port


@pytest.mark.parametrize("name", ["window", "fft", "ifft", "ola"])
def test_zero_frame_batches_and_reset(name):
    make, inputs, meta = _stream(128, 64)[name]
    block = make()
    out_meta = block.derive(meta)
    sizes = {"M": 3, "C": 3, "H": 64, "N": 128, "K": 65}
    ctx = RunContext(name, {k: meta for k in inputs}, {k: out_meta for k in block.outputs}, sizes, 0, ".", Clock())
    block.ctx = ctx
    block.start(ctx)
    empty = block.process(**{k: v[:0] for k, v in inputs.items()})
    (port,) = block.outputs
    assert empty[port].shape[0] == 0 and empty[port].shape[1:] == {
        "window": (3, 128), "fft": (3, 65), "ifft": (3, 128), "ola": (3, 64)}[name]
    first = block.process(**inputs)[port].copy()
    block.reset()
    assert block.process(**inputs)[port].tobytes() == first.tobytes()


# ------------------------------------------------------------ the compositions
@pytest.mark.parametrize("window", WINDOWS)
@pytest.mark.parametrize("n,h", [(1024, 512), (256, 64)])
def test_window_fft_is_stft_and_ifft_overlap_add_is_istft(window, n, h):
    x = noise((4, 30 * h), seed=8)
    meta = StreamMeta(sample_rate=RATE, hop=h)
    spectra, smeta = spectra_of(x, n, h, window)
    stft = Stft(frame=n, window=window)
    want = run_block(stft, {"samples": hops(x, h)}, meta, batch=7)["spectra"]
    assert spectra.tobytes() == np.ascontiguousarray(want).tobytes()
    assert smeta == stft.derive(meta)                  # frame length, window, hop, rate, delay
    frames = run_block(Ifft(), {"spectra": spectra}, smeta)["frames"]
    y = run_block(OverlapAdd(), {"frames": frames}, smeta)["samples"]
    istft = Istft()
    want_y = run_block(istft, {"spectra": want}, smeta, batch=3)["samples"]
    assert y.tobytes() == np.ascontiguousarray(want_y).tobytes()
    assert OverlapAdd().derive(smeta) == istft.derive(smeta)
    assert Ifft().sizes(smeta) == {"N": n} and Fft().sizes(smeta) == Stft(frame=n).sizes(meta)
