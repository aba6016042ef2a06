# rtklibexplorer drive 0708 with an untuned starting point (issue 17): the same data, alignment
# and constraints as constraints.yaml, but
# the noise measured at rest and the source's bias figures instead of the figures tuned on
# this drive (accelerometer bias 0.5 m/s², GNSS std × 3), and the measurement noise adapted.
# Where each figure comes from (none fitted to the reference or to this drive):
#   ARW [3.8, 14.2, 0.6] deg/sqrt(h), VRW [0.5, 0.6, 0.9] m/s/sqrt(h): the engine vibration
#     measured on the first 30 s at rest (std × sqrt(dt)), what any user can measure without a
#     reference (a datasheet's 0.3 deg/sqrt(h) makes the self-configuring static detector see
#     the vibrating start as moving, and the IMU noise is not adapted in this version);
#   gyro bias 0.2 deg/s (720 deg/h) and accelerometer bias 0.2 m/s² (20000 mGal): the source's
#     own configuration (datasheet-level initial biases);
#   GNSS std: the file's (RTKLIB, without the hand-set × 3), χ² gate, IGG-III (k0 = 2, k1 = 6) and
#     a Sage-Husa R scale in 0.01-100 (the run warns that the position scale sits at the upper
#     bound 100 at 47 % of its updates: the std of RTKLIB's solutions understate their error
#     more than 10× at times; bounds [0.01, 1000] give the same mean outage drift, 5.62 m against
#     5.61 m, and a max of 8.86 m against 10.02 m); NHC, ZUPT, ZARU, height: as constraints.yaml, not adapted
#     (adapting them too gave a mean outage drift of 11.1 m: their errors are vibration, not
#     white, and a smaller R there makes the filter overconfident inside the outages).
# Run: navfuse run scenarios/rtklib-drive0708/adaptive.yaml --gnss-outages 126.5,90,30
name: rtklib-drive0708-adaptive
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
  arw_deg_per_sqrt_h: [3.8, 14.2, 0.6]
  vrw_m_per_s_per_sqrt_h: [0.5, 0.6, 0.9]
  gyro_bias_std_deg_per_h: [720.0, 720.0, 720.0]
  accel_bias_std_mgal: [20000.0, 20000.0, 20000.0]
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
      gate_probability: 0.99999
      gate_reacquire_after: 8
    robust: { method: igg3, k0: 2.0, k1: 6.0 }
    adaptive: { method: sage_husa, forgetting: 0.98, bounds: [0.01, 100] }
  - gnss_velocity:
      lever_arm_m: [0.0, -0.05, 0.0]
      gate_probability: 0.99999
      gate_reacquire_after: 8
    robust: { method: igg3, k0: 2.0, k1: 6.0 }
    adaptive: { method: sage_husa, forgetting: 0.98, bounds: [0.01, 100] }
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
  dir: ../../out/rtklib-adaptive
