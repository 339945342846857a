# `visynth demo` full profile: the whole loop in under 20 minutes on 2 CPU cores (quiet machine).
# `data` and `blender` are `visynth dataset build` configs (the demo writes them, with its --seed, to
# DIR/configs/ and builds them; re-running resumes). Sequences are rendered, tracked and run through the VIO at
# the sensor's resolution and rate, the D435i's (640 x 480 at 30 fps, 63.8 deg horizontal field of view), and
# every 4th frame is kept for training and evaluation (VOID keeps 7-8 a second). The SML runs at the network
# size `train.data.train_size` names; metrics are computed at 640 x 480 with its prediction upsampled.
data:
  seed: 0
  frames: 90                          # 3 s at 30 fps: the VIO's first second is its warm-up
  fps: 30.0
  width: 640
  height: 480
  quality: fast
  attempts: 2
  keep_every: 4
  skip_frames: 15                     # the VIO's first 0.5 s (xivo reports a track at 5 frames) is tracked, not scored
  splits: {train: 0.5, test: 0.5}     # by scene: test scenes are never seen in training (9 train, 9 test)
  generate: {}
  camera: {hfov_deg: [63.8, 63.8]}
  families:
    # 9 held-out scenes, not 3: held-out scenes differ by 6-10 points (sd of their changes), seeds by under 1, and
    # on 9 new scenes 21 training scenes gained no more than 9 (docs/demo.md, "On more held-out scenes"); the
    # mix's one stand-in run per frame (training.cache) paid for the last 3
    - {family: indoor, scenes: 18, trajectories: [handheld], renderers: [mujoco], imu: [d435i]}
blender:                              # renderer shift: new scenes (another root seed), Cycles at low samples
  seed_offset: 1000
  frames: 4
  fps: 30.0
  width: 640
  height: 480
  quality: fast
  attempts: 2
  splits: {test: 1.0}
  generate: {samples: 8}
  camera: {hfov_deg: [63.8, 63.8]}
  families:
    # 3 scenes, not 1: on another CPU one scene's 4 frames rendered otherwise and moved the change by 11 points
    # (docs/demo.md, "On another machine")
    - {family: indoor, scenes: 3, trajectories: [handheld], renderers: [blender], imu: [d435i]}
sparse:                               # the trackers' own settings at 640 x 480
  vins: {pattern: vins, points: 150, source: gt}
  xivo: {pattern: xivo, points: 150, source: vio}    # XIVO-style corners, depth from the VIO (VOID's recipe)
  vio: {pattern: vins, points: 150, source: vio}     # VINS tracks, depth from the VIO
train_on: [vins, xivo, vio]           # the training mix: one source drawn per sample (data.train.sparse)
train_seeds: 3                        # the demo's seed and the next two; the headline is their mean +- sd
train:                                # a `visynth train` config without data.train / data.mono (the demo adds them)
  # scene_scale: each sample's room drawn 0.5-2x as large, so the SML learns no prior on 9 rooms' own depths (one
  # seed of /tmp/df19 tripled GA's error on a held-out close-up without it; docs/results/2026-12-25-scene-scale.md)
  data: {train_size: [96, 128], cache_size: [96, 128], augment: true, batch_size: 4, num_workers: 0, valid_range: [0.2, 50.0], robust: {keep: [0.3, 1.0], noise: 0.01, outliers: 0.01}, scene_scale: [0.5, 2.0]}
  model: {inputs: [ga_depth, scaffolding], depth_range: [0.1, 80.0], encoder_weights: null, scale_base: scaffolding, scaffold_reach: 0.5, scaffold_neighbours: 5}
  optim: {lr: 1.0e-3, schedule: onecycle}
  trainer: {max_steps: 300, max_epochs: 1000, accelerator: cpu, devices: 1, strategy: auto, log_every_n_steps: 5, num_sanity_val_steps: 0}
  checkpoint: {every_n_epochs: 1, save_top_k: 1, save_weights_only: true}   # a killed training starts afresh
# The `simulated` stand-in's error model (training.mono.simulated.SimulatedErrors; used when --mono is plain `simulated`):
# a smooth log-scale field and per-object pushes of 0.15 (log std), so that GA alone errs as much as the paper's
# GA-only rows (iAbsRel 0.10 on VOID, 0.13 on TartanAir with DPT-Hybrid); the default 0.08 gives about 0.08.
stand_in_errors: {scale_field: 0.15, object_push: 0.15}
allan_minutes: 30                     # a still recording of the test sequence's IMU preset, for the Allan fit
figures: 3                            # frames drawn per test set
temporal_ga: window:10                # the VIO shift evaluated again with causal temporal GA over 10 frames (demo.temporal)
