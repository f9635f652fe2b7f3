# The smoke split for CI: four short scenes (one per scenario) on the small 16 kHz boards, simulated in
# well under a minute. Seeds 900000-900003, apart from dev and test.
suite: 1
name: smoke
doc: smoke split for CI -- checks that things run, not how well
seed: 900000
count: 4
duration: [4.0, 5.0]            # s
arrays: [respeaker_usb4, respeaker_4mic_hat, respeaker_6mic]
rate: 16000                     # Hz, where the array's card offers it
room:
  size: [3.0, 6.0]
  height: [2.5, 3.0]
  rt60: [0.2, 0.5]
noise:
  snr_db: [10.0, 30.0]
talkers:
  count: [1, 3]
  distance: [0.7, 2.5]
  elevation: [-20.0, 60.0]
  pause: [0.3, 3.0]
  speed: [0.3, 1.5]
  scenarios: [static, moving, crossing, onoff]
