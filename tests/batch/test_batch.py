"""flowears batch on a real Dask LocalCluster of 2 worker processes: sweeps, a bad file, a killed worker,
resume after Ctrl-C, scores equal to flowears eval, each run folder what flowears run writes."""

from __future__ import annotations

import csv
import json
import logging
import os
import shlex
import signal
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import soundfile as sf

from flowears.batch.inputs import InputError, collect_inputs, read_suite_index
from flowears.batch.plan import SweepError, grid, parse_sweep
from flowears.cli import main
from tests.conftest import slow_block_source, write_noise

ROOT = Path(__file__).resolve().parents[2]
PASSTHROUGH = ROOT / "graphs" / "passthrough.yaml"
ENV = {**os.environ, "PYTHONUNBUFFERED": "1"}

SLOW_GRAPH = """\
flowears: 1
args:
  input: {default: none.wav}
blocks:
  src:  {type: io.FileSource, path: "${input}", hop: 128}
  slow: {type: ./slow.py:Slow}
  wav:  {type: io.WavSink, path: out.wav}
connect:
  - src -> slow -> wav
"""

@pytest.fixture(scope="module")
def cluster():
    """A LocalCluster of 2 single-thread worker processes, shared by the tests that pass --scheduler."""
    import dask
    from distributed import Client, LocalCluster

    with dask.config.set({"distributed.scheduler.allowed-failures": 2}):
        c = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                         silence_logs=logging.ERROR)
    client = Client(c)
    yield c, client
    client.close()
    c.close()


def _rows(out: Path) -> list[dict[str, str]]:
    with (out / "results.csv").open(newline="") as f:
        return list(csv.DictReader(f))


def _slow_inputs(tmp_path: Path, n: int, seconds: float, per_frame: float) -> list[str]:
    (tmp_path / "slow.py").write_text(slow_block_source(per_frame))
    (tmp_path / "slow.yaml").write_text(SLOW_GRAPH)
    names = []
    for i in range(n):
        write_noise(tmp_path / f"in{i}.wav", seconds, channels=1, rate=16000, seed=i)
        names.append(str(tmp_path / f"in{i}.wav"))
    return names


def test_sweep_and_a_bad_file_each_run_folder_what_flowears_run_writes(tmp_path, cluster, capsys):
    _, client = cluster
    for i in range(2):
        write_noise(tmp_path / f"rec{i}.wav", 1.0, channels=2, rate=16000, seed=i)
    (tmp_path / "bad.wav").write_bytes(b"RIFF\x10\x00\x00\x00WAVEjunk")
    out = tmp_path / "out"
    rc = main(["batch", str(PASSTHROUGH), str(tmp_path / "rec0.wav"), str(tmp_path / "rec1.wav"),
               str(tmp_path / "bad.wav"), "--sweep", "frame=512,1024", "-o", str(out), "-q",
               "--scheduler", client.scheduler.address])
    assert rc == 1  # a run failed; the batch went on
    rows = _rows(out)
    assert [(r["run"], r["frame"], r["status"]) for r in rows] == [
        ("rec0--frame=512", "512", "complete"), ("rec0--frame=1024", "1024", "complete"),
        ("rec1--frame=512", "512", "complete"), ("rec1--frame=1024", "1024", "complete"),
        ("bad--frame=512", "512", "failed"), ("bad--frame=1024", "1024", "failed")]
    for r in rows[4:]:
        assert "bad.wav: cannot read as audio" in r["error"], r["error"]
    for r in rows[:4]:
        assert r["error"] == "" and float(r["wall_s"]) > 0 and float(r["cpu_s"]) > 0
        assert r["worker"].startswith("tcp://") and r["seeds"] == "graph=0" and float(r["audio_s"]) == 1.0
        run = json.loads((Path(r["run_dir"]) / "run.json").read_text())
        assert run["status"] == "complete" and run["args"]["frame"] == r["frame"] and run["frame_length"] == int(
            r["frame"])
    # the row's command line redoes the run: the same files, the same audio
    first = rows[1]
    redo = tmp_path / "redo"
    words = shlex.split(first["command"])
    words[words.index("-o") + 1] = str(redo)
    assert main(words[1:]) == 0
    ran = Path(first["run_dir"])
    assert sorted(p.name for p in ran.iterdir()) == sorted(p.name for p in redo.iterdir()) == [
        "passthrough.wav", "run.json"]
    a, _ = sf.read(ran / "passthrough.wav")
    b, _ = sf.read(redo / "passthrough.wav")
    assert np.array_equal(a, b)
    ja, jb = (json.loads((d / "run.json").read_text()) for d in (ran, redo))
    assert {k: ja[k] for k in ("graph", "args", "sets", "status")} == {k: jb[k] for k in ("graph", "args", "sets",
                                                                                       "status")}
    summary = (out / "summary.md").read_text()
    assert "## frame=512" in summary and "## frame=1024" in summary and "2 of 3 runs complete." in summary
    assert "bad--frame=512" in summary and (out / "metrics.png").stat().st_size > 1000
    batch = json.loads((out / "batch.json").read_text())
    assert batch["status"] == "complete" and batch["sweep"] == {"frame": [512, 1024]}
    assert batch["runs"]["rec0--frame=512"]["seeds"] == {"graph": 0}


