//! Round-trip tests of the solution writers.

use super::*;
use ins_models::types::{Geodetic, Pva};
use nalgebra::{UnitQuaternion, Vector3};
use std::f64::consts::PI;

use ins_models::units::DEG_PER_H;

fn pva(i: usize) -> Pva {
    let k = i as f64;
    Pva {
        pos: Geodetic::from_deg(
            44.232_490_740_0 + 1e-7 * k,
            -76.466_492_005_9 - 3e-8 * k,
            39.9407 + 0.01 * k,
        ),
        vel_n: Vector3::new(1.23456 + k, -0.5, 0.01),
        q_bn: UnitQuaternion::identity(),
    }
}

fn sigma(i: usize) -> Vec<f64> {
    let k = i as f64;
    let mut s = vec![0.0; 21];
    s[0..3].copy_from_slice(&[0.1 + k, 0.2, 0.3]);
    s[3..6].copy_from_slice(&[0.01, 0.02, 0.03]);
    s[6..9].copy_from_slice(&[0.5_f64.to_radians(), 0.25_f64.to_radians(), 2.0_f64.to_radians()]);
    s[9..12].copy_from_slice(&[DEG_PER_H; 3]);
    s[12..15].copy_from_slice(&[1e-5 * 250.0; 3]); // 250 mGal
    s[15..18].copy_from_slice(&[300e-6; 3]); // 300 ppm
    s[18..21].copy_from_slice(&[1000e-6; 3]);
    s
}

fn extra() -> Vec<f64> {
    let mut e = vec![0.0; 12];
    e[0] = 2.0 * DEG_PER_H;
    e[3] = -1e-5 * 125.0;
    e[6] = 150e-6;
    e[11] = -50e-6;
    e
}

fn parse(line: &str, sep: char) -> Vec<f64> {
    line.split(sep).filter(|s| !s.is_empty()).map(|s| s.parse::<f64>().unwrap()).collect()
}

