//! Tests of the evaluation against a reference.

use super::*;
use ins_models::earth::offset_ned;
use ins_models::types::{Geodetic, GnssFix, ReferencePoint};
use nalgebra::Vector3;

/// A straight path, linear in latitude, longitude and height.
fn truth_pos(t: f64) -> Geodetic {
    Geodetic::from_deg(44.2 + 1e-5 * (t - 100.0), -76.4 + 2e-5 * (t - 100.0), 80.0 + 0.05 * (t - 100.0))
}

fn truth_vel(t: f64) -> Vector3<f64> {
    Vector3::new(1.0 + 0.01 * t, 2.0, -0.05)
}

fn truth_rpy(t: f64) -> Vector3<f64> {
    Vector3::new(0.01 * (t - 150.0), -0.02, (170.0 + 0.2 * (t - 100.0)).to_radians())
}

/// 1 Hz reference with velocity and attitude at integer times `t0..=t1`.
fn reference(t0: u32, t1: u32) -> Vec<ReferencePoint> {
    (t0..=t1)
        .map(|t| {
            let t = f64::from(t);
            ReferencePoint {
                t_s: t,
                pos: truth_pos(t),
                vel_n: Some(truth_vel(t)),
                rpy_rad: Some(truth_rpy(t)),
            }
        })
        .collect()
}

const S1: Vector3<f64> = Vector3::new(1.0, 1.0, 1.0);

#[test]
fn evaluation_constant_offset_at_ten_times_the_reference_rate() {
    let d = Vector3::new(3.0, 4.0, 0.0);
    let dv = Vector3::new(0.1, -0.2, 0.05);
    let da = Vector3::new(0.5, -0.25, 1.0).map(f64::to_radians);
    let mut ev = Evaluator::new(reference(100, 200));
    // Solution from 109.95 to 190.05 at 10 Hz: reference epochs 100–109 and 191–200 are outside.
    for k in 0..=801 {
        let t = 109.95 + 0.1 * f64::from(k);
        let pos = offset_ned(&truth_pos(t), &d);
        ev.push(t, &pos, &(truth_vel(t) + dv), &(truth_rpy(t) + da), &S1, &S1, &S1);
    }
    assert_eq!(ev.scored(), 81);
    let m = ev.finish();
    assert_eq!(m.epochs, 81);
    assert_eq!(m.vel_epochs, 81);
    assert_eq!(m.att_epochs, 81);
    assert!((m.pos_rmse_m.n - 3.0).abs() < 1e-6, "{m:?}");
    assert!((m.pos_rmse_m.e - 4.0).abs() < 1e-6);
    assert!(m.pos_rmse_m.d.abs() < 1e-6);
    assert!((m.horizontal_rmse_m - 5.0).abs() < 1e-6);
    assert!(m.vertical_rmse_m.abs() < 1e-6);
    assert!((m.rmse_3d_m - 5.0).abs() < 1e-6);
    assert!((m.horizontal_max_m - 5.0).abs() < 1e-6);
    let v = m.vel_rmse_mps.unwrap();
    assert!((v.n - 0.1).abs() < 1e-9 && (v.e - 0.2).abs() < 1e-9 && (v.d - 0.05).abs() < 1e-9);
    assert!((m.vel_rmse_3d_mps.unwrap() - dv.norm()).abs() < 1e-9);
    let a = m.att_rmse_deg.unwrap();
    assert!(
        (a.roll - 0.5).abs() < 1e-9 && (a.pitch - 0.25).abs() < 1e-9 && (a.yaw - 1.0).abs() < 1e-9,
        "{a:?}"
    );
    assert_eq!(m.time_span_s, (110.0, 190.0));
    let w = m.within_3sigma_pct.unwrap();
    // 3 m and 4 m against 3σ = 3 m: N inside (3 ≤ 3 up to rounding, so check E and D only).
    assert_eq!(w.pos.unwrap().e, 0.0);
    assert_eq!(w.pos.unwrap().d, 100.0);
    assert_eq!(w.vel.unwrap().n, 100.0);
}

