# `visynth demo --quick`: the same loop, smaller, in under 5 minutes on 2 CPU cores (quiet machine).
# Keys not given here come from `base` (deep-merged; a list replaces the base's list).
base: full
data:
  frames: 60                          # 2 s at 30 fps: the first 0.5 s skipped, every 4th frame kept (12 a sequence)
  splits: {train: 0.75, test: 0.25}
  families:
    - {family: indoor, scenes: 8, trajectories: [handheld], renderers: [mujoco], imu: [d435i]}
blender:
  frames: 2
  generate: {samples: 4}
  families:
    - {family: indoor, scenes: 1, trajectories: [handheld], renderers: [blender], imu: [d435i]}
train_seeds: 1                        # one training seed: the quick run is a check of the loop, not a figure
train:
  trainer: {max_steps: 150}
allan_minutes: 10
figures: 2
