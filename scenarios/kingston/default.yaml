# The default navfuse run on the Kingston drive (`cargo run --release`): the best configuration
# of the foundation features — GNSS position and velocity with χ² innovation gating (which keeps
# out the stretches the data's source filled by interpolation, up to 79 m wrong with a small std),
# the IMU error model of the KF-GINS baseline, initial state from the SPAN reference.
# Motion constraints and alignment without the reference: see constraints.yaml.
name: kingston-default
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
  mode: given
  position_lat_lon_deg_h_m: [44.2324907396, -76.4664920036, 39.9407]
  velocity_ned_mps: [-0.00186, 0.00294, -0.00015]
  attitude_rpy_deg: [-0.226226, -0.320468, 199.718397]
  std:
    position_ned_m: [1.0, 1.0, 2.0]
    velocity_ned_mps: [0.05, 0.05, 0.05]
    attitude_rpy_deg: [0.1, 0.1, 0.5]
measurements:
  - gnss_position:
      lever_arm_m: [0.0, 0.0, 0.0]
      gate_probability: 0.9999
  - gnss_velocity:
      lever_arm_m: [0.0, 0.0, 0.0]
      std_mps: [0.3, 0.3, 0.3]
      gate_probability: 0.9999
output:
  dir: ../../out/kingston-default
  every_n_epochs: 1
