"""The pipelined scheduler (blocks on worker threads): same results as one thread, order, errors, limits."""

from __future__ import annotations

import json
import textwrap
import threading
from pathlib import Path

import numpy as np
import pytest
import soundfile as sf

import flowears
from flowears.scheduler import RunError

ROOT = Path(__file__).resolve().parents[2]

RECORDER = '''
import json, threading, time
import numpy as np
from flowears import Block, In, Out, Param
from flowears.ports import Samples


class Recorder(Block):
    """Passes samples through, recording when and on which thread each call ran."""

    samples = In(Samples("M", "H"))
    out = Out(Samples("M", "H"))
    fail_at = Param(int, default=-1, doc="raise at the call that gets this frame (-1: never)")
    work = Param(float, default=0.0, doc="seconds to hold each call, so that calls could overlap")

    def start(self, ctx):
        self._frame = 0
        self._calls = []  # (first sample value, thread name, entered, left)

    def process(self, samples):
        entered = time.perf_counter()
        if self.fail_at >= 0 and self._frame <= self.fail_at < self._frame + samples.shape[0]:
            raise ValueError(f"asked to fail at frame {self.fail_at}")
        time.sleep(self.work)
        self._frame += samples.shape[0]
        first = float(samples[0, 0, 0]) if samples.shape[0] else None
        self._calls.append((first, threading.current_thread().name, entered, time.perf_counter()))
        return {"out": samples * np.float32(0.5)}

    def stop(self):
        self.ctx.output_path(f"calls_{self.ctx.block_id}.json").write_text(json.dumps(self._calls))
'''


def _ramp_wav(path: Path, hops: int, hop: int = 128) -> np.ndarray:
    # Each hop's samples hold the hop's index, so a block can tell which frames it was given.
    x = np.repeat(np.arange(hops, dtype=np.float32), hop)[:, None].repeat(2, axis=1) / hops
    sf.write(path, x, 16000, subtype="FLOAT")
    return x


def _chain_graph(tmp_path: Path, extra_a: str = "", extra_b: str = "") -> Path:
    (tmp_path / "recorder.py").write_text(RECORDER)
    g = tmp_path / "chain.yaml"
    g.write_text(textwrap.dedent(f"""\
        flowears: 1
        blocks:
          src: {{type: io.FileSource, path: in.wav, hop: 128}}
          a:   {{type: ./recorder.py:Recorder{extra_a}}}
          b:   {{type: ./recorder.py:Recorder{extra_b}}}
          c:   {{type: ./recorder.py:Recorder}}
          out_b: {{type: io.WavSink, path: b.wav}}
          out_c: {{type: io.WavSink, path: c.wav}}
        connect:
          - src -> a -> b -> out_b
          - a -> c -> out_c
        """))
    return g


def test_threads_give_bit_identical_outputs_on_the_manyears_graph(tmp_path):
    outputs = {}
    for threads in (1, 2, 3):
        out = tmp_path / f"t{threads}"
        result = flowears.run(ROOT / "graphs" / "manyears.yaml", output_dir=out, batch=16, max_frames=240,
                              threads=threads, taps=["loc.potentials", "track.tracks", "post.postfiltered"])
        assert result.threads == threads and result.frames >= 240
        wavs = {p.relative_to(out).as_posix(): sf.read(p, dtype="float32")[0] for p in sorted(out.rglob("*.wav"))}
        assert wavs, "the graph wrote no WAV file"
        outputs[threads] = ((out / "tracks.jsonl").read_text(), (out / "potentials.jsonl").read_text(), wavs,
                            result.taps)
    base = outputs[1]
    for threads in (2, 3):
        got = outputs[threads]
        assert got[0] == base[0] and got[1] == base[1], f"JSONL differs with {threads} threads"
        assert got[2].keys() == base[2].keys()
        for name in base[2]:
            np.testing.assert_array_equal(got[2][name], base[2][name], err_msg=name)
        for tap in base[3]:
            np.testing.assert_array_equal(got[3][tap], base[3][tap], err_msg=tap)


def test_each_block_sees_its_batches_in_order_one_call_at_a_time(tmp_path):
    _ramp_wav(tmp_path / "in.wav", hops=96)
    graph = _chain_graph(tmp_path, extra_a=", work: 0.002", extra_b=", work: 0.002")
    flowears.run(graph, output_dir=tmp_path, batch=8, threads=3)
    names = set()
    for block in ("a", "b", "c"):
        mine = [c for c in json.loads((tmp_path / f"calls_{block}.json").read_text()) if c[0] is not None]
        firsts = [c[0] for c in mine]
        assert len(firsts) == 12, f"{block} got {len(firsts)} batches of input, expected 96 / 8"
        assert firsts == sorted(firsts) and len(firsts) == len(set(firsts)), f"{block} got batches out of order"
        for earlier, later in zip(mine, mine[1:]):
            assert later[2] >= earlier[3], f"two calls of {block} overlapped"
        names.update(c[1] for c in mine)
    assert len(names) >= 2, "the blocks all ran on one thread"
    y, _ = sf.read(tmp_path / "c.wav", dtype="float32")
    x, _ = sf.read(tmp_path / "in.wav", dtype="float32")
    np.testing.assert_array_equal(y, x * np.float32(0.25))


def test_a_failing_block_is_named_and_the_outputs_stay_valid(tmp_path):
    _ramp_wav(tmp_path / "in.wav", hops=200)
    graph = _chain_graph(tmp_path, extra_b=", fail_at: 100")
    with pytest.raises(RunError, match=r"block 'b' \(\./recorder\.py:Recorder\) failed at frame 96: asked to fail"):
        flowears.run(graph, output_dir=tmp_path, batch=16, threads=2)
    y, rate = sf.read(tmp_path / "b.wav", dtype="float32")  # closed properly: readable, whole batches
    assert rate == 16000 and y.shape[0] % 128 == 0 and y.shape[0] <= 96 * 128


def test_max_frames_and_thread_count_checks(tmp_path):
    _ramp_wav(tmp_path / "in.wav", hops=200)
    graph = _chain_graph(tmp_path)
    result = flowears.run(graph, output_dir=tmp_path, batch=16, threads=2, max_frames=50)
    assert result.frames == 50
    assert sf.read(tmp_path / "c.wav")[0].shape[0] == 50 * 128
    assert "blocks ran on 2 threads" in result.profile_table()
    with pytest.raises(RunError, match="threads must be at least 1"):
        flowears.run(graph, output_dir=tmp_path, threads=0)


def test_no_worker_thread_outlives_the_run(tmp_path):
    _ramp_wav(tmp_path / "in.wav", hops=64)
    graph = _chain_graph(tmp_path, extra_a=", fail_at: 30")
    with pytest.raises(RunError):
        flowears.run(graph, output_dir=tmp_path, batch=4, threads=4)
    assert not [t for t in threading.enumerate() if t.name.startswith("flowears-worker")]