#[test]
fn output_writer_round_trips_nav_std_and_csv() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let mut w = SolutionWriter::create(&out, StateColumns::kf_gins_21()).unwrap();
    let t0 = 152_743.0;
    let rpys = [
        Vector3::new(0.0123, -0.0456, 1.5),
        Vector3::new(-PI, 0.1, 3.0 * PI / 2.0), // −180° → 180°, 270° → −90°
        Vector3::new(0.0, 0.0, -0.25),
    ];
    let ex = extra();
    for (i, rpy) in rpys.iter().enumerate() {
        let p = pva(i);
        let s = sigma(i);
        let rec = SolutionRecord {
            t_s: t0 + 0.005 * i as f64,
            gps_week: 1485,
            pva: &p,
            rpy_rad: *rpy,
            extra_values: &ex,
            sigma: &s,
            is_static: [Some(true), Some(false), None][i],
        };
        w.write(&rec).unwrap();
    }
    assert_eq!(w.records(), 3);
    let paths = w.finish().unwrap();
    assert_eq!(paths.records, 3);
    assert_eq!(paths.nav, out.join("solution.nav"));

    // .nav
    let nav = std::fs::read_to_string(&paths.nav).unwrap();
    let lines: Vec<&str> = nav.lines().collect();
    assert_eq!(lines.len(), 3);
    for (i, line) in lines.iter().enumerate() {
        let v = parse(line, ' ');
        assert_eq!(v.len(), 11, "{line}");
        let p = pva(i);
        assert_eq!(v[0], 1485.0);
        assert!((v[1] - (t0 + 0.005 * i as f64)).abs() < 1e-9);
        assert!((v[2] - p.pos.lat_rad.to_degrees()).abs() <= 0.5e-10 + 1e-13);
        assert!((v[3] - p.pos.lon_rad.to_degrees()).abs() <= 0.5e-10 + 1e-13);
        assert!((v[4] - p.pos.h_m).abs() <= 0.5e-4 + 1e-12);
        for k in 0..3 {
            assert!((v[5 + k] - p.vel_n[k]).abs() <= 0.5e-4 + 1e-12);
        }
    }
    assert!(lines[0]
        .starts_with("1485 152743.000000 44.2324907400 -76.4664920059 39.9407 1.2346 -0.5000 0.0100 "));
    let a1 = parse(lines[1], ' ');
    assert!((a1[8] - 180.0).abs() < 1e-9 && (a1[10] + 90.0).abs() < 1e-9, "{}", lines[1]);
    let a0 = parse(lines[0], ' ');
    assert!((a0[8] - 0.0123_f64.to_degrees()).abs() <= 0.5e-6 + 1e-12);
    assert!((a0[9] + 0.0456_f64.to_degrees()).abs() <= 0.5e-6 + 1e-12);
    assert!((a0[10] - 1.5_f64.to_degrees()).abs() <= 0.5e-6 + 1e-12);

    // _std: sow, pos m, vel m/s, att deg, gyro bias deg/h, accel bias mGal, scales ppm.
    let std = std::fs::read_to_string(&paths.std).unwrap();
    let first = std.lines().next().unwrap();
    let v = parse(first, ' ');
    assert_eq!(v.len(), 22);
    let expected = [
        152743.0, 0.1, 0.2, 0.3, 0.01, 0.02, 0.03, 0.5, 0.25, 2.0, 1.0, 1.0, 1.0, 250.0, 250.0, 250.0, 300.0,
        300.0, 300.0, 1000.0, 1000.0, 1000.0,
    ];
    for (k, (a, b)) in v.iter().zip(expected).enumerate() {
        assert!((a - b).abs() < 1e-9, "column {k}: {a} vs {b}");
    }
    assert!(first.contains(" 1.0000 1.0000 1.0000 250.000 "), "{first}");
    assert_eq!(std.lines().count(), 3);

    // .csv
    let csv = std::fs::read_to_string(paths.csv.as_ref().unwrap()).unwrap();
    let mut it = csv.lines();
    let header: Vec<&str> = it.next().unwrap().split(',').collect();
    assert_eq!(header.len(), 11 + 12 + 21 + 1);
    assert_eq!(
        &header[..11],
        &[
            "t_s",
            "gps_week",
            "lat_deg",
            "lon_deg",
            "h_m",
            "vn_mps",
            "ve_mps",
            "vd_mps",
            "roll_deg",
            "pitch_deg",
            "yaw_deg"
        ]
    );
    assert_eq!(header[11], "gyro_bias_x_deg_per_h");
    assert_eq!(header[14], "accel_bias_x_mgal");
    assert_eq!(header[17], "gyro_scale_x_ppm");
    assert_eq!(header[22], "accel_scale_z_ppm");
    assert_eq!(header[23], "sigma_pos_n_m");
    assert_eq!(header[26], "sigma_vel_n_mps");
    assert_eq!(header[29], "sigma_att_roll_deg");
    assert_eq!(header[31], "sigma_att_yaw_deg");
    assert_eq!(header[32], "sigma_gyro_bias_x_deg_per_h");
    assert_eq!(header[44], "static");
    let rows: Vec<Vec<&str>> = it.map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), 3);
    for r in &rows {
        assert_eq!(r.len(), header.len());
    }
    assert_eq!(rows[0][44], "1");
    assert_eq!(rows[1][44], "0");
    assert_eq!(rows[2][44], "");
    let r0: Vec<f64> = rows[0][..44].iter().map(|s| s.parse().unwrap()).collect();
    assert_eq!(r0[0], 152743.0);
    assert_eq!(r0[1], 1485.0);
    assert!((r0[11] - 2.0).abs() < 1e-9); // gyro bias x 2 deg/h
    assert!((r0[14] + 125.0).abs() < 1e-9); // accel bias x −125 mGal
    assert!((r0[17] - 150.0).abs() < 1e-9);
    assert!((r0[22] + 50.0).abs() < 1e-9);
    for (k, b) in expected[1..].iter().enumerate() {
        assert!((r0[23 + k] - b).abs() < 1e-9, "sigma column {k}");
    }
    let n0: Vec<f64> = parse(lines[0], ' ');
    for k in 2..11 {
        assert_eq!(r0[k], n0[k], "csv and nav column {k}");
    }
}

#[test]
fn output_writer_pva_first_in_std_whatever_the_layout_order() {
    let dir = tempfile::tempdir().unwrap();
    let cols = StateColumns::new(vec![
        BlockColumns::new("att", 3, OutputUnit::RadianAsDeg),
        BlockColumns::new("odo_scale", 1, OutputUnit::UnitlessAsPpm),
        BlockColumns::new("vel", 3, OutputUnit::MetrePerSecond),
        BlockColumns::new("pos", 3, OutputUnit::Metre),
    ]);
    assert_eq!(cols.total_dim(), 10);
    assert_eq!(cols.extra_dim(), 1);
    let mut w = SolutionWriter::create(dir.path(), cols).unwrap();
    let p = pva(0);
    let s = [1f64.to_radians(), 2f64.to_radians(), 3f64.to_radians(), 5e-6, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0];
    let rec = SolutionRecord {
        t_s: 604_800.0 * 1485.0 + 10.5,
        gps_week: 1485,
        pva: &p,
        rpy_rad: Vector3::zeros(),
        extra_values: &[0.01],
        sigma: &s,
        is_static: None,
    };
    w.write(&rec).unwrap();

    // Layout errors are reported, not panics.
    let bad = SolutionRecord { sigma: &s[..9], ..rec };
    assert!(matches!(w.write(&bad), Err(OutputError::Layout { what: "sigma", expected: 10, got: 9 })));
    let bad = SolutionRecord { extra_values: &[], ..rec };
    assert!(matches!(w.write(&bad), Err(OutputError::Layout { what: "extra_values", .. })));

    let paths = w.finish().unwrap();
    assert_eq!(paths.records, 1);
    let std = std::fs::read_to_string(&paths.std).unwrap();
    let v = parse(std.lines().next().unwrap(), ' ');
    let expected = [10.5, 7.0, 8.0, 9.0, 4.0, 5.0, 6.0, 1.0, 2.0, 3.0, 5.0];
    assert_eq!(v.len(), expected.len());
    for (a, b) in v.iter().zip(expected) {
        assert!((a - b).abs() < 1e-9, "{v:?}");
    }
    let csv = std::fs::read_to_string(paths.csv.as_ref().unwrap()).unwrap();
    let header = csv.lines().next().unwrap();
    assert!(header.contains(",odo_scale_ppm,sigma_pos_n_m,"), "{header}");
    assert!(header.ends_with(",sigma_odo_scale_ppm,static"), "{header}");
    let row: Vec<&str> = csv.lines().nth(1).unwrap().split(',').collect();
    assert_eq!(row[0], format!("{:.6}", 604_800.0 * 1485.0 + 10.5));
    assert_eq!(row[11], "10000.000", "{row:?}");
}

