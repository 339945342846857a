# The data of `visynth study transfer`'s small size (eval/configs/transfer_small.yaml): VOID-like indoor
# sequences at the sensor's resolution and rate (640 x 480, 30 fps, the D435i's IMU and field of view), every
# frame rendered, tracked and run through the VIO, every 4th kept (VOID keeps 7-8 a second) after the VIO's first
# 0.5 s. 12 scenes of 3 s, split 9 / 3 by scene (the full demo's data until it held out 6 of 15); three sparse
# sets in each sequence:
#   vins_150_gt    VINS-Mono's tracker, ground-truth depth (the paper's TartanAir proxy: spread points)
#   xivo_150_vio   XIVO-style FAST corners, depth from the VIO's poses and landmarks (VOID's recipe: clustered)
#   vins_150_vio   VINS-Mono's tracker, depth from the VIO
#   visynth dataset build --config eval/configs/transfer_small_data.yaml --out runs/transfer-small-data
seed: 0
frames: 90
fps: 30.0
width: 640
height: 480
quality: fast
attempts: 2
keep_every: 4
skip_frames: 15
splits: {train: 0.75, test: 0.25}
generate: {}
camera:
  hfov_deg: [63.8, 63.8]
families:
  - family: indoor
    scenes: 12
    trajectories: [handheld]
    renderers: [mujoco]
    imu: [d435i]
    sparse: ["vins:150:gt", "xivo:150:vio", "vins:150:vio"]
