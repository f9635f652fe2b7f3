"""Fuzzing the loader and checker, array files and audio headers: never a traceback, only clear errors."""

from __future__ import annotations

import io
import struct
import warnings

import numpy as np
import soundfile as sf
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from flowears import api
from flowears.arrays import MicArray
from flowears.block import BlockError, StreamMeta
from flowears.blocks.io import FileSource
from flowears.diagnostics import Diagnostic
from flowears.params import ParamError
from flowears.testing import run_block

WORDS = ["flowears", "blocks", "connect", "args", "ports", "seed", "doc", "type", "default", "src", "stft",
         "out", "io.FileSource", "dsp.Stft", "dsp.Istft", "io.WavSink", "dsp.Gain", "frame", "hop", "path",
         "db", "x.wav", "src -> stft", "stft -> out", "a.b -> c.d", "${input}", "input", "lib/x.yaml",
         "./x.py:Gate", "->", ".", "", "1"]

scalars = st.one_of(st.sampled_from(WORDS), st.integers(-5, 5000), st.floats(allow_nan=True), st.booleans(),
                    st.none(), st.text(max_size=12).filter(lambda s: s != "demo"))
values = st.recursive(scalars, lambda inner: st.one_of(
    st.lists(inner, max_size=4), st.dictionaries(st.sampled_from(WORDS), inner, max_size=4)), max_leaves=20)


def _check_text(tmp_path, text: str) -> None:
    path = tmp_path / "fuzz.yaml"
    path.write_text(text)
    found = api.check(path)
    assert all(isinstance(d, Diagnostic) and d.message for d in found)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.dictionaries(st.sampled_from(WORDS), values, max_size=6))
def test_random_graph_structures(tmp_path, data):
    _check_text(tmp_path, yaml.safe_dump(data))


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.lists(st.sampled_from(list("abc:{}[]-> \n\t'\"#&*!|>.,%@`$") + WORDS), max_size=40))
def test_random_text(tmp_path, pieces):
    _check_text(tmp_path, "".join(pieces))


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.dictionaries(st.sampled_from(["frame", "hop", "db", "window", "path", "channels", "bogus"]), scalars,
                       max_size=3))
def test_random_parameters_on_a_valid_skeleton(tmp_path, params):
    graph = {"flowears": 1, "blocks": {"src": {"type": "io.FileSource", "path": "nofile.wav"},
                                       "stft": {"type": "dsp.Stft", **params}, "istft": {"type": "dsp.Istft"}},
             "connect": ["src -> stft -> istft"]}
    _check_text(tmp_path, yaml.safe_dump(graph))


# ------------------------------------------------------------------------------------------- array files
numbers = st.one_of(st.integers(-10 ** 30, 10 ** 30), st.floats(allow_nan=True, allow_infinity=True),
                    st.sampled_from([0.0, 0.1, -0.05, 1e-4, 1e6, 1e308, -1e308, 10 ** 400]))
array_scalars = st.one_of(numbers, st.booleans(), st.none(), st.sampled_from(["1e6", "0.1m", "nan", "x", ""]))
positions = st.lists(st.one_of(st.lists(numbers, min_size=3, max_size=3), st.lists(array_scalars, max_size=4),
                               st.fixed_dictionaries({"position": st.lists(numbers, max_size=4)}), array_scalars),
                     max_size=6)
array_docs = st.one_of(st.fixed_dictionaries({"microphones": positions}, optional={"name": array_scalars}),
                       st.dictionaries(st.sampled_from(["microphones", "name", "doc", "position"]), values, max_size=3),
                       values)
YAML_12_NUMBERS = ["1e6", "1E-3", "-2e+1", ".5e1", "1.0e+6", ".nan", "-.inf", "1e999", "0x1F", "1_000", "9" * 40]


def _array_outcome(path) -> None:
    """Load an array file: a MicArray with finite, distinct positions, or a ParamError naming the file."""
    try:
        arr = MicArray.from_param(str(path))
    except ParamError as exc:
        assert path.name in str(exc), str(exc)
        return
    assert arr.count >= 2 and np.isfinite(arr.positions).all()
    assert np.isfinite(arr.aperture)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(array_docs)
def test_random_array_files(tmp_path, doc):
    path = tmp_path / "arr.yaml"
    path.write_text(yaml.safe_dump(doc, allow_unicode=True))
    _array_outcome(path)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.lists(st.one_of(st.sampled_from(["microphones:", "\n  - [", "]", ", ", "position: ", "{", "}", "\n", "-",
                                           "0", "0.1", "#", "'", ":"] + YAML_12_NUMBERS),
                          st.binary(min_size=1, max_size=2).map(lambda b: b.decode("latin-1"))), max_size=30),
       st.binary(max_size=3))
def test_random_array_text_and_bytes(tmp_path, pieces, tail):
    path = tmp_path / "arr.yaml"
    path.write_bytes("".join(pieces).encode("utf-8", "surrogatepass") + tail)
    _array_outcome(path)


# ------------------------------------------------------------------------------------------ audio headers
def _valid_wav(subtype: str, frames: int = 300, channels: int = 2) -> bytes:
    buf = io.BytesIO()
    x = np.random.default_rng(0).uniform(-0.5, 0.5, (frames, channels)).astype(np.float32)
    sf.write(buf, x, 16000, subtype=subtype, format="WAV")
    return buf.getvalue()


WAVS = {s: _valid_wav(s) for s in ("PCM_16", "FLOAT", "PCM_24")}
FIELDS = [4, 16, 22, 24, 28, 32, 34, 40]  # RIFF size, fmt size, channels, rate, bytes/s, align, bits, data size


def _audio_outcome(path) -> None:
    """Read an audio file to its end: clean, or a BlockError/ValueError naming the file; never anything else."""
    src = FileSource(path=str(path), hop=64)
    try:
        meta = src.derive(StreamMeta())
        run_block(src, meta=meta, batch=4)
    except (BlockError, ValueError) as exc:
        assert path.name in str(exc), str(exc)
        return
    assert src.samples_read >= 0


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.sampled_from(sorted(WAVS)), st.lists(st.tuples(st.integers(0, 120), st.integers(0, 255)), max_size=6),
       st.lists(st.tuples(st.sampled_from(FIELDS), st.sampled_from([0, 1, 2, 3, 44, 0x7FFFFFFF, 0xFFFFFFFF]),
                          st.sampled_from(["<I", "<H"])), max_size=3),
       st.one_of(st.none(), st.integers(0, 2000)), st.binary(max_size=40))
def test_random_audio_headers(tmp_path, subtype, pokes, fields, cut, tail):
    data = bytearray(WAVS[subtype])
    for at, value in pokes:          # random bytes in the header and the first samples
        data[at] = value
    for at, value, fmt in fields:    # wrong chunk sizes, channel counts, rates
        data[at:at + struct.calcsize(fmt)] = struct.pack(fmt, value & (0xFFFF if fmt == "<H" else 0xFFFFFFFF))
    if cut is not None:              # a truncated file
        del data[cut:]
    path = tmp_path / "in.wav"
    path.write_bytes(bytes(data) + tail)  # and bytes after the data chunk
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no numpy overflow or invalid-value warnings either
        _audio_outcome(path)