#[test]
fn evaluation_interpolation_is_exact_on_linear_motion() {
    // Solution equal to the truth, at an irregular 0.37 s step, yaw crossing ±180°.
    let mut ev = Evaluator::new(reference(100, 200));
    let mut t = 99.9;
    while t < 200.2 {
        let rpy = truth_rpy(t).map(ins_models::rotation::wrap_pi);
        ev.push(t, &truth_pos(t), &truth_vel(t), &rpy, &S1, &S1, &S1);
        t += 0.37;
    }
    let m = ev.finish();
    assert_eq!(m.epochs, 101);
    assert!(m.rmse_3d_m < 1e-6, "{m:?}");
    assert!(m.vel_rmse_3d_mps.unwrap() < 1e-9);
    let a = m.att_rmse_deg.unwrap();
    assert!(a.roll < 1e-9 && a.pitch < 1e-9 && a.yaw < 1e-9, "{a:?}");
    assert_eq!(m.within_3sigma_pct.unwrap().pos.unwrap().mean(), 100.0);
}

#[test]
fn evaluation_yaw_difference_wraps() {
    let r = |t: f64| ReferencePoint {
        t_s: t,
        pos: truth_pos(t),
        vel_n: None,
        rpy_rad: Some(Vector3::new(0.0, 0.0, 359f64.to_radians())),
    };
    let mut ev = Evaluator::new(vec![r(1.0), r(2.0)]);
    for t in [0.5, 1.5, 2.5] {
        ev.push(
            t,
            &truth_pos(t),
            &Vector3::zeros(),
            &Vector3::new(0.0, 0.0, 1f64.to_radians()),
            &S1,
            &S1,
            &S1,
        );
    }
    let m = ev.finish();
    assert_eq!(m.epochs, 2);
    assert!((m.att_rmse_deg.unwrap().yaw - 2.0).abs() < 1e-9, "{m:?}");
    assert!(m.vel_rmse_mps.is_none() && m.vel_rmse_3d_mps.is_none());
    assert_eq!(m.vel_epochs, 0);
    assert!(m.within_3sigma_pct.unwrap().vel.is_none());
}

#[test]
fn evaluation_three_sigma_share_with_known_sigma() {
    let d = Vector3::new(3.0, -4.0, 1.0);
    let mut ev = Evaluator::new(reference(100, 200));
    for k in 0..=801 {
        let t = 109.95 + 0.1 * f64::from(k);
        // σ_N 1.1 m (3σ = 3.3 > 3) before 149.5 s, 0.9 m (2.7 < 3) after; E always inside,
        // D always outside.
        let sn = if t < 149.5 { 1.1 } else { 0.9 };
        let sp = Vector3::new(sn, 2.0, 0.3);
        let pos = offset_ned(&truth_pos(t), &d);
        ev.push(t, &pos, &truth_vel(t), &truth_rpy(t), &sp, &S1, &S1);
    }
    let m = ev.finish();
    let p = m.within_3sigma_pct.unwrap().pos.unwrap();
    // Reference epochs 110–149 inside (40), 150–190 outside (41).
    assert!((p.n - 100.0 * 40.0 / 81.0).abs() < 1e-9, "{p:?}");
    assert_eq!(p.e, 100.0);
    assert_eq!(p.d, 0.0);
    assert!((m.pos_within_3sigma_mean_pct().unwrap() - (p.n + 100.0) / 3.0).abs() < 1e-9);
    assert!((m.vertical_max_m - 1.0).abs() < 1e-6);
}

#[test]
fn evaluation_skips_solution_gaps_breaks_and_old_epochs() {
    let mut ev = Evaluator::new(reference(100, 120));
    let push =
        |ev: &mut Evaluator, t: f64| ev.push(t, &truth_pos(t), &truth_vel(t), &truth_rpy(t), &S1, &S1, &S1);
    push(&mut ev, 100.0); // exact hit on the first epoch: scored
    push(&mut ev, 101.5); // 101 scored
    push(&mut ev, 105.5); // gap 4 s > 2 s: 102–105 skipped
    push(&mut ev, 106.5); // 106 scored
    push(&mut ev, 103.0); // older: ignored
    let nan = Geodetic::new(f64::NAN, 0.0, 0.0);
    ev.push(107.0, &nan, &Vector3::zeros(), &Vector3::zeros(), &S1, &S1, &S1); // break: 107 not scored
    push(&mut ev, 107.5); // restart
    push(&mut ev, 108.5); // 108 scored
    push(&mut ev, 108.5); // same time: replaces, nothing new
    assert_eq!(ev.scored(), 4);
    let m = ev.finish();
    assert_eq!(m.time_span_s, (100.0, 108.0));
    assert!(m.rmse_3d_m < 1e-6);

    let mut ev = Evaluator::new(reference(100, 120)).with_max_gap_s(f64::INFINITY);
    push(&mut ev, 99.5);
    push(&mut ev, 130.0);
    assert_eq!(ev.scored(), 21);
}

