# `visynth study transfer` at its small size (2 CPU cores, its 12 trainings two at a time, once the data is built):
#   visynth dataset build --config eval/configs/transfer_small_data.yaml --out runs/transfer-small-data
#   visynth study transfer --config eval/configs/transfer_small.yaml
# One SML per training source (three sparse sources and their mix), 3 training seeds each, every one evaluated
# on each source's held-out scenes. Sensor 640 x 480; the network at 96 x 128. Paths are taken from the working
# directory. Scale it up by pointing `domains` at a larger dataset and raising `training`.
out: runs/transfer-small
mono: "simulated:0:scale_field=0.15,object_push=0.15"   # the stand-in at 0.15, as the demo (GA iAbsRel ~0.13)
domains:
  - {name: vins-gt, dataset: "visynth:runs/transfer-small-data", sparse: vins_150_gt, train_split: train, eval_split: test}
  - {name: xivo-vio, dataset: "visynth:runs/transfer-small-data", sparse: xivo_150_vio, train_split: train, eval_split: test}
  - {name: vins-vio, dataset: "visynth:runs/transfer-small-data", sparse: vins_150_vio, train_split: train, eval_split: test}
mixes:
  - {name: mix, of: [vins-gt, xivo-vio, vins-vio]}
train_on: [vins-gt, xivo-vio, vins-vio, mix]
seeds: [0, 1, 2]
training:
  data:
    cache_size: [96, 128]             # the network's size: GA and scaffolding at 640 x 480, then resized
    train_size: [96, 128]
    augment: true
    batch_size: 4
    num_workers: 0
    valid_range: [0.2, 50.0]
    robust: {keep: [0.3, 1.0], noise: 0.01, outliers: 0.01}
    scene_scale: [0.5, 2.0]           # each sample's room drawn 0.5-2x as large, as the demo's (data.scene_scale)
  model: {inputs: [ga_depth, scaffolding], depth_range: [0.1, 80.0], encoder_weights: null, scale_base: scaffolding, scaffold_reach: 0.5, scaffold_neighbours: 5}   # the demo's
  optim: {lr: 1.0e-3, schedule: onecycle}   # the demo's training: 300 one-cycle steps of 4 samples
  trainer: {max_steps: 300, max_epochs: 1000, accelerator: cpu, devices: 1, strategy: auto, log_every_n_steps: 5, num_sanity_val_steps: 0}
  checkpoint: {every_n_epochs: 1, save_top_k: 1}
