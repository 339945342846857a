# The small visynth set of the train-mono CPU measurement (docs/mono.md): 160x128, 40 indoor scenes x 24 frames.
#   visynth dataset build --config training/configs/mono_dataset.yaml --out runs/mono_small --workers 1
seed: 15
frames: 24
fps: 3.0
width: 160
height: 128
quality: default
attempts: 2
splits: {train: 0.8, test: 0.2}
generate: {}
families:
  - family: indoor
    scenes: 40
    trajectories: [handheld]
    renderers: [mujoco]
    imu: [d455]
    sparse: ["vins:150:gt"]