#[test]
fn output_unit_scales_and_labels() {
    assert!((OutputUnit::RadPerSecAsDegPerHour.scale() * DEG_PER_H - 1.0).abs() < 1e-12);
    assert!((OutputUnit::MPerS2AsMilliGal.scale() * 1e-5 - 1.0).abs() < 1e-12);
    assert_eq!(OutputUnit::UnitlessAsPpm.scale(), 1e6);
    assert!((OutputUnit::RadianAsDeg.scale() - 180.0 / PI).abs() < 1e-12);
    assert_eq!(OutputUnit::RadPerSecAsDegPerHour.label(), "deg/h");
    assert_eq!(OutputUnit::MPerS2AsMilliGal.label(), "mGal");
    assert_eq!(OutputUnit::Unitless.csv_suffix(), "");
    let b = BlockColumns::new("lever_arm", 3, OutputUnit::Metre);
    assert_eq!(b.column_name("sigma_", 2), "sigma_lever_arm_z_m");
    let b = BlockColumns::new("misc", 2, OutputUnit::Unitless);
    assert_eq!(b.column_name("", 1), "misc_1");
}

#[test]
fn output_errors_name_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let blocker = dir.path().join("not_a_dir");
    std::fs::write(&blocker, b"x").unwrap();
    let err = SolutionWriter::create(&blocker.join("run"), StateColumns::pva()).err().unwrap();
    assert!(err.to_string().contains("not_a_dir"), "{err}");
}

#[test]
fn output_summary_json_round_trip() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("sub").join("summary.json");
    let value = serde_json::json!({"name": "run", "rmse": 1.5, "nan": f64::NAN});
    write_summary_json(&path, &value).unwrap();
    let text = std::fs::read_to_string(&path).unwrap();
    assert!(text.ends_with('\n'));
    let back: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert_eq!(back["rmse"], 1.5);
    assert!(back["nan"].is_null());
}

/// The NHC mount misalignment (`nhc_mount`, pitch and yaw) is printed in degrees, its columns
/// named with the axis and the unit.
#[test]
fn output_nhc_mount_columns_in_degrees() {
    let mut layout = estimator_core::StateLayout::new();
    for (name, dim) in [("pos", 3), ("vel", 3), ("att", 3), (measurements::nhc::MOUNT_BLOCK, 2)] {
        layout.add(name, dim).unwrap();
    }
    let cols = crate::run::state_columns(&layout);
    let mount = &cols.blocks[3];
    assert_eq!(mount.unit, OutputUnit::RadianAsDeg);
    assert_eq!(mount.column_name("", 0), "nhc_mount_pitch_deg");
    assert_eq!(mount.column_name("sigma_", 1), "sigma_nhc_mount_yaw_deg");

    let dir = tempfile::tempdir().unwrap();
    let mut w = SolutionWriter::create(dir.path(), cols).unwrap();
    let p = pva(0);
    let mut s = [0.1; 11];
    s[9] = 2f64.to_radians();
    s[10] = 0.5f64.to_radians();
    let rec = SolutionRecord {
        t_s: 10.0,
        gps_week: 1485,
        pva: &p,
        rpy_rad: Vector3::zeros(),
        extra_values: &[1f64.to_radians(), -3f64.to_radians()],
        sigma: &s,
        is_static: None,
    };
    w.write(&rec).unwrap();
    let paths = w.finish().unwrap();
    let csv = std::fs::read_to_string(paths.csv.as_ref().unwrap()).unwrap();
    let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    let row: Vec<&str> = csv.lines().nth(1).unwrap().split(',').collect();
    let at = |name: &str| {
        let k = header.iter().position(|h| *h == name).unwrap_or_else(|| panic!("{name} in {header:?}"));
        row[k].parse::<f64>().unwrap()
    };
    assert!((at("nhc_mount_pitch_deg") - 1.0).abs() < 1e-6);
    assert!((at("nhc_mount_yaw_deg") + 3.0).abs() < 1e-6);
    assert!((at("sigma_nhc_mount_pitch_deg") - 2.0).abs() < 1e-6);
    assert!((at("sigma_nhc_mount_yaw_deg") - 0.5).abs() < 1e-6);
}
