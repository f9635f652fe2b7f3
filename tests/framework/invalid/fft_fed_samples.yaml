# expect: 10:5: cannot connect src.samples (samples) to fft.frames (expects frames)
flowears: 1
blocks:
  src:  {type: io.FileSource, path: tone2.wav, hop: 128}
  fft:  {type: dsp.Fft}
  ifft: {type: dsp.Ifft}
  ola:  {type: dsp.OverlapAdd}
  out:  {type: io.WavSink, path: out.wav}
connect:
  - src -> fft -> ifft -> ola -> out
