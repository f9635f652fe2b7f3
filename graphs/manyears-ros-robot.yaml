flowears: 1
doc: >
  The robot's half of a ManyEars split over ROS: capture the microphone array and publish its audio
  on a ROS topic (audio_utils/AudioFrame, one message per hop, stamped on the audio's time), for
  graphs/manyears-ros-station.yaml to process on another machine. ROS 1 or ROS 2 by the ros argument
  (docs/ros.md).
seed: 0
args:
  input: {default: demo, doc: "a sound card (profile:NAME, device:NAME, alsa:PCM...), or a file / demo to play into ROS"}
  array: {default: cube8, doc: "microphone array: hardware/arrays/NAME.yaml, a path, or a name"}
  hop: {default: 512, doc: samples per message}
  ros: {default: ros1, doc: "ros1 (ROS_MASTER_URI) or ros2 (ROS_DOMAIN_ID)"}
  topic: {default: audio, doc: audio topic}
  format: {default: float, doc: "sample format of the messages: float (exact), signed_32, signed_16 (half the bytes)"}
  stamps: {default: wall, doc: "wall: stamps on the wall clock (sound cards); stream: 0 at the first sample"}
  subscribers: {default: 0, doc: "wait for this many subscribers before publishing (a file played into ROS)"}
blocks:
  src:   {type: io.AudioInput, input: "${input}", array: "${array}", hop: "${hop}"}
  audio: {type: ros.AudioSink, generation: "${ros}", node: flowears_robot, topic: "${topic}", format: "${format}",
          stamps: "${stamps}", subscribers: "${subscribers}"}
connect:
  - src -> audio
