//! The odometer's time-offset state (`odometer: { estimate_time_offset: true }`, block
//! `odo_time_offset`) on the project's simulator: speed tags late by 0.20 s and early by
//! 0.30 s (`odometer.latency_s`), GNSS tags on time. The drive of `gnss_calibration` (257 s,
//! 30 s at rest, accelerations and braking between 0 and 18 m/s, turns, a climb), tactical IMU
//! at 100 Hz, GNSS 0.3/0.3/0.6 m at 1 Hz, odometer at 10 Hz with 0.05 m/s noise, NHC.
//!
//! Asserted: the estimate is inside ±3σ at every epoch from 10 s after the start of the drive,
//! its σ at the end is below 5 ms (the state is informative, not a prior that covers
//! anything), the error at the end is below 10 ms, and a drive with the tags on time ends near
//! zero the same way. Measured (1.8 s for the three runs): +0.2001 ± 0.0017 s, −0.2980 ±
//! 0.0017 s, +0.0007 ± 0.0017 s at the end; worst |error|/σ 1.19, 2.49 (the first-order model
//! at the 1 s acceleration ramps), 1.75.

use super::gnss_calibration::{drive, LEVER_M, STATIC_S};
use navfuse::scenarios::{self, RunOptions};
use navfuse::simulator::imu_model::ImuGrade;
use navfuse::simulator::simulate;

/// (t − t₀, τ̂, σ_τ) per solution epoch of the drive with speed tags late by `latency_s`.
fn estimated_offsets(latency_s: f64) -> Vec<(f64, f64, f64)> {
    let mut cfg = drive(ImuGrade::Tactical, 31, 1.0, [0.3, 0.3, 0.6], 0.0);
    if let Some(o) = cfg.odometer.as_mut() {
        o.latency_s = latency_s;
    }
    let dir = tempfile::tempdir().unwrap();
    let sim = simulate(&cfg, dir.path()).unwrap();
    let text = std::fs::read_to_string(&sim.scenario_path).unwrap();
    let line = format!("  - gnss_position: {{ lever_arm_m: {:?} }}", LEVER_M);
    assert!(text.contains(&line), "{text}");
    let text = text.replace(
        &line,
        &format!(
            "{line}\n  - nhc: {{ std_mps: [0.05, 0.05] }}\n  - odometer: {{ std_mps: 0.05, \
             estimate_time_offset: true, time_offset_std_s: 0.5 }}"
        ),
    );
    let loaded = scenarios::parse_scenario(&sim.scenario_path, &text).unwrap();
    let out = dir.path().join("out");
    scenarios::run(&loaded, RunOptions { out_dir: Some(out.clone()), ..Default::default() }).unwrap();
    let csv = std::fs::read_to_string(out.join("solution.csv")).unwrap();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |name: &str| {
        header.iter().position(|h| *h == name).unwrap_or_else(|| panic!("no {name} in {header:?}"))
    };
    let (t, tau, sigma) = (col("t_s"), col("odo_time_offset_s"), col("sigma_odo_time_offset_s"));
    let rows: Vec<Vec<f64>> =
        lines.map(|l| l.split(',').map(|v| v.parse().unwrap_or(f64::NAN)).collect()).collect();
    let t0 = rows[0][t];
    rows.iter().map(|r| (r[t] - t0, r[tau], r[sigma])).collect()
}

#[test]
fn odometer_time_offset_is_recovered() {
    for latency in [0.20, -0.30, 0.0] {
        let rows = estimated_offsets(latency);
        let (mut worst_sigmas, mut worst_at) = (0.0f64, 0.0);
        for &(t, tau, sigma) in rows.iter().filter(|r| r.0 >= STATIC_S + 10.0) {
            let ratio = (tau - latency).abs() / sigma;
            if ratio > worst_sigmas {
                (worst_sigmas, worst_at) = (ratio, t);
            }
        }
        let &(_, tau_end, sigma_end) = rows.last().unwrap();
        let at = |dt: f64| rows.iter().find(|r| r.0 >= dt).map_or(f64::NAN, |r| r.1);
        println!(
            "speed tags {latency:+.2} s: τ̂ {:+.4} s 20 s into the drive, {tau_end:+.4} ± {sigma_end:.4} s at the end; \
             worst |error|/σ {worst_sigmas:.2} at {worst_at:.1} s",
            at(STATIC_S + 20.0)
        );
        assert!(worst_sigmas < 3.0, "offset error outside 3σ ({worst_sigmas:.2}σ at {worst_at} s)");
        assert!(sigma_end < 0.005, "σ {sigma_end} s at the end: the offset is not determined");
        assert!((tau_end - latency).abs() < 0.01, "{tau_end} vs {latency}");
    }
}

