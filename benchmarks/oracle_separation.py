"""How well the separation chain does with perfect tracks: the standard graph with its tracker replaced by
the scene's truth.

Each scene of a suite runs through ``graphs/manyears.yaml`` (or ``--graph``) with the tracking block swapped
for :class:`OracleTracks`, which reads the scene's ``truth.json`` and gives one slot and id per talker, at its
true direction, while the talker is active; ``flowears eval`` then scores the separated and post-filtered
audio as for any run. Degraded oracles say which tracking error costs the separation most:
``--onset-delay S`` starts each utterance's track ``S`` late (a tracker's confirmation), ``--jitter DEG``
adds a slowly varying direction error, ``--always`` keeps every talker's track for the whole scene.

Usage::

    python benchmarks/oracle_separation.py scenes/dev --only cube8,manyears_robot8
    python benchmarks/oracle_separation.py scenes/dev --only cube8,manyears_robot8 --onset-delay 0.1 0.25
    python benchmarks/oracle_separation.py scenes/dev --only cube8 --set preroll.time=0     # without the pre-roll
    python benchmarks/oracle_separation.py scenes/dev --jitter 2 --workers 2 -o out/oracle

``SUITE`` is a folder written by ``flowears simulate --suite`` (its ``suite.json`` lists the scenes). One row
per variant: the means over the scenes of the scores ``flowears batch`` reports.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
import tempfile
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from flowears import Block, In, Out, Param
from flowears.block import StreamMeta
from flowears.ports import Potentials, Tracks

ROOT = Path(__file__).resolve().parents[1]
METRICS = ("detection_rate", "siri_reverb_db", "sdri_reverb_db", "sdri_direct_db", "stoi", "stoi_improvement",
           "post_sdri_reverb_db", "post_stoi_improvement")


class OracleTracks(Block):
    """Tracks from a scene's truth: one slot and id per talker, at its true direction while it is active.

    Its input only paces it (one frame of tracks per frame of potentials); the localizer's output is not used.
    """

    potentials = In(Potentials("Q"), doc="the localizer's potentials: only their frames are used")
    tracks = Out(Tracks("S"), doc="the talkers of the truth, slot j for talker j")
    truth = Param(str, doc="the scene's truth.json")
    slots = Param(int, default=4, ge=1, doc="track slots (talkers beyond them are left out)")
    always = Param(bool, default=False, doc="every talker tracked for the whole scene, not only while active")
    onset_delay = Param(float, default=0.0, ge=0, unit="s", doc="each active run's track starts this late")
    jitter = Param(float, default=0.0, ge=0, unit="deg",
                   doc="direction error per axis, a first-order random walk of about 0.1 s")
    seed = Param(int, default=0, ge=0, doc="seed of the direction error")

    def sizes(self, meta: StreamMeta) -> dict[str, int]:
        return {"S": self.slots}

    def start(self, ctx) -> None:
        from flowears.evaluate.io import load_truth

        self._truth = truth = load_truth(self.truth)
        meta = ctx.meta
        n = meta.frame_length or meta.hop
        self._t0 = (meta.hop - n / 2 - meta.delay) / meta.sample_rate
        self._dt = meta.hop / meta.sample_rate
        self._frame = 0
        late = int(round(self.onset_delay / truth.frame_period))
        self._active = []
        for src in truth.sources:
            act = src.active.copy()
            for first in np.flatnonzero(np.diff(np.r_[0, act.astype(int)]) == 1):
                act[first:first + late] = False
            self._active.append(act)
        self._rng = np.random.default_rng(self.seed)
        self._error = np.zeros((self.slots, 3))

    def process(self, potentials: np.ndarray) -> dict[str, np.ndarray]:
        t = potentials.shape[0]
        out = np.full((t, self.slots, 5), -1.0)
        truth = self._truth
        keep, spread = 0.9, np.radians(self.jitter) * np.sqrt(1 - 0.9 ** 2)
        for i in range(t):
            time = self._t0 + (self._frame + i) * self._dt
            k = int(np.clip(round(time / truth.frame_period), 0, len(truth.t) - 1))
            for j, src in enumerate(truth.sources[:self.slots]):
                if self.jitter:
                    self._error[j] = keep * self._error[j] + self._rng.normal(0.0, spread, 3)
                if self.always or self._active[j][k]:
                    u = src.direction[k] + self._error[j]
                    out[i, j] = (j + 1, *(u / np.linalg.norm(u)), 1.0)
        self._frame += t
        return {"tracks": out}


def oracle_graph(graph: Path, folder: Path) -> Path:
    """``graph`` with its ``track`` block replaced by :class:`OracleTracks` (its parameters as graph arguments)."""
    text = graph.read_text()
    line = re.compile(r"^  track: *\{type: *track\.\w+.*?\}[^\n]*\n", re.M | re.S)
    if not line.search(text):
        raise SystemExit(f"{graph}: no 'track: {{type: track....}}' block to replace")
    block = (f'  track: {{type: "{Path(__file__).resolve()}:OracleTracks", truth: "${{truth}}", '
             'always: "${always}", onset_delay: "${onset_delay}", jitter: "${jitter}"}\n')
    text = line.sub(block, text, count=1)
    text = text.replace("args:\n", "args:\n  truth: {default: '', doc: the scene's truth.json}\n"
                        "  always: {default: false, doc: tracked all along}\n"
                        "  onset_delay: {default: 0.0, doc: s late at each onset}\n"
                        "  jitter: {default: 0.0, doc: deg of direction error}\n", 1)
    out = folder / "oracle.yaml"
    out.write_text(text)
    return out


def run_one(job: tuple[str, str, str, dict, dict, str]) -> dict:
    graph, scene, array, args, sets, out = job
    from flowears import api
    from flowears.evaluate.core import evaluate

    api.run(graph, args={"input": str(Path(scene) / "mixture.wav"), "array": array,
                         "truth": str(Path(scene) / "truth.json"), **args}, sets=sets, output_dir=out, processes=1)
    return evaluate(out, Path(scene) / "truth.json")["summary"]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("suite", type=Path, help="folder written by flowears simulate --suite")
    ap.add_argument("--graph", type=Path, default=ROOT / "graphs" / "manyears.yaml")
    ap.add_argument("--only", default="", help="comma-separated arrays (default: every scene)")
    ap.add_argument("--onset-delay", type=float, nargs="*", default=[], help="variants: tracks late at onsets, s")
    ap.add_argument("--jitter", type=float, nargs="*", default=[], help="variants: direction error, deg")
    ap.add_argument("--always", action="store_true", help="also the variant tracked for the whole scene")
    ap.add_argument("--set", action="append", default=[], metavar="BLOCK.PARAM=VALUE",
                    help="override a block parameter of the graph, e.g. --set preroll.time=0")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("-o", "--out", type=Path, default=None, help="keep the runs here (default: a temporary folder)")
    ns = ap.parse_args(argv)
    import yaml

    sets = {}
    for item in ns.set:
        key, eq, value = item.partition("=")
        if not eq or "." not in key:
            raise SystemExit(f"--set {item!r}: write BLOCK.PARAM=VALUE")
        sets[key] = yaml.safe_load(value)
    index = json.loads((ns.suite / "suite.json").read_text())
    only = {a for a in ns.only.split(",") if a}
    scenes = [e for e in index["scenes"] if not only or e["array"] in only]
    if not scenes:
        raise SystemExit(f"{ns.suite}/suite.json: no scene of the arrays {sorted(only)}")
    variants = [("oracle", {})]
    variants += [(f"onset +{d:g} s", {"onset_delay": d}) for d in ns.onset_delay]
    variants += [(f"jitter {j:g} deg", {"jitter": j}) for j in ns.jitter]
    if ns.always:
        variants.append(("always", {"always": True}))
    with tempfile.TemporaryDirectory() as tmp:
        out = ns.out or Path(tmp)
        out.mkdir(parents=True, exist_ok=True)
        graph = oracle_graph(ns.graph, out)
        jobs = []
        for v, (_, args) in enumerate(variants):
            for e in scenes:
                array = str(ROOT / "hardware" / "arrays" / f"{e['array']}.yaml")
                jobs.append((str(graph), str(ns.suite / e["folder"]), array, args, sets, str(out / f"v{v}" / e["id"])))
        with ProcessPoolExecutor(ns.workers) as pool:
            summaries = list(pool.map(run_one, jobs))
    print(f"{len(scenes)} scenes of {ns.suite}; means over them")
    print("| variant | " + " | ".join(METRICS) + " |")
    print("| --- |" + " --- |" * len(METRICS))
    for v, (name, _) in enumerate(variants):
        rows = summaries[v * len(scenes):(v + 1) * len(scenes)]
        means = [np.nanmean([r[m] if isinstance(r.get(m), (int, float)) else np.nan for r in rows]) for m in METRICS]
        print(f"| {name} | " + " | ".join(f"{x:.3f}" for x in means) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
