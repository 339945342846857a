# visynth dataset preset: VOID-like indoor set (copy this file and edit it).
#   visynth dataset build --config void-like.yaml --out data/void-like --workers 8
# Indoor rooms filmed hand-held at 640x480 and 30 Hz with a D435i IMU, like VOID; XIVO-style sparse depth
# (FAST corners on texture, converged tracks only) at VOID's three densities 150 / 500 / 1500 in every
# sequence, its depth from the VIO (its landmarks, and the other tracks triangulated from its own poses:
# VOID's recipe). Every frame is rendered, tracked and run through the VIO; training and evaluation keep
# every 4th (7.5 of 30 a second, as VOID keeps about 7-8). 56 scenes split 48 / 8 like VOID's train / test;
# 56 sequences, 33 600 frames rendered, 8 400 kept.
seed: 0
frames: 600             # per sequence (20 s at 30 Hz)
fps: 30.0
width: 640
height: 480
quality: default
attempts: 3
keep_every: 4           # frames kept for training and evaluation: every 4th
splits: {train: 0.86, test: 0.14}   # 56 scenes -> 48 train, 8 test
generate: {}
camera:                 # the D435i's colour camera: fx ~ 514 px at 640 px, a 63.8 deg horizontal field of view
  hfov_deg: [63.8, 63.8]
  realism: {read_noise: [0.0, 0.008]}
families:
  - family: indoor
    scenes: 56
    trajectories: [handheld]
    renderers: [mujoco]
    imu: [d435i]
    sparse: ["xivo:150:vio", "xivo:500:vio", "xivo:1500:vio"]
