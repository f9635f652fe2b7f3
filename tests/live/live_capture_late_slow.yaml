flowears: 1
doc: >
  live_capture.yaml with the slow block after the inverse STFT, so that in two pipeline stages
  (--processes 2) it runs in the second one, a forked process (tests/live).
args:
  device: {default: "profile:jack_dummy8", doc: device spec}
  duration: {default: 3.0, doc: seconds of audio to capture}
  delay: {default: 0.0, doc: seconds the slow block sleeps per frame}
  buffer: {default: 2.0, doc: ring buffer capacity in seconds}
  record: {default: rec.wav, doc: raw input recording}
blocks:
  mic:   {type: io.DeviceSource, device: "${device}", duration: "${duration}", buffer: "${buffer}", record: "${record}"}
  stft:  {type: dsp.Stft, frame: 1024}
  istft: {type: dsp.Istft}
  slow:  {type: ./slow_block.py:Slow, delay: "${delay}"}
  out:   {type: io.WavSink, path: out.wav}
connect:
  - mic -> stft -> istft -> slow -> out
