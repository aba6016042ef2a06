# Kingston with an untuned starting point: datasheet-level noise plus adaptation (issue 17).
# Same data, alignment and constraints as constraints.yaml; the reference only scores the result.
# Where each figure comes from (none fitted to the reference):
#   ARW 0.15 deg/sqrt(h): HG1700-AG58 datasheet 0.125-0.3 deg/sqrt(h) (SOURCE.md measures 0.13 on
#     the static start); VRW 0.12 m/s/sqrt(h): HG1700 class, with margin for the 10 Hz resampling;
#   gyro bias 1 deg/h and accelerometer bias 1 mg (1000 mGal): HG1700-AG58 datasheet in-run biases;
#   scale factors 300 ppm: HG1700 datasheet scale-factor stability class;
#   GNSS position std: as the receiver writes them (BESTGPSPOS, known to be pessimistic) and left
#     to the adaptation; GNSS velocity 0.1 m/s: NovAtel OEM4 velocity accuracy class (0.03 m/s RMS)
#     with margin for downtown multipath, adapted;
#   NHC 0.1/0.3 m/s, ZUPT 0.02 m/s, ZARU 0.03 deg/s (gyro y noise at 10 Hz), odometer 0.2 m/s
#     (OBD-II speed quantisation 1 km/h = 0.28 m/s): sensor-level figures, adapted where they
#     have a real noise (NHC, odometer).
# GNSS position and velocity: χ² gate, then IGG-III weights (Yang 2001, k0 = 2, k1 = 6), then a
# Sage-Husa R scale bounded to 0.1-100 × the nominal (the PSINS lower bound 0.01 lets R follow
# the time-correlated GNSS error of the 528 s static start down to 1/100 and the gate then locks
# the fixes out for 250 s once moving). The run warns that the position scale sits at this
# lower bound at 47 % of its updates: it does, by this choice.
name: kingston-adaptive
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
static_detector:
  preset: kingston_tactical
measurements:
  - gnss_position:
      lever_arm_m: [0.0, 0.0, 0.0]
      gate_probability: 0.9999
    robust: { method: igg3, k0: 2.0, k1: 6.0 }
    adaptive: { method: sage_husa, forgetting: 0.98, bounds: [0.1, 100] }
  - gnss_velocity:
      lever_arm_m: [0.0, 0.0, 0.0]
      std_mps: [0.1, 0.1, 0.1]
      gate_probability: 0.9999
    robust: { method: igg3, k0: 2.0, k1: 6.0 }
    adaptive: { method: sage_husa, forgetting: 0.98, bounds: [0.1, 100] }
  - nhc:
      # The IMU-to-vehicle pitch and yaw misalignment is unknown here (0.5° of pitch at 10 m/s
      # is 0.09 m/s of vertical velocity): it is estimated (state block nhc_mount).
      std_mps: [0.1, 0.3]
      estimate_mount: true
      mount_std_deg: 2.0
      # The rear axle's place is not given (SOURCE.md): the lever arm stays 0 with its 1σ.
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
      time_tag_std_s: 0.3    # 1 Hz OBD-II samples: a time somewhere in the second, 1/√12 s
      estimate_scale: true
      gate_probability: 0.9999
output:
  dir: ../../out/kingston-adaptive
  every_n_epochs: 1
