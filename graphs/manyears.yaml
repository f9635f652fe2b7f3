flowears: 1
doc: >
  The ManyEars system (Grondin et al.): localize sound sources by SRP-PHAT on a unit-sphere grid,
  track them (a Kalman filter per source; track.ParticleFilter is the paper's, one line away) so each keeps an id, separate them by geometric source
  separation, clean each with the post-filter, and write tracks, potential sources and one WAV
  per source. Defaults are the paper's where they carry over (48 kHz, N 1024, hop 512, Q 4, cube array);
  docs/manyears.md gives what differs and why.
seed: 0
args:
  input: {default: demo, doc: "audio file (WAV/FLAC), ManyEars raw (.raw), 'demo', or a sound card (device:NAME, profile:NAME)"}
  array: {default: cube8, doc: "microphone array: hardware/arrays/NAME.yaml, a path, or a name"}
  hop: {default: 512, doc: hop in samples (frame = 2 hops)}
  frame: {default: 1024, doc: STFT frame length in samples}
  potentials: {default: 4, doc: potential sources per frame (Q)}
  e_t: {default: 0.0015, doc: beamformer energy threshold of eq 6 (normalised energy scale; docs/blocks/localization.md)}
  f_high: {default: 6000, doc: "highest frequency localized, Hz (clipped to Nyquist); arrays smaller than 0.55 m go higher (loc.f_high_aperture)"}
  source_distance: {default: 1.6, doc: "distance of the modelled talkers from the microphones' centroid, m, for localization and separation (null: plane waves)"}
blocks:
  src:      {type: io.AudioInput, input: "${input}", array: "${array}", hop: "${hop}"}
  stft:     {type: dsp.Stft, frame: "${frame}"}
  noise:    {type: noise.Mcra}
  # alpha_d 0.15 (the paper's 0.1, which it says to adjust to the room): the a-priori SNR follows the current
  # frame a little faster, so the first frames of each word, where the direct sound is above the reverberation,
  # weigh more than the tail. Hard scene (RT60 1 s, 0 dB) detection 0.78 -> 0.86; docs/manyears.md.
  weight:   {type: noise.SnrWeight, alpha_d: 0.15}
  # source_distance 1.6 m: steer to talkers at conversational distance (spherical waves from 1.6 m, not plane
  # waves). On the robot array (0.7 m tall, not centrosymmetric) the plane-wave model put a talker 1.6 m away
  # 1.6-3.4 deg off and fell apart above 4 kHz; with the near-field model the band can go up to
  # f_high 6000 Hz, where the finer lobes localize better on both arrays. Measured on the five scenes
  # (docs/manyears.md): hard median 1.16 -> 0.72 deg, static 0.23 -> 0.19, four sources 0.61 -> 0.28,
  # moving B 1.36 -> 0.93, moving A 1.30 -> 1.22; every floor kept.
  # diffuse and f_high_aperture 3300 Hz m, chosen on the dev suite (all 100 scenes; docs/manyears.md, "Diffuse
  # sound on the planar boards"): the diffuse field pulls a small planar board's talkers 10-20 deg towards its
  # normal, and a board a few cm across needs the high bins for the lobe width the cube has at 6 kHz (the cube
  # and the robot array keep 6 kHz; boards of 6-9 cm go to Nyquist). IDF1 0.33 -> 0.42, detection 0.41 -> 0.50,
  # ghost tracks 5.6 -> 3.8 s a scene; the 3-D arrays' 23 scenes within 0.01 (diffuse alone). 20 kHz for every
  # array scored the same on dev but cost the cube's four-source scene 0.12 detection.
  loc:      {type: loc.SrpPhat, count: "${potentials}", e_t: "${e_t}", source_distance: "${source_distance}",
             f_high: "${f_high}", f_high_aperture: 3300, diffuse: true}
  # The tracker's life-cycle times were chosen on the dev suite (suites/dev.yaml), on its scenes recorded with
  # the 3-D arrays (cube8, manyears_robot8: 23 scenes; on the small planar boards directions are 20-40 deg off
  # in elevation, which no tracker fixes, and there every score rewards showing nothing), by the identity F1
  # of replays of their potentials (benchmarks/retrack.py, a grid of 12 points), and are reported on the test
  # suite (docs/manyears.md, "One voice, one id"):
  # confirm_time 0.1 s, delete_time 0.35 s, delete_time_max 0.5 s (block: 0.05, 0.5, 1.5): IDF1 0.54 ->
  # 0.66, ghost tracks 5.6 -> 2.2 s a scene, ids per talker 1.42 -> 1.30, detection 0.88 -> 0.82. A deleted
  # track comes back with its id, at once, when its talker is heard again where it may be by now (revival,
  # on by default), so a short allowance costs no id; a new talker's 0.1 s of confirmation keeps most ghosts
  # off. confirm_time 0.2 s scores the same IDF1 (0.662) with detection 0.75: a tie goes to the value
  # nearest the block's.
  # new_threshold: the block's (the paper's 0.5); 0.1 (the C library's cube demo, used before) gave IDF1 0.625.
  # new_min_separation 25 deg (block 10): no new track within 25 deg of one alive, where a talker's side lobes
  # and early reflections start duplicates: IDF1 0.662 -> 0.676, ghosts 2.2 -> 1.6 s, ids per talker 1.30 ->
  # 1.24, detection 0.82 -> 0.81 (15: 0.646, 20: 0.672, 30: 0.674, 40: 0.653).
  # handover_separation 25 deg: a track quiet for delete_time next to a newly confirmed one goes at once (its
  # talker walked there while silent); with neither it nor merging IDF1 is 0.616.
  # slots 12 (default 8): tentative tracks hold a slot for up to probation_time; at start-up (the noise estimate
  # still converging) or in a burst of reflections, 8 slots can all be taken when a talker starts.
  # still_motion: two motion models per track (IMM), the constant-velocity one and a still one that averages a
  # standing talker's reverberant wander over about a second; moving talkers switch to the first
  # (docs/blocks/tracking.md, IMM). still_motion and model_switch_rate are the Kalman filter's;
  # track.ParticleFilter accepts and ignores them (`flowears blocks track.ParticleFilter` says why).
  track:    {type: track.Kalman, confirm_time: 0.1, delete_time: 0.35, delete_time_max: 0.5, new_min_separation: 25,
             slots: 12, still_motion: [0.5, 0.005], handover_separation: 25}   # or track.ParticleFilter
  # preroll 0.3 s: the separation chain runs 0.3 s late so that each source's audio starts up to 0.3 s before its
  # track does. A tracker shows a talker only after hearing it for a while (0.26 s on average on the dev suite's
  # 3-D arrays), and the start of a sentence is what a listener and a recognizer need most; with oracle tracks
  # 0.25 s late at each onset the separated STOI gain falls from +0.13 to +0.06. The tracks on the output are
  # not delayed. Chosen on the dev suite (all 100 scenes, full runs) for pre-rolls 0, 0.2, 0.3, 0.4, 0.5 s:
  # STOI gain over the reference microphone -0.064, -0.023, -0.015, -0.006, -0.003; SDR gain -2.25, -1.90,
  # -1.80, -1.83, -2.00 dB: 0.3 s has the best SDR and a STOI within 0.012 of the longest, at less latency.
  preroll:  {type: sep.Preroll, time: 0.3}
  # the separator steers with the localizer's model (blocks/geometry.py): spherical waves from source_distance
  # metres from the microphones' centroid; or sep.Mvdr, sep.DelayAndSum (same lines). docs/blocks/separation.md.
  sep:      {type: sep.Gss, source_distance: "${source_distance}"}
  post:     {type: sep.PostFilter}
  sep_wave: {type: dsp.SourceIstft}
  post_wave: {type: dsp.SourceIstft}
  # Which to use: postfiltered/, for speech recognition as for listening. With the pre-roll, pocketsphinx's WER
  # is 0.526 post-filtered against 0.551 separated over 94 dev scenes (-0.025 +- 0.014), 0.612 against 0.634
  # over 98 test scenes; without it the two were alike (0.589 and 0.592 on dev). docs/manyears.md, "Outputs".
  separated:    {type: io.SourceWavs, dir: separated}
  postfiltered: {type: io.SourceWavs, dir: postfiltered}
  tracks:     {type: io.JsonlSink, path: tracks.jsonl}
  potentials: {type: io.JsonlSink, path: potentials.jsonl}
connect:
  # preprocessing: stationary noise (MCRA) and the SNR weighting zeta of eqs 1-4
  - src -> stft -> noise -> weight
  - stft -> weight.spectra
  # localization and tracking
  - stft -> loc.spectra
  - weight -> loc.weights
  - loc -> track
  - loc -> potentials
  - track -> tracks
  # separation and post-filter, per tracked source
  - stft -> preroll.spectra
  - track -> preroll.tracks
  - preroll.delayed -> sep.spectra
  - preroll.prerolled -> sep.tracks
  - sep -> post.separated
  - preroll.prerolled -> post.tracks
  - noise -> post.noise          # the microphones' noise starts each new source's noise estimate
  - sep -> sep_wave -> separated.audio
  - post -> post_wave -> postfiltered.audio
  - preroll.prerolled -> separated.tracks
  - preroll.prerolled -> postfiltered.tracks
