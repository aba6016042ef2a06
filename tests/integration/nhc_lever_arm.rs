//! The NHC's lever-arm σ (`nhc.lever_arm_std_m`, issue 13) on the project's simulator: an urban
//! drive of 90° corners taken at ≈ 20°/s, the IMU 1.5 m ahead of and 0.5 m above the rear
//! axle (`trajectory.imu_from_rear_axle_m`), GNSS at 1 Hz with 30 s outages every 60 s, NHC
//! and odometer. Three scenarios per case:
//!
//! - *known*: the true IMU-to-axle lever arm, `nhc.lever_arm_m: [−1.5, 0, 0.5]`;
//! - *exact 0*: a lever arm of 0 taken as exact (the default when it is not measured): in
//!   each corner the constraint holds a lateral velocity of ω_z l_x ≈ 0.5 m/s at 0;
//! - *0 ± σ*: a lever arm of 0 with `lever_arm_std_m: [1.5, 0.3, 0.5]` (the placement known
//!   only to a metre or so).
//!
//! The σ must make the unknown lever arm cost little (mean per-outage drift within 1.5× of
//! *known*, against more than 2× for *exact 0*) and keep the covariance honest (≥ 97 % of the
//! horizontal position epochs inside 3σ; *exact 0* is not). Two cases (ICM-20602 and
//! MEMS, different seeds) so that the bounds are not a fit to one noise realisation.

use crate::support::simulate_and_run;
use navfuse::scenarios::outages::OutageSchedule;
use navfuse::scenarios::{RunOptions, RunSummary};
use navfuse::simulator::imu_model::ImuGrade;
use navfuse::simulator::test_drives::TestDrive;
use navfuse::simulator::trajectory::Segment;
use navfuse::simulator::SimulationConfig;

/// Where the IMU sits relative to the rear-axle point (FRD, m).
const IMU_FROM_AXLE_M: [f64; 3] = [1.5, 0.0, -0.5];

/// 30 s at rest, then blocks of: accelerate to ≈ 8 m/s, a 90° corner at ≈ 20°/s, a short
/// straight, a corner the other way, a stop; 4 blocks, ≈ 330 s at 100 Hz.
fn drive(grade: ImuGrade, seed: u64) -> SimulationConfig {
    use Segment::*;
    let mut segments = vec![Static { duration_s: 30.0 }];
    for k in 0..4 {
        let sign = if k % 2 == 0 { 1.0 } else { -1.0 };
        segments.extend([
            Accelerate { duration_s: 8.0, accel_mps2: 1.0 },
            Cruise { duration_s: 12.0 },
            Turn { duration_s: 5.5, yaw_rate_deg_per_s: sign * 90.0 / 5.5 },
            Cruise { duration_s: 10.0 },
            Turn { duration_s: 5.0, yaw_rate_deg_per_s: -sign * 18.0 },
            Cruise { duration_s: 15.0 },
            Stop { duration_s: 20.0, brake_s: Some(5.0) },
        ]);
    }
    let mut cfg = TestDrive::new(format!("nhc-lever-arm-{grade:?}-{seed}"), seed, segments)
        .imu(grade, 100.0)
        .heading_deg(10.0)
        .lever_arm_m([0.0; 3])
        .odometer(10.0, 0.05)
        .build();
    cfg.trajectory.imu_from_rear_axle_m = IMU_FROM_AXLE_M;
    cfg
}

/// (mean per-outage max horizontal drift (m), lowest horizontal share inside 3σ (%)).
fn figures(s: &RunSummary) -> (f64, f64) {
    let drift = s.outages.as_ref().and_then(|o| o.max_horizontal_m).map(|d| d.mean).unwrap_or(f64::NAN);
    let m = s.navfuse.as_ref().expect("scored");
    let w = m.within_3sigma_pct.as_ref().and_then(|w| w.pos).expect("3σ shares");
    (drift, w.n.min(w.e))
}

/// Simulates `cfg` and runs its scenario with the odometer and `nhc: { <nhc> }`.
fn run(cfg: &SimulationConfig, nhc: &str) -> (f64, f64) {
    let line = "  - gnss_position: { lever_arm_m: [0.0, 0.0, 0.0] }";
    let with =
        format!("{line}\n  - nhc: {{ std_mps: [0.05, 0.05], {nhc} }}\n  - odometer: {{ std_mps: 0.05 }}");
    let outages = Some(OutageSchedule::periodic(60.0, 60.0, 30.0));
    figures(&simulate_and_run(cfg, line, &with, RunOptions { gnss_outages: outages, ..Default::default() }))
}

fn case(grade: ImuGrade, seed: u64) {
    let cfg = drive(grade, seed);
    let known = run(&cfg, "lever_arm_m: [-1.5, 0.0, 0.5]");
    let exact0 = run(&cfg, "lever_arm_m: [0.0, 0.0, 0.0]");
    let sigma = run(&cfg, "lever_arm_std_m: [1.5, 0.3, 0.5]");
    println!(
        "{grade:?} seed {seed}: mean per-outage drift / lowest horizontal 3σ share: known {:.3} m / {:.1} %, \
         exact 0 {:.3} m / {:.1} %, 0 ± σ {:.3} m / {:.1} %",
        known.0, known.1, exact0.0, exact0.1, sigma.0, sigma.1
    );
    assert!(
        exact0.0 > 2.0 * known.0,
        "{grade:?}: the wrong exact lever arm should cost: {exact0:?} vs {known:?}"
    );
    assert!(sigma.0 <= 1.5 * known.0, "{grade:?}: 0 ± σ {sigma:?} vs known {known:?}");
    assert!(sigma.1 >= 97.0, "{grade:?}: 0 ± σ inside 3σ {:.1} %", sigma.1);
    assert!(
        exact0.1 < sigma.1,
        "{grade:?}: exact 0 {exact0:?} should be less consistent than 0 ± σ {sigma:?}"
    );
}

#[test]
fn an_unknown_rear_axle_lever_arm_with_its_sigma_costs_little() {
    std::thread::scope(|s| {
        let a = s.spawn(|| case(ImuGrade::Icm20602, 41));
        let b = s.spawn(|| case(ImuGrade::Mems, 42));
        for h in [a, b] {
            if let Err(e) = h.join() {
                std::panic::resume_unwind(e);
            }
        }
    });
}
