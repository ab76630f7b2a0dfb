# gyro_loop ftr: 1000 s of physical time at 300 K, from the Allan deviation
# of the 'imu' stream (gyro_characterize). z axis only; no accelerometer (its values: the
# stated variance 1e+06 (m/s^2)^2 of 'imu' at update_rate).
rostopic: /imu
update_rate: 100
gyroscope_noise_density: 2.6516e-05      # rad/s/sqrt(Hz): the ARW
gyroscope_random_walk: 0.0011469      # rad/s^2/sqrt(Hz)
accelerometer_noise_density: 100   # m/s^2/sqrt(Hz): not measured
accelerometer_random_walk: 100     # not measured
