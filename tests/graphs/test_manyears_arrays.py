"""graphs/manyears.yaml assumes no array, rate or frame length: other arrays run from the same graph."""

from __future__ import annotations

import textwrap
from pathlib import Path

import pytest

from flowears.evaluate.regression import require, run_scene

ROOT = Path(__file__).resolve().parents[2]
GRAPH = ROOT / "graphs" / "manyears.yaml"

SCENE = """\
scene: 1
name: small_{array}
doc: one talker in a small room, for arrays other than the cube
sample_rate: {rate}
duration: 4.0
seed: 3
room: {{dimensions: [6.0, 5.0, 3.0], rt60: 0.3}}
array: {{file: {array}, position: [3.1, 2.4, 1.2], orientation: {{yaw: 0, pitch: 0, roll: 0}}, reference_mic: 0}}
sources:
  - name: talker
    speech:
      voice: en-us+f5
      text: [The birch canoe slid on the smooth planks., Glue the sheet to the dark blue background.]
      start: 0.2
      pause: 0.4
    level_db: -30
    position: {{azimuth: 60, elevation: 20, distance: 1.5}}
noise: {{snr_db: 20, diffuse: {{level_db: 0}}, sensor: {{level_db: -25}}}}
"""


def _scene(tmp_path: Path, array: str, rate: int) -> Path:
    path = tmp_path / f"small_{array}.yaml"
    path.write_text(textwrap.dedent(SCENE.format(array=array, rate=rate)))
    return path


def _four_mic(tmp_path: Path) -> dict:
    # the whole band up to Nyquist: a 6.4 cm board needs the high frequencies (detection 0.79 against 0.44 with
    # the graph's 6 kHz, docs/manyears.md)
    return run_scene(GRAPH, _scene(tmp_path, "respeaker_usb4", 16000),
                     args={"hop": 256, "frame": 512, "f_high": 8000}, workdir=tmp_path, audio=False)


def test_four_microphones_at_16_khz_with_512_point_frames(tmp_path):
    # A 6.4 cm planar board at 16 kHz runs from the same graph and blocks; its azimuth is right, its
    # elevation (20 degrees up) is the weak axis of so small a planar array.
    m = _four_mic(tmp_path)
    talker = m["sources"]["talker"]
    assert m["summary"]["tracks"] >= 1 and talker["track_id"] is not None
    assert abs(talker["azimuth_bias_deg"]) < 5.0, talker
    require(m, loc_error_median_deg_max=10.0)


@pytest.mark.xfail(strict=False, reason="measured: detection 0.79 within 10 deg, median error 6.7 deg "
                                        "(elevation, 6.3 deg low), longest false track 0.65 s, on the 4-mic "
                                        "board at 16 kHz")
def test_four_microphones_track_as_well_as_the_cube(tmp_path):
    require(_four_mic(tmp_path), detection_rate_min=0.8, loc_error_median_deg_max=5.0,
            longest_false_track_s_max=1.0)


def test_sixteen_microphones(tmp_path):
    m = run_scene(GRAPH, _scene(tmp_path, "uma16", 48000), workdir=tmp_path, audio=False)
    require(m, detection_rate_min=0.9, loc_error_median_deg_max=6.0)
