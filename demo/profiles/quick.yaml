# `visynth demo --quick`: the same loop, smaller, in under 5 minutes on 2 CPU cores (quiet machine).
# Keys not given here come from `base` (deep-merged; a list replaces the base's list).
base: full
data:
  frames: 60                          # 2 s at 30 fps, every 4th kept
  splits: {train: 0.75, test: 0.25}
  families:
    - {family: indoor, scenes: 4, trajectories: [handheld], renderers: [mujoco], imu: [d435i]}
blender:
  frames: 2
  generate: {samples: 4}
  families:
    - {family: indoor, scenes: 1, trajectories: [handheld], renderers: [blender], imu: [d435i]}
train:
  trainer: {max_epochs: 3}
allan_minutes: 10
figures: 2
