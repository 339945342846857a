# The test suite's profile (`visynth demo --profile tiny`, hidden): every stage, as small as it goes.
# Its numbers mean nothing; it checks the plumbing (resume, report, numbers equal to the metrics files).
base: full
data:
  frames: 10
  fps: 10.0
  keep_every: 1
  skip_frames: 2                      # (the warm-up skip, as in full, scaled to 10 frames)
  width: 64
  height: 48
  splits: {train: 0.5, test: 0.5}
  families:
    - {family: indoor, scenes: 2, trajectories: [handheld], renderers: [mujoco], imu: [d435i]}
blender:
  frames: 1
  fps: 10.0
  width: 64
  height: 48
  generate: {samples: 1}
  families:
    - {family: indoor, scenes: 1, trajectories: [handheld], renderers: [blender], imu: [d435i]}
sparse:
  vins: {points: 40, params: {min_distance_px: 3.0, window_px: 7}}
  xivo: {points: 40, params: {min_distance_px: 1.0, window_px: 7, min_track_age: 2}}
  vio: {points: 40, params: {min_distance_px: 3.0, window_px: 7}}
train_seeds: 2
train:
  data: {train_size: [32, 64], cache_size: [48, 64], batch_size: 2, robust: {keep: [0.5, 1.0]}}
  trainer: {max_epochs: 1, max_steps: 2}
allan_minutes: 2
figures: 1
