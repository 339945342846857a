# mono_sml_learned.yaml on the primitive rooms (mono_dataset_basic.yaml, with the network of mono_cpu_basic.yaml):
# only the data, the weights and the output folder differ (tests/test_training_mono_train.py holds that).
#   visynth train --config training/configs/mono_sml_learned_basic.yaml
seed: 0
data:
  train: {kind: visynth, root: runs/mono_basic, split: train, sparse: vins_150_gt}
  mono: {name: visynth, options: {weights: runs/mono_cpu_basic/checkpoints/last.ckpt}}
  cache_dir: runs/cache
  valid_range: [0.1, 80.0]
  train_size: [96, 128]
  augment: true
  batch_size: 8
  num_workers: 0
model:
  inputs: [ga_depth, scaffolding]
  depth_range: [0.1, 80.0]
optim:
  lr: 1.0e-3
  schedule: onecycle
  warmup: 0.1
trainer:
  out_dir: runs/sml_learned_basic
  max_epochs: -1
  max_steps: 400
  max_time: "00:00:26:00"   # a safety stop; the budget is the 400 steps (3200 samples), the same for both
  accelerator: cpu
  devices: 1
  log_every_n_steps: 20
  num_sanity_val_steps: 0
checkpoint: {every_n_epochs: 1, save_last: true}