#[test]
fn evaluation_empty_metrics_serialise_and_read_back() {
    let m = Evaluator::new(reference(100, 110)).finish();
    assert_eq!(m.epochs, 0);
    assert!(m.horizontal_rmse_m.is_nan());
    assert!(m.vel_rmse_mps.is_none() && m.att_rmse_deg.is_none() && m.within_3sigma_pct.is_none());
    let json = serde_json::to_string(&m).unwrap();
    let back: Metrics = serde_json::from_str(&json).unwrap();
    assert_eq!(back.epochs, 0);
    assert!(back.pos_rmse_m.n.is_nan() && back.time_span_s.0.is_nan());

    let mut ev = Evaluator::new(reference(100, 110)).with_max_gap_s(20.0);
    for t in [99.5, 110.5] {
        ev.push(t, &truth_pos(t), &truth_vel(t), &truth_rpy(t), &S1, &S1, &S1);
    }
    let m = ev.finish();
    assert_eq!(m.epochs, 11);
    let back: Metrics = serde_json::from_str(&serde_json::to_string_pretty(&m).unwrap()).unwrap();
    assert_eq!(back.epochs, m.epochs);
    assert!((back.rmse_3d_m - m.rmse_3d_m).abs() <= 1e-12 * m.rmse_3d_m.max(1e-300));
    assert_eq!(back.within_3sigma_pct, m.within_3sigma_pct);
    assert_eq!(back.time_span_s, (100.0, 110.0));
}

fn gnss_fixes(d: Vector3<f64>, dv: Vector3<f64>, std: Vector3<f64>) -> Vec<GnssFix> {
    (0..=110)
        .map(|k| {
            let t = 95.5 + f64::from(k);
            GnssFix {
                t_s: t,
                pos: offset_ned(&truth_pos(t), &d),
                pos_std_m: std,
                vel_n: Some(truth_vel(t) + dv),
                vel_std_mps: Some(Vector3::new(0.1, 0.1, 0.1)),
                quality: None,
            }
        })
        .collect()
}

#[test]
fn evaluation_gnss_alone_known_offset() {
    // Reference 100–200 s with a 5 s gap (151–154 missing).
    let reference: Vec<ReferencePoint> =
        reference(100, 200).into_iter().filter(|r| !(151.0..=154.0).contains(&r.t_s)).collect();
    let d = Vector3::new(3.0, 4.0, -2.0);
    let dv = Vector3::new(0.03, 0.04, 0.0);
    let fixes = gnss_fixes(d, dv, Vector3::new(0.5, 2.0, 1.0));
    let m = evaluate_gnss(&fixes, &reference);
    // 100.5–199.5 (100 fixes) minus 150.5–154.5 (5, in the gap).
    assert_eq!(m.epochs, 95);
    assert!((m.horizontal_rmse_m - 5.0).abs() < 1e-6, "{m:?}");
    assert!((m.vertical_rmse_m - 2.0).abs() < 1e-6);
    assert!((m.pos_rmse_m.n - 3.0).abs() < 1e-6 && (m.pos_rmse_m.e - 4.0).abs() < 1e-6);
    assert!((m.vel_rmse_3d_mps.unwrap() - 0.05).abs() < 1e-9);
    assert!(m.att_rmse_deg.is_none());
    assert_eq!(m.time_span_s, (100.5, 199.5));
    let w = m.within_3sigma_pct.unwrap();
    let p = w.pos.unwrap();
    assert_eq!((p.n, p.e, p.d), (0.0, 100.0, 100.0));
    assert_eq!(w.vel.unwrap().n, 100.0);
    assert!(w.att.is_none());

    // Unsorted reference gives the same result.
    let mut shuffled = reference.clone();
    shuffled.reverse();
    assert_eq!(evaluate_gnss(&fixes, &shuffled), m);
}

#[test]
fn evaluation_comparison_table_lists_every_solution() {
    let reference = reference(100, 200);
    let gnss =
        evaluate_gnss(&gnss_fixes(Vector3::new(3.0, 4.0, 0.0), Vector3::zeros(), S1 * 2.0), &reference);
    let empty = Evaluator::new(reference).finish();
    let table = comparison_table(&[("GNSS alone", &gnss), ("navfuse", &empty)]);
    let lines: Vec<&str> = table.lines().collect();
    assert_eq!(lines.len(), 3, "{table}");
    assert!(lines[0].starts_with("solution ") && lines[0].contains("in 3σ %"));
    assert!(lines[1].starts_with("GNSS alone") && lines[1].contains("5.000") && lines[1].contains("100.0"));
    assert!(lines[2].starts_with("navfuse") && lines[2].contains(" - "));
    let width = lines[0].chars().count();
    assert!(lines.iter().all(|l| l.chars().count() == width), "{table}");
}

