//! The time-correlated GNSS error (`gnss_position.correlated_error`) on the project's simulator:
//! fixes with white noise 0.3/0.3/0.6 m (the std the file reports) plus a Gauss–Markov error of
//! 1.5/1.5/3.0 m and τ = 120 s (`gnss.correlated_error`), an ICM-20602 drive of straights and
//! turns with NHC and odometer, three seeds. Two scenarios:
//!
//! - *white*: the fixes taken at their reported std, as independent from epoch to epoch;
//! - *modelled*: the same with `correlated_error: { horizontal_std_m: 1.5, vertical_std_m: 3.0,
//!   corr_time_s: 120 }`.
//!
//! *White* follows the slow error with a σ of a few decimetres: most epochs fall outside its
//! 3σ. *Modelled* must be honest (≥ 97 % of the horizontal epochs inside 3σ, seed mean) and
//! no less accurate (horizontal RMSE within 5 % of *white*'s, seed mean). The control: on
//! fixes without the correlated error, *white* is honest (≥ 97 %), so its failure above is the
//! correlated error's. There the model of an error that is not there costs accuracy, as it
//! should (the filter averages fewer fixes: measured 0.167 → 0.420 m): it is not a default.
//!
//! Measured (seeds 61–63, means): white 1.812 m / 19.5 %, modelled 1.455 m / 100.0 %; white
//! fixes 0.167 m / 99.9 %, modelled 0.420 m / 100.0 %.

use crate::support::simulate_and_run;
use navfuse::scenarios::{RunOptions, RunSummary};
use navfuse::simulator::gnss_model::CorrelatedGnssError;
use navfuse::simulator::imu_model::ImuGrade;
use navfuse::simulator::test_drives::TestDrive;
use navfuse::simulator::trajectory::Segment;
use navfuse::simulator::SimulationConfig;

const MODEL: &str = "correlated_error: { horizontal_std_m: 1.5, vertical_std_m: 3.0, corr_time_s: 120 }";

/// 60 s at rest, then 4 blocks of straights and ±90° turns at 9°/s: ≈ 700 s at 50 Hz.
fn drive(seed: u64, correlated: bool) -> SimulationConfig {
    use Segment::*;
    let mut segments = vec![Static { duration_s: 60.0 }, Accelerate { duration_s: 10.0, accel_mps2: 1.0 }];
    for k in 0..4 {
        let sign = if k % 2 == 0 { 1.0 } else { -1.0 };
        segments.extend([
            Cruise { duration_s: 60.0 },
            Turn { duration_s: 10.0, yaw_rate_deg_per_s: sign * 9.0 },
            Cruise { duration_s: 60.0 },
            Turn { duration_s: 10.0, yaw_rate_deg_per_s: sign * 9.0 },
        ]);
    }
    let mut cfg = TestDrive::new(format!("gnss-correlated-{seed}"), seed, segments)
        .imu(ImuGrade::Icm20602, 50.0)
        .lever_arm_m([0.0; 3])
        .odometer(10.0, 0.05)
        .build();
    if correlated {
        let gnss = cfg.gnss.as_mut().expect("the test drive has a GNSS");
        gnss.correlated_error = Some(CorrelatedGnssError { std_ned_m: [1.5, 1.5, 3.0], corr_time_s: 120.0 });
    }
    cfg
}

/// (horizontal RMSE (m), lowest horizontal share inside 3σ (%)).
fn figures(s: &RunSummary) -> (f64, f64) {
    let m = s.navfuse.as_ref().expect("scored");
    let w = m.within_3sigma_pct.as_ref().and_then(|w| w.pos).expect("3σ shares");
    (m.horizontal_rmse_m, w.n.min(w.e))
}

/// Simulates `cfg` and runs its scenario with NHC, odometer and `gnss_position: { <gnss> }`.
fn run(cfg: &SimulationConfig, gnss: &str) -> (f64, f64) {
    let with = format!(
        "  - gnss_position: {{ lever_arm_m: [0.0, 0.0, 0.0]{gnss} }}\n  - nhc: {{ std_mps: [0.05, 0.05] }}\n  \
         - odometer: {{ std_mps: 0.05 }}"
    );
    let line = "  - gnss_position: { lever_arm_m: [0.0, 0.0, 0.0] }";
    figures(&simulate_and_run(cfg, line, &with, RunOptions::default()))
}

fn mean(v: &[(f64, f64)]) -> (f64, f64) {
    let n = v.len() as f64;
    (v.iter().map(|x| x.0).sum::<f64>() / n, v.iter().map(|x| x.1).sum::<f64>() / n)
}

#[test]
fn a_modelled_correlated_gnss_error_keeps_the_covariance_honest() {
    let seeds = [61, 62, 63];
    let results: Vec<_> = std::thread::scope(|s| {
        let handles: Vec<_> = seeds
            .iter()
            .map(|&seed| {
                s.spawn(move || {
                    let cfg = drive(seed, true);
                    let clean = drive(seed, false);
                    [
                        run(&cfg, ""),
                        run(&cfg, &format!(", {MODEL}")),
                        run(&clean, ""),
                        run(&clean, &format!(", {MODEL}")),
                    ]
                })
            })
            .collect();
        handles.into_iter().map(|h| h.join().unwrap()).collect()
    });
    for (seed, r) in seeds.iter().zip(&results) {
        println!(
            "seed {seed}: RMSE / lowest horizontal 3σ share: white {:.3} m / {:.1} %, modelled {:.3} m / {:.1} %; \
             white fixes: plain {:.3} m / {:.1} %, modelled {:.3} m / {:.1} %",
            r[0].0, r[0].1, r[1].0, r[1].1, r[2].0, r[2].1, r[3].0, r[3].1
        );
    }
    let col = |k: usize| mean(&results.iter().map(|r| r[k]).collect::<Vec<_>>());
    let (white, modelled, clean, clean_modelled) = (col(0), col(1), col(2), col(3));
    println!(
        "seed means: white {white:?}, modelled {modelled:?}, white fixes {clean:?} / {clean_modelled:?}"
    );
    assert!(white.1 < 80.0, "the white model should be overconfident: {white:?}");
    assert!(modelled.1 >= 97.0, "modelled: {modelled:?}");
    assert!(modelled.0 <= 1.05 * white.0, "modelled {modelled:?} vs white {white:?}");
    assert!(clean.1 >= 97.0, "white fixes, white model: {clean:?}");
    assert!(clean_modelled.1 >= 97.0, "white fixes, modelled: {clean_modelled:?}");
}
