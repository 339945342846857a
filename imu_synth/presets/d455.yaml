# Intel RealSense D455 (Bosch BMI055 IMU), 400 Hz, as OpenVINS uses it.
# Source: OpenVINS config/rs_d455/kalibr_imu_chain.yaml (rpng/open_vins): Allan-deviation values from
# the rpng ar_table_dataset, white noise inflated x2 and bias random walk x10 "to account for unmodelled
# effects" (docs/design.md §5).
accelerometer_noise_density: 2.07649e-3  # [ m / s^2 / sqrt(Hz) ]   ( accel "white noise" )
accelerometer_random_walk: 4.1328e-4     # [ m / s^3 / sqrt(Hz) ]   ( accel bias diffusion )
gyroscope_noise_density: 2.0544e-4       # [ rad / s / sqrt(Hz) ]   ( gyro "white noise" )
gyroscope_random_walk: 1.1106e-5         # [ rad / s^2 / sqrt(Hz) ] ( gyro bias diffusion )
update_rate: 400.0                       # Hz
rostopic: /d455/imu
visynth:
  source: "OpenVINS config/rs_d455/kalibr_imu_chain.yaml (BMI055; Allan values x2 white, x10 random walk)"