#[test]
fn evaluation_nav_files_round_trip_through_the_writer() {
    use crate::output::{SolutionRecord, SolutionWriter, StateColumns};
    use ins_models::types::Pva;
    let dir = tempfile::tempdir().unwrap();
    let mut w = SolutionWriter::create(dir.path(), StateColumns::pva()).unwrap();
    let sigma = [0.5, 0.5, 0.5, 0.1, 0.1, 0.1, 0.01, 0.01, 0.01];
    for k in 0..=201 {
        let t = 99.975 + 0.5 * f64::from(k);
        let rpy = truth_rpy(t).map(ins_models::rotation::wrap_pi);
        let pva = Pva {
            pos: offset_ned(&truth_pos(t), &Vector3::new(0.3, 0.4, 0.0)),
            vel_n: truth_vel(t),
            q_bn: ins_models::rotation::euler_to_quaternion(&rpy),
        };
        let rec = SolutionRecord {
            t_s: t,
            gps_week: 1485,
            pva: &pva,
            rpy_rad: rpy,
            extra_values: &[],
            sigma: &sigma,
            is_static: None,
        };
        w.write(&rec).unwrap();
    }
    let paths = w.finish().unwrap();
    let sol = read_nav_solution(&paths.nav).unwrap();
    let std = read_nav_std(&paths.std).unwrap();
    assert_eq!(sol.len(), 202);
    assert_eq!(std.len(), 202);
    assert_eq!(sol[0].gps_week, 1485);
    assert!((sol[0].t_s - 99.975).abs() < 1e-9);
    assert!((std[3].sigma_att_rad.x - 0.01).abs() < 1e-8);

    let m = evaluate_nav(&sol, Some(&std), reference(100, 200));
    assert_eq!(m.epochs, 101);
    assert!((m.horizontal_rmse_m - 0.5).abs() < 1e-3, "{m:?}");
    assert!(m.vertical_rmse_m < 1e-3);
    assert!(m.att_rmse_deg.unwrap().yaw < 1e-5);
    assert_eq!(m.within_3sigma_pct.unwrap().pos.unwrap().n, 100.0);

    let m = evaluate_nav(&sol, None, reference(100, 200));
    assert_eq!(m.epochs, 101);
    assert!(m.within_3sigma_pct.is_none());

    // A .nav file can serve as the reference too.
    let as_ref: Vec<ReferencePoint> = sol.iter().map(ReferencePoint::from).collect();
    let m = evaluate_nav(&sol, Some(&std), as_ref);
    assert_eq!(m.epochs, 202);
    assert!(m.rmse_3d_m < 1e-9);
}

#[test]
fn evaluation_nav_reader_reports_file_and_line() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("KF_GINS_Navresult.nav");
    std::fs::write(
        &path,
        "% comment\n1485 100.0 44.2 -76.4 80.0 1 2 3 0.1 0.2 359.0\n\n1485 101.0 44.2 -76.4 80.0 1 2 x 0 0 0\n",
    )
    .unwrap();
    let err = read_nav_solution(&path).unwrap_err();
    let msg = err.to_string();
    assert!(msg.contains("KF_GINS_Navresult.nav:4:") && msg.contains("\"x\""), "{msg}");

    std::fs::write(&path, "1485 100.0 44.2 -76.4 80.0 1 2 3 0.1 0.2\n").unwrap();
    let msg = read_nav_solution(&path).unwrap_err().to_string();
    assert!(msg.contains(":1:") && msg.contains("10 columns"), "{msg}");

    std::fs::write(&path, "1485 100.0 44.2 -76.4 80.0 1 2 3 0.1 0.2 359.0 7\n").unwrap();
    let sol = read_nav_solution(&path).unwrap();
    assert_eq!(sol.len(), 1);
    assert!((sol[0].rpy_rad.z - 359f64.to_radians()).abs() < 1e-12);
    assert!((sol[0].pos.lat_rad - 44.2f64.to_radians()).abs() < 1e-15);

    assert!(matches!(read_nav_std(&dir.path().join("missing")), Err(NavFileError::Io { .. })));
}
