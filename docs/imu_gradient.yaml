# gyro_loop gradient: 1000 s of physical time at 300 K, from the Allan deviation
# of the 'imu' stream (gyro_characterize). z axis only; no accelerometer (its values: the
# stated variance 1e+06 (m/s^2)^2 of 'imu' at update_rate).
rostopic: /imu
update_rate: 100
gyroscope_noise_density: 0.000474442      # rad/s/sqrt(Hz): the ARW
gyroscope_random_walk: 1.56545e-06      # rad/s^2/sqrt(Hz): an upper bound, the +1/2 slope is not reached
accelerometer_noise_density: 100   # m/s^2/sqrt(Hz): not measured
accelerometer_random_walk: 100     # not measured