/// The odometer's time-tag σ (`time_tag_std_s`, issue 13) against speed tags that err at
/// random (`odometer.time_jitter_std_s: 0.3`, 1 Hz as an OBD-II logger; same drive, ICM-20602,
/// 30 s GNSS outages every 60 s): without it the odometer claims its 0.05 m/s while the
/// speed changes by up to 1.5 m/s² × 0.3 s, its mean NIS over all updates is far above 1 and
/// its 0.9999 χ² gate rejects more than 5 % of them; with it the mean NIS is near 1 (dof 1),
/// at most 1 % are rejected and the mean per-outage drift is no worse. Two seeds.
#[test]
fn jittered_speed_tags_are_weighed_by_their_time_sigma() {
    use navfuse::scenarios::outages::OutageSchedule;
    for seed in [35, 36] {
        let mut cfg = drive(ImuGrade::Icm20602, seed, 1.0, [0.3, 0.3, 0.6], 0.0);
        if let Some(o) = cfg.odometer.as_mut() {
            (o.rate_hz, o.time_jitter_std_s) = (1.0, 0.3);
        }
        let dir = tempfile::tempdir().unwrap();
        let sim = simulate(&cfg, dir.path()).unwrap();
        let text = std::fs::read_to_string(&sim.scenario_path).unwrap();
        let line = format!("  - gnss_position: {{ lever_arm_m: {:?} }}", LEVER_M);
        assert!(text.contains(&line), "{text}");
        let go = |odometer: &str| {
            let text = text.replace(
                &line,
                &format!(
                    "{line}\n  - nhc: {{ std_mps: [0.05, 0.05] }}\n  - odometer: {{ std_mps: 0.05, \
                     gate_probability: 0.9999, {odometer} }}"
                ),
            );
            let loaded = scenarios::parse_scenario(&sim.scenario_path, &text).unwrap();
            let outages = Some(OutageSchedule::periodic(STATIC_S + 30.0, 60.0, 30.0));
            let s =
                scenarios::run(&loaded, RunOptions { gnss_outages: outages, ..Default::default() }).unwrap();
            let odo = s.measurements.iter().find(|m| m.name == "odometer").unwrap().clone();
            let drift = s.outages.as_ref().and_then(|o| o.max_horizontal_m).map_or(f64::NAN, |d| d.mean);
            let n = odo.accepted + odo.rejected;
            (odo.nis_sum_all / n as f64, odo.rejected as f64 / n as f64, n, drift)
        };
        let exact = go("time_tag_std_s: 0.0");
        let sigma = go("time_tag_std_s: 0.3");
        println!(
            "seed {seed}: odometer mean NIS / share rejected / updates / mean per-outage drift: exact tags {:.2} / \
             {:.1} % / {} / {:.3} m, time_tag_std_s 0.3 {:.2} / {:.1} % / {} / {:.3} m",
            exact.0,
            100.0 * exact.1,
            exact.2,
            exact.3,
            sigma.0,
            100.0 * sigma.1,
            sigma.2,
            sigma.3
        );
        assert!(exact.0 > 3.0 && exact.1 > 0.05, "seed {seed}: exact tags should be inconsistent: {exact:?}");
        assert!((0.5..=1.6).contains(&sigma.0), "seed {seed}: mean NIS {sigma:?}");
        assert!(sigma.1 <= 0.01, "seed {seed}: rejections with the σ: {sigma:?}");
        assert!(sigma.3 <= 1.05 * exact.3, "seed {seed}: drift {sigma:?} vs {exact:?}");
    }
}
