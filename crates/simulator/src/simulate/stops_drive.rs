//! Stop-and-go drives for the static detector: a static start, then stops after braking of
//! different firmness (2–8 s from 8–15 m/s, i.e. 1–5 m/s²), rest periods of 12–40 s, starts of
//! 0.6–1.5 m/s², turns between the stops, and the body vibration of a real car (idle shake at
//! rest, road vibration while driving), so that a smooth cruise is not rest for the IMU.

use super::imu_model::ImuGrade;
use super::test_drives::TestDrive;
use super::trajectory::Segment;
use super::vibration::VibrationConfig;
use super::SimulationConfig;

/// One stop of [`stop_and_go_drive`]: the speed before it, the braking time and the time at
/// rest, then the acceleration of the start.
const STOPS: [(f64, f64, f64, f64); 8] = [
    // (speed m/s, brake s, rest s, start accel m/s²)
    (12.0, 6.0, 20.0, 1.0),
    (15.0, 3.0, 30.0, 1.5),
    (8.0, 8.0, 15.0, 0.6),
    (10.0, 2.0, 25.0, 1.2),
    (14.0, 5.0, 40.0, 0.8),
    (9.0, 4.0, 12.0, 1.0),
    (13.0, 7.0, 20.0, 0.7),
    (11.0, 3.5, 30.0, 1.5),
];

/// The driving between two stops of a stop-and-go drive: a turn (alternating ±3 °/s), then a
/// cruise, after the start's acceleration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StopAndGoLegs {
    /// Duration of the turn (s).
    pub turn_s: f64,
    /// Duration of the cruise after it (s).
    pub cruise_s: f64,
}

impl Default for StopAndGoLegs {
    /// A 20 s turn and a 40 s cruise (the ≈ 870 s drive of [`stop_and_go_drive`]).
    fn default() -> Self {
        Self { turn_s: 20.0, cruise_s: 40.0 }
    }
}

/// A stop-and-go drive (≈ 870 s) for the given IMU grade and rate: a 60 s static start, the
/// eight stops of `STOPS` with 60 s of driving (a turn and a cruise) between them, GNSS at 1 Hz
/// (0.3/0.3/0.6 m), vibration 0.03/0.02 m/s RMS lateral/vertical while driving and
/// 0.5 mm/s at rest (2–12 Hz).
pub fn stop_and_go_drive(grade: ImuGrade, rate_hz: f64, seed: u64) -> SimulationConfig {
    stop_and_go_drive_with_legs(grade, rate_hz, seed, StopAndGoLegs::default())
}

/// [`stop_and_go_drive`] with other turns and cruises between the stops: the same static
/// start, stops, braking, rests and starts (shorter legs make a cheaper test drive with the
/// same events).
///
/// ```
/// use simulator::simulate::imu_model::ImuGrade;
/// use simulator::simulate::stops_drive::{stop_and_go_drive, stop_and_go_drive_with_legs, StopAndGoLegs};
/// let full = stop_and_go_drive(ImuGrade::Mems, 100.0, 1).duration_s().unwrap();
/// let legs = StopAndGoLegs { turn_s: 10.0, cruise_s: 10.0 };
/// let short = stop_and_go_drive_with_legs(ImuGrade::Mems, 100.0, 1, legs).duration_s().unwrap();
/// assert!((full - short - 8.0 * 40.0).abs() < 1e-6);
/// ```
pub fn stop_and_go_drive_with_legs(
    grade: ImuGrade,
    rate_hz: f64,
    seed: u64,
    legs: StopAndGoLegs,
) -> SimulationConfig {
    let mut segments = vec![Segment::Static { duration_s: 60.0 }];
    for (k, &(speed, brake, rest, accel)) in STOPS.iter().enumerate() {
        let t_acc = speed / accel;
        segments.push(Segment::Accelerate { duration_s: t_acc, accel_mps2: accel });
        let turn = if k % 2 == 0 { 3.0 } else { -3.0 };
        segments.push(Segment::Turn { duration_s: legs.turn_s, yaw_rate_deg_per_s: turn });
        segments.push(Segment::Cruise { duration_s: legs.cruise_s });
        segments.push(Segment::Stop { duration_s: brake + rest, brake_s: Some(brake) });
    }
    let mut cfg = TestDrive::new(format!("sim-stop-and-go-{grade:?}").to_lowercase(), seed, segments)
        .imu(grade, rate_hz)
        .lever_arm_m([0.0; 3])
        .build();
    cfg.vibration = Some(VibrationConfig {
        moving_lateral_vertical_rms_mps: [0.03, 0.02],
        rest_rms_mps: 0.0005,
        band_hz: [2.0, 12.0],
    });
    cfg
}

/// The times (s from the start of the trajectory) at which the vehicle starts to move again
/// after each rest of a drive's segments (the first `Accelerate` after a `Static`/`Stop`).
pub fn motion_starts_s(segments: &[Segment]) -> Vec<f64> {
    let mut t = 0.0;
    let mut at_rest = false;
    let mut out = Vec::new();
    for s in segments {
        match s {
            Segment::Static { duration_s } | Segment::Stop { duration_s, .. } => {
                at_rest = true;
                t += duration_s;
            }
            Segment::Accelerate { duration_s, .. } => {
                if at_rest {
                    out.push(t);
                }
                at_rest = false;
                t += duration_s;
            }
            Segment::Cruise { duration_s }
            | Segment::Turn { duration_s, .. }
            | Segment::Climb { duration_s, .. } => {
                t += duration_s;
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use ins_models::kinematics::Trajectory;

    #[test]
    fn stop_and_go_drive_is_valid_and_stops_where_planned() {
        let cfg = stop_and_go_drive(ImuGrade::Mems, 100.0, 1);
        cfg.validate().unwrap();
        let traj = cfg.build_trajectory().unwrap();
        let starts = motion_starts_s(&cfg.trajectory.segments);
        assert_eq!(starts.len(), 8);
        assert_eq!(starts[0], 60.0);
        for &t in &starts {
            // At rest just before each start (vibration only), moving 3 s later.
            assert!(traj.pva(t - 0.5).vel_n.norm() < 0.01, "{t}");
            assert!(traj.pva(t + 3.0).vel_n.norm() > 1.0, "{t}");
        }
        // 60 s static, then per stop: the acceleration, a 20 s turn, 40 s cruising, the
        // braking and the rest (866.6 s in all).
        let d = cfg.duration_s().unwrap();
        let planned: f64 =
            60.0 + STOPS.iter().map(|&(v, brake, rest, acc)| v / acc + 60.0 + brake + rest).sum::<f64>();
        assert!((d - planned).abs() < 1e-6 && (800.0..1000.0).contains(&d), "{d} vs {planned}");
    }
}