def test_smoke_suite_scene_scored_as_flowears_eval_scores_it(tmp_path, cluster):
    _, client = cluster
    # the first scene of the smoke split, from its index, through graphs/manyears.yaml: the heaviest run here
    assert main(["simulate", "--suite", "smoke", "--count", "1", "-o", str(tmp_path / "smoke"), "-q"]) == 0
    index = tmp_path / "smoke" / "suite.json"
    entry = json.loads(index.read_text())["scenes"][0]
    scene = tmp_path / "smoke" / entry["folder"]
    out = tmp_path / "out"
    rc = main(["batch", str(ROOT / "graphs" / "manyears.yaml"), str(index), "-a", "hop=256", "-a", "frame=512",
               "-a", "f_high=8000", "-o", str(out), "-q", "--scheduler", client.scheduler.address])
    assert rc == 0
    (row,) = _rows(out)
    run_dir = Path(row["run_dir"])
    run = json.loads((run_dir / "run.json").read_text())
    assert run["args"]["array"].endswith(f"{entry['array']}.yaml")  # the scene's array, not the graph's cube
    assert row["seeds"] == f"graph=0 scene={entry['seed']}" and row["status"] == "complete"
    assert row["labels"] == " ".join(entry["classes"])
    assert main(["eval", str(run_dir), "--truth", str(scene / "truth.json"), "--json", str(tmp_path / "e.json"),
                 "-q"]) == 0
    summary = json.loads((tmp_path / "e.json").read_text())["summary"]
    assert summary["detection_rate"] > 0 and summary["sdri_reverb_db"] is not None
    for key, value in summary.items():
        cell = row[key]
        if value is None:  # JSON null: not measured, or infinite (a latency never reached)
            assert cell in ("", "inf", "-inf"), (key, cell)
        else:
            assert float(cell) == value, (key, cell, value)
    assert "flowears eval" in row["command"] and "-a array=" in row["command"]


def test_a_worker_killed_mid_batch_has_its_run_redone_elsewhere(tmp_path, cluster):
    _, client = cluster
    client.wait_for_workers(2, timeout=60)
    inputs = _slow_inputs(tmp_path, 3, 2.0, 0.01)  # 2.5 s per run
    out = tmp_path / "out"
    codes = []
    batch = threading.Thread(target=lambda: codes.append(main(
        ["batch", str(tmp_path / "slow.yaml"), *inputs, "-o", str(out), "-q",
         "--scheduler", client.scheduler.address])))
    batch.start()
    victim = None
    deadline = time.time() + 60
    while victim is None and time.time() < deadline:
        for folder in (out / "runs").glob("*") if (out / "runs").is_dir() else []:
            try:
                running = json.loads((folder / "run.json").read_text())["status"] == "running"
            except (OSError, ValueError, KeyError):
                continue
            owner = [w for w, keys in client.processing().items() if any(f"-{folder.name}-" in k for k in keys)]
            if running and owner:
                victim = (folder.name, owner[0])
                break
        time.sleep(0.05)
    assert victim, "no run started"
    name, address = victim
    pid = client.run(os.getpid, workers=[address])[address]
    os.kill(pid, signal.SIGKILL)
    batch.join(timeout=120)
    assert codes == [0]
    rows = {r["run"]: r for r in _rows(out)}
    assert [r["status"] for r in rows.values()] == ["complete"] * 3
    assert rows[name]["worker"] != address  # the killed worker's run ran again, on another worker
    data, _ = sf.read(Path(rows[name]["run_dir"]) / "out.wav")
    assert data.shape[0] == 2 * 16000


