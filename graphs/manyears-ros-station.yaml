flowears: 1
doc: >
  The workstation's half of a ManyEars split over ROS: subscribe to the robot's audio topic
  (graphs/manyears-ros-robot.yaml, or any audio_utils/AudioFrame publisher), run the ManyEars graph of
  graphs/manyears.yaml on it (the same blocks and parameters; tests/ros/test_ros1_graphs.py keeps them
  in sync), and publish the tracked sources (manyears_ros/ManyEarsTrackedAudioSource, odas_ros-style
  OdasSstArrayStamped, a PoseStamped per source, the array's frame on /tf_static) and each source's
  separated and post-filtered audio, stamped on the audio's time; tracks.jsonl, potentials.jsonl and
  the per-source WAVs are written as by graphs/manyears.yaml. ROS 1 or ROS 2 by the ros argument
  (docs/ros.md).
seed: 0
args:
  array: {default: cube8, doc: "microphone array: hardware/arrays/NAME.yaml, a path, or a name"}
  hop: {default: 512, doc: hop in samples (frame = 2 hops)}
  frame: {default: 1024, doc: STFT frame length in samples}
  potentials: {default: 4, doc: potential sources per frame (Q)}
  e_t: {default: 0.0015, doc: beamformer energy threshold of eq 6 (normalised energy scale; docs/blocks/localization.md)}
  f_high: {default: 6000, doc: "highest frequency localized, Hz (clipped to Nyquist); arrays smaller than 0.55 m go higher (loc.f_high_aperture)"}
  source_distance: {default: 1.6, doc: "distance of the modelled talkers from the microphones' centroid, m, for localization and separation (null: plane waves)"}
  ros: {default: ros1, doc: "ros1 (ROS_MASTER_URI) or ros2 (ROS_DOMAIN_ID)"}
  topic: {default: audio, doc: audio topic to subscribe to}
  sample_rate: {default: 48000, doc: "rate of the audio topic, Hz (a message at another rate is an error)"}
  stall_timeout: {default: 5.0, doc: "end the run when the audio stops for this long, s"}
  frame_id: {default: mic_array, doc: "the array's frame: headers, poses, the static transform"}
  parent_frame: {default: base_link, doc: "the frame the array is mounted in ('' for no transform)"}
blocks:
  # ---- the robot's audio in, instead of graphs/manyears.yaml's io.AudioInput
  src:      {type: ros.AudioSource, generation: "${ros}", node: flowears_station, topic: "${topic}", array: "${array}",
             hop: "${hop}", sample_rate: "${sample_rate}", stall_timeout: "${stall_timeout}"}
  # ---- graphs/manyears.yaml's blocks, unchanged (its comments say why each value)
  stft:     {type: dsp.Stft, frame: "${frame}"}
  noise:    {type: noise.Mcra}
  weight:   {type: noise.SnrWeight, alpha_d: 0.15}
  loc:      {type: loc.SrpPhat, count: "${potentials}", e_t: "${e_t}", source_distance: "${source_distance}",
             f_high: "${f_high}", f_high_aperture: 3300, diffuse: true}
  track:    {type: track.Kalman, confirm_time: 0.1, delete_time: 0.35, delete_time_max: 0.5, new_min_separation: 25,
             slots: 12, still_motion: [0.5, 0.005], handover_separation: 25}   # or track.ParticleFilter
  preroll:  {type: sep.Preroll, time: 0.3}
  sep:      {type: sep.Gss, source_distance: "${source_distance}"}
  post:     {type: sep.PostFilter}
  sep_wave: {type: dsp.SourceIstft}
  post_wave: {type: dsp.SourceIstft}
  separated:    {type: io.SourceWavs, dir: separated}
  postfiltered: {type: io.SourceWavs, dir: postfiltered}
  tracks:     {type: io.JsonlSink, path: tracks.jsonl}
  potentials: {type: io.JsonlSink, path: potentials.jsonl}
  # ---- out on ROS
  ros_tracks:       {type: ros.TracksSink, generation: "${ros}", node: flowears_station, frame_id: "${frame_id}",
                     parent_frame: "${parent_frame}"}
  ros_separated:    {type: ros.SourceAudioSink, generation: "${ros}", node: flowears_station, topic: sources/separated,
                     frame_id: "${frame_id}"}
  ros_postfiltered: {type: ros.SourceAudioSink, generation: "${ros}", node: flowears_station, topic: sources/postfiltered,
                     frame_id: "${frame_id}"}
connect:
  - src -> stft -> noise -> weight
  - stft -> weight.spectra
  - stft -> loc.spectra
  - weight -> loc.weights
  - loc -> track
  - loc -> potentials
  - track -> tracks
  - stft -> preroll.spectra
  - track -> preroll.tracks
  - preroll.delayed -> sep.spectra
  - preroll.prerolled -> sep.tracks
  - sep -> post.separated
  - preroll.prerolled -> post.tracks
  - noise -> post.noise
  - sep -> sep_wave -> separated.audio
  - post -> post_wave -> postfiltered.audio
  - preroll.prerolled -> separated.tracks
  - preroll.prerolled -> postfiltered.tracks
  # ROS: tracks, per-source audio, each stamped from the source's stamps
  - track -> ros_tracks.tracks
  - src.stamps -> ros_tracks.stamps
  - sep_wave -> ros_separated.audio
  - preroll.prerolled -> ros_separated.tracks
  - src.stamps -> ros_separated.stamps
  - post_wave -> ros_postfiltered.audio
  - preroll.prerolled -> ros_postfiltered.tracks
  - src.stamps -> ros_postfiltered.stamps
