# rtklibexplorer drive 0708 (MEMS IMU at 100 Hz on a vibrating roof mount, RTK GNSS at 4 Hz)
# with motion constraints: NHC, ZUPT and ZARU from the static detector, height during GNSS loss;
# `initial.mode: auto` (levelling on the static start and heading from the GNSS velocity once
# moving) and the self-configuring static detector (no preset). The RTK solution is also the reference
# (there is no independent one), so scores only mean something inside GNSS outages, e.g.
# `navfuse run scenarios/rtklib-drive0708/constraints.yaml --gnss-outages 126.5,90,30`.
name: rtklib-drive0708-constraints
gps_week: 2374
data:
  imu:
    format: text
    path: ${NAVFUSE_DATA}/rtklibexplorer-drive0708/imu_gpst_100hz.txt
    rate_hz: 100
    time_offset_s: -0.075        # SOURCE.md: best agreement of GNSS course rate and gyro z
    time_column: 0
    accel_columns: [1, 2, 3]
    gyro_columns: [4, 5, 6]
    accel_unit: m_per_s2
    gyro_unit: rad_per_s
    # Sensor x backward, y right, z up → body FRD (source's imu_misalign [180, -6.79, 185.35] deg).
    sensor_to_body:
      - [-0.98866, -0.09259, 0.11823]
      - [-0.09324, 0.99564, 0.0]
      - [-0.11772, -0.01102, -0.99299]
  gnss:
    format: text
    path: ${NAVFUSE_DATA}/rtklibexplorer-drive0708/gnss_rtk_4hz.txt
    week_column: 0
    time_column: 1
    lat_column: 2
    lon_column: 3
    height_column: 4
    quality_column: 5
    max_quality: 2
    pos_std_columns: [7, 8, 9]
    vel_columns: [10, 11, 12]
    vel_frame: enu
    vel_std_columns: [13, 14, 15]
  reference:
    format: text
    path: ${NAVFUSE_DATA}/rtklibexplorer-drive0708/gnss_rtk_4hz.txt
    week_column: 0
    time_column: 1
    lat_column: 2
    lon_column: 3
    height_column: 4
    vel_columns: [10, 11, 12]
    vel_frame: enu
imu_model:
  position_method: quaternion
  estimate_biases: true
  estimate_scale_factors: false
  # Engine vibration while parked, measured on the first 30 s (std × √dt, body axes), is modelled
  # as white noise here: the raw data is not low-pass filtered.
  arw_deg_per_sqrt_h: [3.8, 14.2, 0.6]
  vrw_m_per_s_per_sqrt_h: [0.5, 0.6, 0.9]
  gyro_bias_std_deg_per_h: [720.0, 720.0, 720.0]      # source config: 0.2 deg/s
  # The source config says 0.2 m/s²; the estimates on this drive reach 0.27 m/s² (x), so 0.5.
  accel_bias_std_mgal: [50000.0, 50000.0, 50000.0]
  corr_time_h: 1.0
initial:
  mode: auto
  alignment:
    static_window_s: 5.0
    gnss_min_speed_mps: 3.0
  std:
    position_ned_m: [0.05, 0.05, 0.1]
    velocity_ned_mps: [0.1, 0.1, 0.1]
    attitude_rpy_deg: [2.0, 2.0, 5.0]
measurements:
  - gnss_position:
      lever_arm_m: [0.0, -0.05, 0.0]      # antenna 5 cm left of the IMU (source's offsets)
      std_scale: 3.0                      # the file's 1 cm std is a floor set by its author
      gate_probability: 0.99999
      gate_reacquire_after: 8
  - gnss_velocity:
      lever_arm_m: [0.0, -0.05, 0.0]
      gate_probability: 0.99999
      gate_reacquire_after: 8
  - nhc:
      std_mps: [0.05, 0.5]
      estimate_mount: true
      min_speed_mps: 1.0
  - zupt:
      std_mps: 0.05
  - zaru:
      std_deg_per_s: 1.0     # the vibration makes the instantaneous rate noisy at rest
  - height:
      std_m: 0.3
      grade_std: 0.05        # the first half of the drive climbs a hill
output:
  dir: ../../out/rtklib-constraints
