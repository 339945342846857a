# `visynth demo` full profile: the whole loop in under 20 minutes on 2 CPU cores (quiet machine).
# `data` and `blender` are `visynth dataset build` configs (the demo writes them, with its --seed, to
# DIR/configs/ and builds them; re-running resumes). Image geometry is shared by every stage: 128 x 96,
# fx = fy = 64 (TartanAir's 90 degree horizontal field of view), so the SML is evaluated as it was trained.
data:
  seed: 0
  frames: 20
  fps: 10.0
  width: 128
  height: 96
  quality: fast
  attempts: 2
  splits: {train: 0.8, test: 0.2}     # by scene: test scenes are never seen in training
  generate: {}
  families:
    - {family: indoor, scenes: 10, trajectories: [handheld], renderers: [mujoco], imu: [d435i]}
    - {family: outdoor, scenes: 10, trajectories: [handheld], renderers: [mujoco], imu: [d435i]}
blender:                              # renderer shift: new scenes (another root seed), Cycles at low samples
  seed_offset: 1000
  frames: 4
  fps: 10.0
  width: 128
  height: 96
  quality: fast
  attempts: 2
  splits: {test: 1.0}
  generate: {samples: 8}
  families:
    - {family: indoor, scenes: 1, trajectories: [handheld], renderers: [blender], imu: [d435i]}
    - {family: outdoor, scenes: 1, trajectories: [handheld], renderers: [blender], imu: [d435i]}
sparse:
  # The trackers' pixel settings scaled from 640 px to 128 px wide (x 0.2), so 150 features fit as at 640 x 480.
  vins: {pattern: vins, points: 150, source: gt, params: {min_distance_px: 6.0, window_px: 9}}
  xivo: {pattern: xivo, points: 150, source: triangulated, params: {min_distance_px: 1.0, window_px: 9}}
  vio: {pattern: vins, points: 150, source: vio, params: {min_distance_px: 6.0, window_px: 9}}   # vio/ (issue 13)
train:                                # a `visynth train` config without data.train / data.mono (the demo adds them)
  data: {train_size: [96, 128], augment: true, batch_size: 4, num_workers: 0, valid_range: [0.2, 50.0]}
  model: {inputs: [ga_depth, scaffolding], depth_range: [0.1, 80.0], encoder_weights: null}
  optim: {lr: 1.0e-3, step_epochs: 2}
  trainer: {max_epochs: 3, accelerator: cpu, devices: 1, strategy: auto, log_every_n_steps: 5, num_sanity_val_steps: 0}
  checkpoint: {every_n_epochs: 1, save_top_k: 1}
# The `simulated` stand-in's error model (training.mono.simulated.SimulatedErrors; used when --mono is plain `simulated`):
# a smooth log-scale field and per-object pushes of 0.15 (log std), so that GA alone errs as much as the paper's
# GA-only rows (iAbsRel 0.10 on VOID, 0.13 on TartanAir with DPT-Hybrid); the default 0.08 gives about 0.08.
stand_in_errors: {scale_field: 0.15, object_push: 0.15}
allan_minutes: 30                     # a still recording of the test sequence's IMU preset, for the Allan fit
figures: 3                            # frames drawn per test set
temporal_ga: kalman:0.05              # the training condition evaluated again with causal temporal GA (demo.temporal)
