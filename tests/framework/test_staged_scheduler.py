"""The staged scheduler (pipeline stages in forked processes): same results as one process, errors, limits."""

from __future__ import annotations

import json
import multiprocessing
import textwrap
from pathlib import Path

import numpy as np
import pytest
import soundfile as sf

import flowears
from flowears.scheduler import RunError

ROOT = Path(__file__).resolve().parents[2]

RECORDER = '''
import json, os, time
import numpy as np
from flowears import Block, In, Out, Param
from flowears.ports import Samples


class Recorder(Block):
    """Passes samples through, recording when and in which process each call ran."""

    samples = In(Samples("M", "H"))
    out = Out(Samples("M", "H"))
    fail_at = Param(int, default=-1, doc="raise at the call that gets this frame (-1: never)")
    work = Param(float, default=0.0, doc="seconds to hold each call, so that calls could overlap")

    def start(self, ctx):
        self._frame = 0
        self._calls = []  # (first sample value, process id, entered, left)

    def process(self, samples):
        entered = time.perf_counter()
        if self.fail_at >= 0 and self._frame <= self.fail_at < self._frame + samples.shape[0]:
            raise ValueError(f"asked to fail at frame {self.fail_at}")
        time.sleep(self.work)
        self._frame += samples.shape[0]
        first = float(samples[0, 0, 0]) if samples.shape[0] else None
        self._calls.append((first, os.getpid(), entered, time.perf_counter()))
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


def test_processes_give_bit_identical_outputs_on_the_manyears_graph(tmp_path):
    outputs = {}
    for processes in (1, 2, 3):
        out = tmp_path / f"p{processes}"
        result = flowears.run(ROOT / "graphs" / "manyears.yaml", output_dir=out, batch=16, max_frames=240,
                              processes=processes, taps=["loc.potentials", "track.tracks", "post.postfiltered"])
        assert len(result.stages) == processes and result.frames >= 240
        wavs = {p.relative_to(out).as_posix(): sf.read(p, dtype="float32")[0] for p in sorted(out.rglob("*.wav"))}
        assert wavs, "the graph wrote no WAV file"
        outputs[processes] = ((out / "tracks.jsonl").read_text(), (out / "potentials.jsonl").read_text(), wavs,
                            result.taps)
    base = outputs[1]
    for processes in (2, 3):
        got = outputs[processes]
        assert got[0] == base[0] and got[1] == base[1], f"JSONL differs with {processes} processes"
        assert got[2].keys() == base[2].keys()
        for name in base[2]:
            np.testing.assert_array_equal(got[2][name], base[2][name], err_msg=name)
        for tap in base[3]:
            np.testing.assert_array_equal(got[3][tap], base[3][tap], err_msg=tap)


def test_each_block_sees_its_batches_in_order_in_its_own_process(tmp_path):
    _ramp_wav(tmp_path / "in.wav", hops=96)
    graph = _chain_graph(tmp_path, extra_a=", work: 0.002", extra_b=", work: 0.002")
    result = flowears.run(graph, output_dir=tmp_path, batch=8, processes=3)
    assert len(result.stages) == 3
    pids = set()
    for block in ("a", "b", "c"):
        mine = [c for c in json.loads((tmp_path / f"calls_{block}.json").read_text()) if c[0] is not None]
        firsts = [c[0] for c in mine]
        assert len(firsts) == 12, f"{block} got {len(firsts)} batches of input, expected 96 / 8"
        assert firsts == sorted(firsts) and len(firsts) == len(set(firsts)), f"{block} got batches out of order"
        for earlier, later in zip(mine, mine[1:]):
            assert later[2] >= earlier[3], f"two calls of {block} overlapped"
        pids.update(c[1] for c in mine)
    assert len(pids) >= 2, "the blocks all ran in one process"
    y, _ = sf.read(tmp_path / "c.wav", dtype="float32")
    x, _ = sf.read(tmp_path / "in.wav", dtype="float32")
    np.testing.assert_array_equal(y, x * np.float32(0.25))


@pytest.mark.parametrize("failing", ["a", "b"])  # in the first stage (main process), in a later one
def test_a_failing_block_is_named_and_the_outputs_stay_valid(tmp_path, failing):
    _ramp_wav(tmp_path / "in.wav", hops=200)
    graph = _chain_graph(tmp_path, **{f"extra_{failing}": ", fail_at: 100"})
    message = rf"block '{failing}' \(\./recorder\.py:Recorder\) failed at frame 96: asked to fail"
    with pytest.raises(RunError, match=message):
        flowears.run(graph, output_dir=tmp_path, batch=16, processes=3)
    for sink in ("b.wav", "c.wav"):  # closed properly in whichever process wrote them: readable, whole batches
        y, rate = sf.read(tmp_path / sink, dtype="float32")
        assert rate == 16000 and y.shape[0] % 128 == 0 and y.shape[0] <= 96 * 128


def test_max_frames_taps_and_process_count_checks(tmp_path):
    x = _ramp_wav(tmp_path / "in.wav", hops=200)
    graph = _chain_graph(tmp_path)
    result = flowears.run(graph, output_dir=tmp_path, batch=16, processes=2, max_frames=50,
                          taps=["a.out", "c.out"])
    assert result.frames == 50
    assert sf.read(tmp_path / "c.wav")[0].shape[0] == 50 * 128
    assert "2 processes, pipelined over batches" in result.profile_table()
    expected = x[:50 * 128].reshape(50, 128, 2).transpose(0, 2, 1) * np.float32(0.5)
    np.testing.assert_array_equal(result.taps["a.out"], expected)
    np.testing.assert_array_equal(result.taps["c.out"], expected * np.float32(0.5))
    with pytest.raises(RunError, match="processes must be at least 1"):
        flowears.run(graph, output_dir=tmp_path, processes=0)


def test_no_stage_process_outlives_the_run(tmp_path):
    _ramp_wav(tmp_path / "in.wav", hops=64)
    for extra in ("", ", fail_at: 30"):
        graph = _chain_graph(tmp_path, extra_b=extra)
        try:
            flowears.run(graph, output_dir=tmp_path, batch=4, processes=4)
        except RunError:
            assert extra
        assert not multiprocessing.active_children()


def test_partition_balances_the_largest_stage():
    from flowears.stages import partition

    assert partition([1, 1, 1, 1], 2) == [0, 2]
    assert partition([6, 1, 1, 1, 1, 1, 1], 2) == [0, 1]
    assert partition([1, 1, 8, 1, 1], 3) in ([0, 2, 3], [0, 1, 3], [0, 2, 4])
    assert partition([3.0], 4) == [0]
    costs = [0.5, 0.5, 0.5, 6.3, 0.5, 5.0, 3.3, 2.5, 0.3, 0.4, 0.3, 0.4, 0.2]
    starts = partition(costs, 2)
    worst = max(sum(costs[:starts[1]]), sum(costs[starts[1]:]))
    assert worst == min(max(sum(costs[:c]), sum(costs[c:])) for c in range(1, len(costs)))


def test_a_program_with_other_threads_runs_in_one_process(tmp_path):
    import threading

    _ramp_wav(tmp_path / "in.wav", hops=32)
    graph = _chain_graph(tmp_path)
    release = threading.Event()
    other = threading.Thread(target=release.wait, daemon=True)
    other.start()
    try:
        result = flowears.run(graph, output_dir=tmp_path, batch=8, processes=2)
    finally:
        release.set()
        other.join()
    assert len(result.stages) == 1
    assert len(flowears.run(graph, output_dir=tmp_path, batch=8, processes=2).stages) == 2


def test_messages_between_stages_keep_their_arrays():
    """send/receive: arrays out of band, as C-order writable copies with the same values, dtypes and shapes."""
    from flowears.stages import BatchHeader, receive, send

    rng = np.random.default_rng(0)
    spectra = (rng.standard_normal((8, 3, 5)) + 1j * rng.standard_normal((8, 3, 5))).astype(np.complex64)
    arrays = {("stft", "spectra"): spectra.transpose(1, 0, 2),       # a view, not C order
              ("noise", "noise"): rng.random((3, 8, 5)).astype(np.float32),
              ("loc", "potentials"): np.zeros((0, 4, 5), np.float32),
              ("x", "int"): np.arange(6, dtype=np.int64).reshape(2, 3)}
    recv, snd = multiprocessing.Pipe(duplex=False)
    header = BatchHeader(7, 3, 1536, False)
    send(snd, ("batch", header, arrays))
    send(snd, ("end",))
    kind, got_header, got = receive(recv)
    assert (kind, got_header) == ("batch", header)
    assert got.keys() == arrays.keys()
    for key, want in arrays.items():
        assert got[key].dtype == want.dtype and got[key].shape == want.shape
        np.testing.assert_array_equal(got[key], want)
        assert got[key].flags.c_contiguous and got[key].flags.writeable
    assert receive(recv) == ("end",)
