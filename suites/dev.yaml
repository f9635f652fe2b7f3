# The development split: tune graphs and block defaults on these scenes (docs/simulate.md, "Scene suites").
# Its seeds (100000-199999) never overlap those of test.yaml (200000-299999): no scene is in both.
suite: 1
name: dev
doc: development split -- tune on it
seed: 100000                    # scene i has seed 100000 + i
count: 100
duration: [6.0, 10.0]           # s
arrays: all                     # every hardware/arrays file, cycled
rate: native                    # each array at its sound card's default rate
room:
  size: [3.0, 10.0]             # m, length and width
  height: [2.5, 4.0]            # m
  rt60: [0.2, 1.2]              # s, target (calibrated)
noise:
  snr_db: [0.0, 30.0]
  kinds: [diffuse, directional, both]
talkers:
  count: [1, 4]
  distance: [0.7, 4.0]          # m, from the microphones' centroid
  elevation: [-20.0, 60.0]      # deg
  pause: [0.3, 3.0]             # s between sentences
  speed: [0.3, 1.5]             # m/s
  scenarios: [static, moving, crossing, onoff]
classes:
  reverberant: 0.7              # s: RT60 targets from this up are 'reverberant'
  many_talkers: 3               # this many talkers or more: 'many-talkers'
