# A talker who walks on while pausing between sentences (issue 13): she walks 120 degrees around the cube
# array at 1.8 m (about 26 deg/s), and each pause (1.2 s) outlasts her track's allowance, so the track is
# deleted while she walks on silently. She must keep one id: her track's prediction moves on with her.
# A second talker speaks from a fixed place on the other side.
scene: 1
name: walk_pause
doc: a walker who pauses while walking on keeps one id; a static talker on the other side keeps another
sample_rate: 48000
duration: 9.0
seed: 0
room:
  dimensions: [7.0, 6.0, 2.8]
  rt60: 0.45
array:
  file: cube8
  position: [3.5, 3.0, 1.2]
  orientation: {yaw: 0}
sources:
  - name: walker
    speech:
      voice: en-us+f3
      text:
        - The birch canoe slid on the smooth planks.
        - Glue the sheet to the dark blue background.
        - It is easy to tell the depth of a well.
      start: 0.3
      pause: 1.2
    level_db: -30
    path:
      - {t: 0.0, azimuth: -60, elevation: 10, distance: 1.8}
      - {t: 4.5, azimuth: 60, elevation: 10, distance: 1.8}
      - {t: 9.0, azimuth: 60, elevation: 10, distance: 1.8}
  - name: still
    speech:
      voice: en-us+m3
      text:
        - Rice is often served in round bowls.
        - The juice of lemons makes fine punch.
      start: 1.0
      pause: 0.8
    level_db: -32
    position: {azimuth: 170, elevation: 5, distance: 2.0}
noise:
  snr_db: 20
  diffuse: {level_db: -6}
  sensor: {level_db: -30}
