# EuRoC MAV dataset, VI-Sensor IMU (Analog Devices ADIS16448), 200 Hz.
# Source: the dataset's own mav0/imu0/sensor.yaml (Burri et al., "The EuRoC micro aerial vehicle
# datasets", IJRR 2016), the values Kalibr / OpenVINS / VINS use for EuRoC (docs/design.md §5).
accelerometer_noise_density: 2.0000e-3   # [ m / s^2 / sqrt(Hz) ]   ( accel "white noise" )
accelerometer_random_walk: 3.0000e-3     # [ m / s^3 / sqrt(Hz) ]   ( accel bias diffusion )
gyroscope_noise_density: 1.6968e-04      # [ rad / s / sqrt(Hz) ]   ( gyro "white noise" )
gyroscope_random_walk: 1.9393e-05        # [ rad / s^2 / sqrt(Hz) ] ( gyro bias diffusion )
update_rate: 200.0                       # Hz
rostopic: /imu0
visynth:
  source: "EuRoC MAV mav0/imu0/sensor.yaml (ADIS16448)"
