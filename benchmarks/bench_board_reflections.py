"""Where a planar board's elevation error comes from: the same talker in rooms whose walls, floor and
ceiling reflect or not.

Run: ``python benchmarks/bench_board_reflections.py [--array respeaker_4mic_hat] [-o /tmp/board_refl]``.

One talker 2.4 m from a horizontal board, 4.7 deg above its plane (room 7 x 6 x 3 m, board at 1.2 m, SNR
30 dB). The rooms: nearly anechoic (every surface absorbs 99 %), RT60 0.3 s and 0.7 s (one absorption for
every surface), the 0.7 s room with an anechoic floor and ceiling (only the walls reflect), the same with
anechoic walls (only the floor and ceiling reflect), and the 0.7 s room cut at the first and third image
orders. Each is simulated with ``flowears simulate`` and run through the standard graph; the table gives
the first potential's elevation (median and quartiles) and azimuth error over the talker's active frames.

A board hears the floor's image of a talker (below it) where it would hear a talker above it, so the floor's
and the ceiling's images fall on the listening side, at the talker's azimuth and some 40-60 deg up. A board
a few centimetres across cannot resolve them from the direct path: its peak lands between them.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]

SCENE = """scene: 1
name: {name}
sample_rate: 48000
duration: 6.0
seed: 5
room:
  dimensions: [7.0, 6.0, 3.0]
{room}
array:
  file: {array}
  position: [3.0, 3.0, 1.2]
sources:
  - name: s1
    speech:
      voice: en-us+m1
      text: ["The crooked maze failed to fool the mouse.", "Help the woman get back to her feet."]
      start: 0.5
      pause: 0.5
      rate: 164
    level_db: -29.2
    position: [5.2, 4.0, 1.4]
noise:
  snr_db: 30
  sensor: {{level_db: -60.0}}
"""


def rooms(absorption: float) -> dict[str, str]:
    """Room blocks of the scene file, by label; ``absorption``: the 0.7 s room's, calibrated first."""
    a = f"{absorption:.6f}"
    return {
        "anechoic (99 % everywhere)": "  absorption: 0.99",
        "RT60 0.3 s": "  rt60: 0.3",
        "RT60 0.7 s": "  rt60: 0.7",
        "0.7 s walls, anechoic floor and ceiling": f"  absorption: {{west: {a}, east: {a}, south: {a}, north: {a}, "
                                                   f"floor: 0.99, ceiling: 0.99}}",
        "0.7 s floor and ceiling, anechoic walls": f"  absorption: {{west: 0.99, east: 0.99, south: 0.99, "
                                                   f"north: 0.99, floor: {a}, ceiling: {a}}}",
        "0.7 s, first-order images only": f"  absorption: {a}\n  max_order: 1",
        "0.7 s, up to third-order images": f"  absorption: {a}\n  max_order: 3",
    }


def simulate(folder: Path, name: str, room: str, array: str) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    scene = folder / f"{name}.yaml"
    scene.write_text(SCENE.format(name=name, room=room, array=array))
    out = folder / name
    subprocess.run([sys.executable, "-m", "flowears.cli", "simulate", str(scene), "-o", str(out), "-q"],
                   check=True)
    return out


def first_potential_errors(scene_dir: Path, out_dir: Path) -> tuple[float, float, float, float, float]:
    """True elevation, estimated elevation (median, quartiles) and median absolute azimuth error, degrees."""
    from flowears import api

    truth = json.loads((scene_dir / "truth.json").read_text())
    res = api.run(str(ROOT / "graphs/manyears.yaml"),
                  args={"input": str(scene_dir / "mixture.wav"), "array": str(ROOT / truth["array"]["file"])},
                  taps=["loc.potentials"], output_dir=str(out_dir), processes=1)
    pot = np.asarray(res.taps["loc.potentials"])
    src = truth["sources"][0]
    active = np.asarray(src["active"])
    u = np.asarray(src["direction"], float)[active]
    u[:, 2] = np.abs(u[:, 2])     # the board's listening side (its normal points up here)
    hop = 512 / truth["sample_rate"]
    first = pot[np.clip(np.round(np.asarray(src["t"])[active] / hop).astype(int), 0, len(pot) - 1), 0]
    el = np.degrees(np.arcsin(np.clip(first[:, 2], -1, 1)))
    daz = np.degrees(np.arctan2(first[:, 1], first[:, 0]) - np.arctan2(u[:, 1], u[:, 0]))
    daz = (daz + 180) % 360 - 180
    q25, q50, q75 = np.percentile(el, [25, 50, 75])
    return float(np.degrees(np.arcsin(u[:, 2])).mean()), float(q50), float(q25), float(q75), \
        float(np.median(np.abs(daz)))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--array", default="respeaker_4mic_hat", help="a planar array of hardware/arrays")
    ap.add_argument("-o", "--out", default="/tmp/board_reflections", help="folder of the scenes and runs")
    ns = ap.parse_args()
    folder = Path(ns.out)
    reference = simulate(folder, "calibrate", "  rt60: 0.7", ns.array)
    absorption = json.loads((reference / "truth.json").read_text())["room"]["absorption"]
    print(f"| room ({ns.array}) | true elevation | first potential's elevation, median (quartiles) | "
          f"azimuth error, median |")
    print("| --- | --- | --- | --- |")
    for i, (label, room) in enumerate(rooms(absorption).items()):
        scene_dir = simulate(folder, f"room{i}", room, ns.array)
        true_el, med, q25, q75, daz = first_potential_errors(scene_dir, folder / f"run{i}")
        print(f"| {label} | {true_el:.1f}° | {med:.1f}° ({q25:.1f}–{q75:.1f}) | {daz:.1f}° |", flush=True)


if __name__ == "__main__":
    main()
