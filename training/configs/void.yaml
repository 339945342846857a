# SML training on VOID with the paper's settings (Wofk et al., ICRA 2023, §IV; docs/design.md §5).
#   visynth train --config training/configs/void.yaml
# Fine-tuning a TartanAir model (the paper's best VOID result): set model.init_checkpoint to its checkpoint.
seed: 0
data:
  train: {kind: void, root: /data/void_release, density: 150, split: train}   # VOID's own XIVO sparse depth
  val: {kind: void, root: /data/void_release, density: 150, split: test}
  # The paper ran DPT-Hybrid; DPT-Hybrid: {name: hf, options: {folder: models/dpt-hybrid-midas}}.
  mono: {name: midas_small, options: {weights: models/midas_v21_small_256.pt, device: cuda}}
  cache_dir: runs/cache
  cache_size: null
  store_rgb: false
  valid_range: [0.2, 5.0]     # VOID / KBNet protocol
  train_size: [384, 384]
  augment: true
  batch_size: 32              # per GPU: 8 GPUs x 32 = 256
  num_workers: 8
model:
  inputs: [ga_depth, scaffolding]
  shift_head: false
  depth_range: [0.1, 8.0]     # VOID prediction clamp
  encoder_weights: models/tf_efficientnet_lite3_imagenet.pth
  init_checkpoint: null       # e.g. runs/tartanair/checkpoints/sml-epoch=019-....ckpt
optim:
  lr: 3.0e-4
  betas: [0.9, 0.999]
  weight_decay: 1.0e-3
  step_epochs: 8              # halve the learning rate every 8 epochs
  gamma: 0.5
  gradient_weight: 0.5
  gradient_scales: 3
trainer:
  out_dir: runs/void_150
  max_epochs: 20
  accelerator: auto
  devices: auto
  num_nodes: 1
  strategy: ddp
  precision: auto
  log_every_n_steps: 50
  progress_bar: true
checkpoint:
  every_n_epochs: 1
  save_top_k: 1
  monitor: null
  save_last: false
