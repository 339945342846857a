# The primitive rooms (indoor-basic, the indoor worlds of the day issue 15 was filed) in the shape of
# mono_dataset.yaml: 160x128, 160 scenes x 16 frames, the same seed and splits; only the family differs.
#   visynth dataset build --config training/configs/mono_dataset_basic.yaml --out runs/mono_basic --workers 2
seed: 15
frames: 16
fps: 2.0
width: 160
height: 128
quality: default
attempts: 2
splits: {train: 0.8, test: 0.2}
generate: {}
families:
  - family: indoor-basic
    scenes: 160
    trajectories: [handheld]
    renderers: [mujoco]
    imu: [d455]
    sparse: ["vins:150:gt"]
