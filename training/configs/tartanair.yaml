# SML training on TartanAir with the paper's settings (Wofk et al., ICRA 2023, §IV "Setup"; docs/design.md §5).
#   visynth train --config training/configs/tartanair.yaml            (relative paths: from the working directory)
# Multi-GPU: devices: auto uses every GPU of the node; multi-node: set num_nodes and start one process per GPU
# with SLURM (srun) or torchrun, which Lightning's DDP reads. Build the cache first on big data:
#   visynth train --config ... --precompute-only
seed: 0
data:
  # The paper: a 70 % / 30 % split of the TartanAir sequences (Easy and Hard); metrics on 690 test samples.
  # Put the two halves under these roots, or point both at one root and list `sequences:` for each.
  train: {kind: tartanair, root: /data/tartanair/train, sparse: "vins:150:gt"}   # VINS-Mono tracker, GT depth
  val: {kind: tartanair, root: /data/tartanair/test, sparse: "vins:150:gt", max_frames: 690}
  # The paper ran DPT-Hybrid (or MiDaS v2.0); here MiDaS v2.1 small from its official weights file.
  # DPT-Hybrid: {name: hf, options: {folder: models/dpt-hybrid-midas}} (needs `pip install transformers`).
  mono: {name: midas_small, options: {weights: models/midas_v21_small_256.pt, device: cuda}}
  cache_dir: runs/cache
  cache_size: null            # cache at the native 640 x 480
  store_rgb: false            # only the gradients / grayscale / rgb input ablations need it
  valid_range: [0.2, 50.0]    # metres: sparse points and ground truth (paper, TartanAir)
  train_size: [384, 384]      # resized and cropped to 384 x 384
  augment: true               # random crops + horizontal flips
  batch_size: 32              # per GPU: 8 GPUs x 32 = the paper's 256
  num_workers: 8
model:
  inputs: [ga_depth, scaffolding]
  shift_head: false
  depth_range: [0.1, 80.0]    # prediction clamp after GA and after the SML (paper, TartanAir)
  encoder_weights: models/tf_efficientnet_lite3_imagenet.pth   # ImageNet init of the encoder; null = random
  init_checkpoint: null
optim:
  lr: 5.0e-4
  betas: [0.9, 0.999]
  weight_decay: 1.0e-3
  step_epochs: 5              # StepLR: halve the learning rate every 5 epochs
  gamma: 0.5
  gradient_weight: 0.5        # L1 + 0.5 x multiscale gradient matching
  gradient_scales: 3
trainer:
  out_dir: runs/tartanair
  max_epochs: 20
  accelerator: auto
  devices: auto
  num_nodes: 1
  strategy: ddp
  precision: auto             # 16-mixed on a GPU, 32-true on the CPU
  log_every_n_steps: 50
  progress_bar: true
checkpoint:
  every_n_epochs: 1
  save_top_k: 1               # the newest checkpoint (resume from it with --resume)
  monitor: null
  save_last: false