def test_resume_after_ctrl_c_does_only_what_is_missing(tmp_path, cluster):
    _, client = cluster
    inputs = _slow_inputs(tmp_path, 4, 2.0, 0.005)  # 1.25 s per run
    out = tmp_path / "out"
    command = ["batch", str(tmp_path / "slow.yaml"), *inputs, "-o", str(out), "--workers", "2", "-q"]
    proc = subprocess.Popen([sys.executable, "-m", "flowears.cli", *command], cwd=tmp_path, env=ENV,
                            stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 90
    while time.time() < deadline and not (out / "results.csv").is_file():
        time.sleep(0.1)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    first = {r["run"]: r for r in _rows(out)}
    done = {n: r for n, r in first.items() if r["status"] == "complete"}
    assert 1 <= len(done) < 4, first
    assert json.loads((out / "batch.json").read_text())["status"] == "interrupted"
    stamps = {n: (Path(r["run_dir"]) / "run.json").stat().st_mtime_ns for n, r in done.items()}
    # the same command (here on the shared cluster) keeps the complete runs and does the others
    assert main([*command[:-3], "-q", "--scheduler", client.scheduler.address]) == 0
    again = {r["run"]: r for r in _rows(out)}
    assert [r["status"] for r in again.values()] == ["complete"] * 4 and len(again) == 4
    for n, r in done.items():
        assert again[n] == r  # the row of the first invocation, untouched
        assert (Path(r["run_dir"]) / "run.json").stat().st_mtime_ns == stamps[n]
    for n in set(again) - set(done):
        assert again[n]["worker"].startswith("tcp://") and json.loads(
            (Path(again[n]["run_dir"]) / "run.json").read_text())["status"] == "complete"


def test_a_batch_folder_is_never_mixed(tmp_path, capsys):
    write_noise(tmp_path / "a.wav", 0.2, channels=1, rate=16000)
    (tmp_path / "notabatch").mkdir()
    (tmp_path / "notabatch" / "notes.txt").write_text("mine")
    assert main(["batch", str(PASSTHROUGH), str(tmp_path / "a.wav"), "-o", str(tmp_path / "notabatch")]) == 2
    assert "holds no flowears batch" in capsys.readouterr().err
    assert main(["batch", str(PASSTHROUGH), str(tmp_path / "missing.wav"), "-o", str(tmp_path / "o")]) == 2
    assert "missing.wav: no such file or folder" in capsys.readouterr().err
    assert main(["batch", str(PASSTHROUGH), str(tmp_path / "a.wav"), "--sweep", "frame=512", "-a", "frame=256",
                 "-o", str(tmp_path / "o")]) == 2
    assert "--sweep frame: also set by -a/--set" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_sweep_grid_and_suite_index_formats(tmp_path):
    assert parse_sweep(["loc.count=2,4", "e_t=1e-3,0.002"]) == {"loc.count": [2, 4], "e_t": [0.001, 0.002]}
    assert len(grid(parse_sweep(["a.b=1,2,3", "c=x,y"]))) == 6 and grid({}) == [{}]
    for bad in (["loc.count"], ["loc.count=2,"], ["a=1", "a=2"]):
        with pytest.raises(SweepError):
            parse_sweep(bad)
    for i in range(2):
        (tmp_path / f"s{i}").mkdir()
        (tmp_path / f"s{i}" / "truth.json").write_text(json.dumps({"seed": i, "mixture": "mix.wav"}))
    (tmp_path / "index.yaml").write_text("- s0\n- {path: s1}\n")
    assert read_suite_index(tmp_path / "index.yaml") == [(tmp_path / "s0", ()), (tmp_path / "s1", ())]
    found = collect_inputs([str(tmp_path / "index.yaml"), str(tmp_path / "s0" / "truth.json")])
    assert [(i.name, i.audio.name, i.scene_seed) for i in found] == [("s0", "mix.wav", 0), ("s1", "mix.wav", 1),
                                                                     ("s0-2", "mix.wav", 0)]
    (tmp_path / "broken.json").write_text(json.dumps({"scenes": [{"split": "dev"}]}))
    with pytest.raises(InputError, match="scene 1 names no folder"):
        collect_inputs([str(tmp_path / "broken.json")])
    with pytest.raises(InputError, match="holds no truth.json"):
        collect_inputs([str(tmp_path)])
    # the index `flowears simulate --suite` writes: folders, labels in truth.json, a scene that failed
    (tmp_path / "s1" / "truth.json").write_text(json.dumps({"seed": 7, "labels": ["moving", "uma8"]}))
    suite = {"suite": 1, "name": "smoke", "seed": 7, "scenes": [
        {"id": "smoke-000", "folder": "s0", "status": "ok", "classes": ["static", "cube8"]},
        {"id": "smoke-001", "folder": "s1", "status": "ok", "truth": "s1/truth.json"}]}
    (tmp_path / "suite.json").write_text(json.dumps(suite))
    assert [(i.name, i.audio.name, i.labels, i.scene_seed) for i in collect_inputs([str(tmp_path / "suite.json")])] == [
        ("s0", "mix.wav", ("static", "cube8"), 0), ("s1", "mixture.wav", ("moving", "uma8"), 7)]
    suite["scenes"].append({"id": "smoke-002", "folder": "s2", "status": "error", "error": "espeak-ng failed"})
    (tmp_path / "suite.json").write_text(json.dumps(suite))
    with pytest.raises(InputError, match="scene smoke-002 is not simulated .status error: espeak-ng failed"):
        collect_inputs([str(tmp_path / "suite.json")])


def test_progress_bar_over_runs_only_on_a_terminal():
    import io

    from flowears.batch.engine import RunBar

    class Terminal(io.StringIO):
        def isatty(self) -> bool:
            return True

    term = Terminal()
    bar = RunBar(term, 3, enabled=term.isatty())
    for status in ("complete", "failed", "complete"):
        bar.update(status)
    bar.close()
    assert term.getvalue().count("\r[") == 3 and "3/3 runs  1 failed" in term.getvalue()
    assert term.getvalue().endswith("\n")
    pipe = io.StringIO()
    bar = RunBar(pipe, 3, enabled=pipe.isatty())
    bar.update("complete")
    bar.close()
    assert pipe.getvalue() == ""


def test_outputs_outside_the_run_folder_fail_the_run_not_the_batch(tmp_path, cluster):
    _, client = cluster
    write_noise(tmp_path / "a.wav", 0.3, channels=1, rate=16000)
    (tmp_path / "abs.yaml").write_text(textwrap.dedent(f"""\
        flowears: 1
        args:
          input: {{default: none.wav}}
        blocks:
          src: {{type: io.FileSource, path: "${{input}}"}}
          wav: {{type: io.WavSink, path: {tmp_path / "shared.wav"}}}
        connect:
          - src -> wav
        """))
    out = tmp_path / "out"
    assert main(["batch", str(tmp_path / "abs.yaml"), str(tmp_path / "a.wav"), "-o", str(out), "-q",
                 "--scheduler", client.scheduler.address]) == 1
    (row,) = _rows(out)
    assert row["status"] == "failed" and "outside the run folder" in row["error"]
    assert not (tmp_path / "shared.wav").exists()
