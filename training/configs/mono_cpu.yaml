# train-mono on the CPU: a small encoder at 128x160 on a small visynth dataset (docs/mono.md).
#   visynth dataset build --config DATASET.yaml --out runs/mono_small   (train / test split by scene)
#   OMP_NUM_THREADS=1 visynth train-mono --config training/configs/mono_cpu.yaml   (one thread: faster on a busy CPU)
seed: 0
data:
  sources:
    - {kind: visynth, root: runs/mono_small, split: train, weight: 1.0}
  val: {kind: visynth, root: runs/mono_small, split: test}
  cache_dir: runs/cache
  valid_range: [0.1, 80.0]
  train_size: [128, 160]
  batch_size: 8
  num_workers: 0
  augment: {scale: [1.0, 1.25]}
model:
  encoder: mobilenetv3_small_100   # any timm model with stride-4..32 features; tf_efficientnet_lite3 = MiDaS-small
  features: 32
loss: {alignment: ls}
optim: {lr: 1.0e-3, step_epochs: 4, gamma: 0.5}
trainer:
  out_dir: runs/mono_cpu
  max_epochs: 6
  max_time: "00:00:27:00"   # the acceptance run: at most 30 minutes in all
  log_every_n_steps: 10
  num_sanity_val_steps: 0
checkpoint: {every_n_epochs: 1, save_last: true}
