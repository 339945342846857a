# visynth dataset preset: TartanAir-style pretraining set (copy this file and edit it).
#   visynth dataset build --config tartanair-style.yaml --out data/tartanair-style --workers 8
# Indoor rooms and outdoor town blocks, hand-held and drone motion, 640x480 at TartanAir's intrinsics
# (fx = fy = 320), an IMU per sequence (RealSense D455 or EuRoC's ADIS16448, a seeded choice) and VINS-style
# sparse depth at 150 points from ground truth. 2 x 60 scenes x 2 motions = 240 sequences, 72 000 frames.
seed: 0                 # root seed: every scene / sequence seed derives from it
frames: 300             # per sequence (30 s at 10 Hz)
fps: 10.0
width: 640
height: 480
quality: default        # shadows and anti-aliasing
attempts: 3             # tries per sequence before it is recorded as failed
splits: {train: 0.8, val: 0.1, test: 0.1}   # by scene: a scene is in exactly one split
generate: {}            # any other `visynth generate` setting for every sequence (fx, gl, samples, clearance...)
camera:                 # drawn per sequence: pretraining covers VOID/NYUv2 (~63 deg) to TartanAir (90 deg)
  hfov_deg: [55, 95]
  realism: {read_noise: [0.0, 0.01], exposure_ev: [-0.3, 0.3]}
families:
  - family: indoor
    scenes: 60
    trajectories: [handheld, drone]
    renderers: [mujoco]
    imu: [d455, euroc]
    sparse: ["vins:150:gt"]
  - family: outdoor
    scenes: 60
    trajectories: [handheld, drone]
    renderers: [mujoco]
    imu: [d455, euroc]
    sparse: ["vins:150:gt"]
