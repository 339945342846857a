# mono_cpu.yaml's recipe, unchanged, on the primitive rooms (mono_dataset_basic.yaml): only the data and the
# output folder differ (tests/test_training_mono_train.py holds that). docs/mono.md, "The same recipe on the
# primitive rooms".
#   visynth dataset build --config training/configs/mono_dataset_basic.yaml --out runs/mono_basic --workers 2
#   OMP_NUM_THREADS=1 visynth train-mono --config training/configs/mono_cpu_basic.yaml
seed: 0
data:
  sources:
    - {kind: visynth, root: runs/mono_basic, split: train, weight: 1.0}
  val: {kind: visynth, root: runs/mono_basic, split: test}
  cache_dir: runs/cache
  valid_range: [0.1, 80.0]
  train_size: [128, 160]
  samples_per_epoch: 2400   # one validation every 300 steps
  batch_size: 8
  num_workers: 0            # the loader costs ~10 ms a sample beside a ~45 ms step; a worker only competes for the 2 cores
  in_memory: true           # the decoded cache (~330 MB) stays in memory
  augment: {scale: [1.0, 1.25]}
model:
  encoder: mobilenetv3_small_100   # any timm model with stride-4..32 features; tf_efficientnet_lite3 = MiDaS-small
  features: 32
loss: {alignment: trimmed}   # per-image median / MAD: every image weighs the same, as AbsRel does (ls plateaus at the baseline)
optim: {lr: 2.0e-3, schedule: onecycle, warmup: 0.1}   # warm up over 260 steps, cosine down to ~0 at step 2600
trainer:
  out_dir: runs/mono_cpu_basic
  max_epochs: -1
  max_steps: 2600
  max_time: "00:00:27:00"   # the acceptance run is at most 30 minutes in all: this stops it if the 2600 steps take longer
  log_every_n_steps: 20
  num_sanity_val_steps: 0
  accelerator: cpu
checkpoint: {every_n_epochs: 1, save_last: true}
