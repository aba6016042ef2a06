# Kingston with motion constraints and no use of the reference (it only scores the result):
# static coarse alignment (levelling + gyrocompassing on the 528 s static start), GNSS position
# and velocity with χ² gating (keeps out the stretches the data's source filled by interpolation,
# up to 79 m wrong with a small std), NHC, ZUPT and ZARU driven by the self-configuring static
# detector (no preset: thresholds from imu_model and the data's own rest), a height
# constraint during GNSS loss, and the OBD-II speed with an odometer scale-factor state.
name: kingston-constraints
gps_week: 1485
data:
  imu:
    format: text
    path: ${NAVFUSE_DATA}/kingston2008-navinst/imu_10hz.txt
    rate_hz: 10
    time_column: 0
    gyro_columns: [1, 2, 3]
    accel_columns: [4, 5, 6]
    gyro_unit: rad_per_s
    accel_unit: m_per_s2
    axes: rfu               # x right, y forward, z up (see the data's SOURCE.md)
  gnss:
    format: text
    path: ${NAVFUSE_DATA}/kingston2008-navinst/gnss_bestgps_1hz.txt
    time_column: 0
    lat_column: 1
    lon_column: 2
    height_column: 3
    height: msl
    undulation_m: -34.10    # h_ellipsoid = h_msl + N (SOURCE.md: median BGP h − INSPVA h = +34.10 m)
    pos_std_columns: [4, 5, 6]
    vel_columns: [7, 8, 9]
    vel_frame: enu
  speed:
    format: text
    path: ${NAVFUSE_DATA}/kingston2008-navinst/odo_obd2_1hz.txt
    time_column: 0
    speed_column: 1
  reference:
    format: text
    path: ${NAVFUSE_DATA}/kingston2008-navinst/truth_inspva_1hz.txt
    time_column: 0
    lat_column: 1
    lon_column: 2
    height_column: 3
    vel_columns: [4, 5, 6]
    vel_frame: enu
    rpy_columns: [7, 8, 9]
    yaw_convention: azimuth_0_360
time:
  start_s: 152143.09
imu_model:
  position_method: quaternion
  estimate_biases: true
  estimate_scale_factors: true
  arw_deg_per_sqrt_h: [0.15, 0.15, 0.15]
  vrw_m_per_s_per_sqrt_h: [0.12, 0.12, 0.12]
  gyro_bias_std_deg_per_h: [1.0, 1.0, 1.0]
  accel_bias_std_mgal: [1000.0, 1000.0, 1000.0]
  gyro_scale_std_ppm: [300.0, 300.0, 300.0]
  accel_scale_std_ppm: [300.0, 300.0, 300.0]
  corr_time_h: 1.0
initial:
  mode: coarse_alignment
  alignment:
    static_window_s: 300
    heading: auto
  std:
    position_ned_m: [5.0, 5.0, 10.0]
    velocity_ned_mps: [0.1, 0.1, 0.1]
    attitude_rpy_deg: [0.1, 0.1, 3.0]
measurements:
  - gnss_position:
      lever_arm_m: [0.0, 0.0, 0.0]
      gate_probability: 0.9999
  - gnss_velocity:
      lever_arm_m: [0.0, 0.0, 0.0]
      std_mps: [0.3, 0.3, 0.3]
      gate_probability: 0.9999
  - nhc:
      # The IMU-to-vehicle pitch and yaw misalignment is unknown here (0.5° of pitch at 10 m/s
      # is 0.09 m/s of vertical velocity): it is estimated (state block nhc_mount).
      std_mps: [0.1, 0.3]
      estimate_mount: true
      mount_std_deg: 2.0
      # Where the rear axle is relative to the IMU is not given (SOURCE.md): the lever arm
      # stays 0 with an honest 1σ (about the IMU being anywhere within a metre along the car),
      # which loosens the constraint in proportion to the turn rate (ω × δl).
      lever_arm_std_m: [1.0, 0.3, 0.3]
      interval_s: 0.1
      min_speed_mps: 0.5
  - zupt:
      std_mps: 0.02
  - zaru:
      std_deg_per_s: 0.03   # the y gyro's noise at 10 Hz is 0.022 deg/s
  - height:
      std_m: 0.5
      grade_std: 0.05        # downtown Kingston is not flat: the hold loosens with the distance
  - odometer:
      std_mps: 0.2
      # The OBD-II logger's 1 Hz samples carry no time of measurement inside their second:
      # uniform over the 1 s interval, 1σ = 1/√12 ≈ 0.3 s (the σ grows with the acceleration).
      time_tag_std_s: 0.3
      estimate_scale: true
      gate_probability: 0.9999
output:
  dir: ../../out/kingston-constraints
  every_n_epochs: 1
