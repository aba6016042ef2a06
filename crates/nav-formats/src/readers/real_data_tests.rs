//! Tests on the recorded drives of the shared data folder (`../shared/data/` beside the
//! repository, or `NAVFUSE_DATA`; see `data/README.md`). A test whose drive is missing says it
//! was skipped, and fails under `CI=true`.

use std::path::PathBuf;

use ins_models::units::STANDARD_GRAVITY_MPS2;
use nalgebra::Vector3;

use super::*;

/// The file `rel` (`drive/file`) of the shared data folder; returns from the test (skipped)
/// when the drive is not there.
macro_rules! data {
    ($rel:expr) => {
        match drive_file($rel) {
            Some(p) => p,
            None => return,
        }
    };
}

fn drive_file(rel: &str) -> Option<PathBuf> {
    let (drive, file) = rel.split_once('/').expect("drive/file");
    data_location::drive_for_test(drive).map(|d| d.join(file))
}

fn yaml<T: serde::de::DeserializeOwned>(text: &str) -> T {
    crate::yaml::from_str(text).unwrap_or_else(|e| panic!("{e}"))
}

fn ok<T>(r: Result<T, ReadError>) -> T {
    r.unwrap_or_else(|e| panic!("{e}"))
}

const KINGSTON_IMU: &str = "format: text\npath: kingston2008-navinst/imu_10hz.txt\nrate_hz: 10\n\
    time_column: 0\ngyro_columns: [1, 2, 3]\naccel_columns: [4, 5, 6]\ngyro_unit: rad_per_s\n\
    accel_unit: m_per_s2\naxes: rfu\n";

#[test]
fn readers_real_kingston_imu() {
    let src: ImuSource = yaml(KINGSTON_IMU);
    let mut r = ok(ImuReader::open(&src, &data!("kingston2008-navinst/imu_10hz.txt")));
    let mut n = 0usize;
    let mut first = None;
    let mut last = None;
    let mut f_sum = Vector3::zeros();
    let mut w_sum = Vector3::zeros();
    let mut n_static = 0usize;
    for s in r.by_ref() {
        let s = ok(s);
        if first.is_none() {
            first = Some(s);
        }
        // Static for the first 528 s: average over the first 40 s.
        if s.t_s < 152_183.0 {
            f_sum += s.specific_force_mps2();
            w_sum += s.omega_radps();
            n_static += 1;
        }
        assert!((s.dt_s - 0.1).abs() < 1e-6, "dt {} at {}", s.dt_s, s.t_s);
        last = Some(s);
        n += 1;
    }
    assert_eq!(n, 35_305);
    assert!(r.warnings().is_empty(), "{:?}", r.warnings());
    let first = first.unwrap_or_else(|| panic!("no sample"));
    let last = last.unwrap_or_else(|| panic!("no sample"));
    assert!((first.t_s - 152_143.09).abs() < 1e-9);
    assert!((last.t_s - 155_673.49).abs() < 1e-6);
    // First line: wx wy wz = 8.552720344e-05 -0.0004079818275 -4.01886217e-05 (RFU), fx fy fz =
    // 0.03798168172 -0.06118521072 9.814637732. FRD: forward = y, right = x, down = −z.
    assert!((first.dtheta_rad.x - (-0.0004079818275 * 0.1)).abs() < 1e-15);
    assert!((first.dtheta_rad.y - 8.552720344e-05 * 0.1).abs() < 1e-15);
    assert!((first.dvel_mps.z - (-9.814637732 * 0.1)).abs() < 1e-12);
    let f = f_sum / n_static as f64;
    let w = w_sum / n_static as f64;
    // At rest f_body ≈ (≈0, ≈0, −g); SOURCE.md: f_rfu = (0.045, −0.059, 9.805).
    assert!(f.x.abs() < 0.1 && f.y.abs() < 0.1, "{f:?}");
    assert!((f.z + 9.805).abs() < 0.02, "{f:?}");
    // Pitch and roll from the accelerometers agree with INSPVA (−0.320°, −0.226°) to 0.1°.
    let g = f.norm();
    let pitch = (f.x / g).asin().to_degrees();
    let roll = (-f.y / g).asin().to_degrees();
    assert!((pitch + 0.320).abs() < 0.1, "pitch {pitch}");
    assert!((roll + 0.226).abs() < 0.1, "roll {roll}");
    // Static |ω| about the Earth rate (6.9e-5 vs 7.29e-5 rad/s).
    assert!(w.norm() > 3e-5 && w.norm() < 1.2e-4, "{w:?}");
}

#[test]
fn readers_real_rtklib_imu() {
    let src: ImuSource = yaml(
        "format: text\npath: x\nrate_hz: 100\ngyro_columns: [4, 5, 6]\naccel_columns: [1, 2, 3]\n\
         gyro_unit: rad_per_s\naccel_unit: m_per_s2\nsensor_to_body:\n  - [-0.98866, -0.09259, 0.11823]\n\
         \x20 - [-0.09324, 0.99564, 0.0]\n  - [-0.11772, -0.01102, -0.99299]\n",
    );
    let (imu, warnings) = ok(load_imu(&src, &data!("rtklibexplorer-drive0708/imu_gpst_100hz.txt")));
    assert_eq!(imu.len(), 54_860);
    assert!(warnings.is_empty(), "{warnings:?}");
    assert!((imu[0].t_s - 243_261.854).abs() < 1e-9);
    assert!((imu[0].dt_s - 0.01).abs() < 1e-12);
    assert!((imu[imu.len() - 1].t_s - 243_810.585).abs() < 1e-6);
    assert!(imu.iter().all(|s| s.dt_s > 0.007 && s.dt_s < 0.012));
    // Static start (about 36 s): f_body ≈ (0.000, 0.020, −1.013) g.
    let stat: Vec<_> = imu.iter().filter(|s| s.t_s < imu[0].t_s + 30.0).collect();
    let f = stat.iter().fold(Vector3::zeros(), |a, s| a + s.specific_force_mps2()) / stat.len() as f64;
    let f_g = f / STANDARD_GRAVITY_MPS2;
    assert!(f_g.x.abs() < 0.01, "{f_g:?}");
    assert!((f_g.y - 0.020).abs() < 0.01, "{f_g:?}");
    assert!((f_g.z + 1.013).abs() < 0.01, "{f_g:?}");
}

#[test]
fn readers_real_kingston_gnss() {
    let src: GnssSource = yaml(
        "format: text\npath: x\nheight: msl\nundulation_m: -34.10\ntime_column: 0\nlat_column: 1\n\
         lon_column: 2\nheight_column: 3\npos_std_columns: [4, 5, 6]\nvel_columns: [7, 8, 9]\nvel_frame: enu\n",
    );
    let (fixes, warnings) = ok(load_gnss(&src, &data!("kingston2008-navinst/gnss_bestgps_1hz.txt")));
    assert_eq!(fixes.len(), 3532);
    let f = fixes[0];
    assert_eq!(f.t_s, 152_142.0);
    assert!((f.pos.lat_rad.to_degrees() - 44.2324914120).abs() < 1e-10);
    assert!((f.pos.lon_rad.to_degrees() + 76.4664945684).abs() < 1e-10);
    assert!((f.pos.h_m - (73.6865 - 34.10)).abs() < 1e-9);
    assert_eq!(f.pos_std_m, Vector3::new(1.50680, 1.49280, 3.50620));
    // vn ve vu = −0.01919 0.00208 −0.02760 → NED down = +0.02760.
    assert_eq!(f.vel_n, Some(Vector3::new(-0.01919, 0.00208, 0.02760)));
    assert!(f.vel_std_mps.is_none());
    assert_eq!(fixes[fixes.len() - 1].t_s, 155_673.0);
    assert_eq!(warnings.len(), 1, "{warnings:?}");
    assert!(warnings[0].message.contains("velocity without standard deviation"));
}

#[test]
fn readers_real_kingston_truth_and_speed() {
    let src: ReferenceSource = yaml(
        "format: text\npath: x\ntime_column: 0\nlat_column: 1\nlon_column: 2\nheight_column: 3\n\
         vel_columns: [4, 5, 6]\nvel_frame: enu\nrpy_columns: [7, 8, 9]\nyaw_convention: azimuth_0_360\n",
    );
    let (truth, w) = ok(load_reference(&src, &data!("kingston2008-navinst/truth_inspva_1hz.txt")));
    assert!(w.is_empty());
    assert_eq!(truth.len(), 3530);
    let t = truth[0];
    assert_eq!(t.t_s, 152_143.0);
    assert!((t.pos.lat_rad.to_degrees() - 44.2324907400).abs() < 1e-10);
    assert!((t.pos.h_m - 39.9407).abs() < 1e-9);
    assert_eq!(t.vel_n, Some(Vector3::new(-0.00167, 0.00247, -0.00005)));
    let rpy = t.rpy_rad.unwrap_or_default().map(f64::to_degrees);
    assert!((rpy.x + 0.225982).abs() < 1e-9 && (rpy.y + 0.320458).abs() < 1e-9);
    assert!((rpy.z - (199.718183 - 360.0)).abs() < 1e-9);
    assert_eq!(truth[truth.len() - 1].t_s, 155_672.0);
    // The source's initial state at sow 152743: lat 44.2326882546, azimuth 28.324.
    let p = truth.iter().find(|p| p.t_s == 152_743.0).unwrap_or_else(|| panic!("no 152743"));
    assert!((p.pos.lat_rad.to_degrees() - 44.2326882546).abs() < 1e-9);
    assert!((p.rpy_rad.unwrap_or_default().z.to_degrees() - 28.324).abs() < 1e-3);

    let sp: SpeedSource = yaml("format: text\npath: x\n");
    let speed = ok(load_speed(&sp, &data!("kingston2008-navinst/odo_obd2_1hz.txt")));
    assert_eq!(speed.len(), 3532);
    assert_eq!((speed[0].t_s, speed[0].speed_mps), (152_142.0, 0.0));
    let vmax = speed.iter().map(|s| s.speed_mps).fold(0.0, f64::max);
    assert!(vmax > 10.0 && vmax < 20.0, "{vmax}");
}

#[test]
fn readers_real_rtklib_pos() {
    let pos = ok(read_rtklib_pos(&data!("rtklibexplorer-drive0708/original/gnss_1934_sf.pos")));
    assert_eq!(pos.time_system, rtklib::RtkTimeSystem::Gpst);
    assert_eq!(pos.first_week, 2374);
    assert_eq!(pos.epochs.len(), 2197);
    let e = pos.epochs[0];
    assert!((e.sow - 243_258.499).abs() < 1e-6 && (e.t_s - 243_258.499).abs() < 1e-6);
    assert!((pos.epochs[2196].sow - 243_807.499).abs() < 1e-6);
    assert!((e.pos.lat_rad.to_degrees() - 40.0966268).abs() < 1e-10);
    assert!((e.pos.h_m - 1601.474).abs() < 1e-9);
    assert_eq!((e.quality, e.ns), (1, 21));
    assert_eq!(e.pos_std_m, Vector3::new(0.0098995, 0.0098995, 0.01));
    // vn ve vu = 0.01 −0.002 0.009 → NED (0.01, −0.002, −0.009).
    assert_eq!(e.vel_n, Some(Vector3::new(0.01, -0.002, -0.009)));
    assert_eq!(e.vel_std_mps, Some(Vector3::new(0.0586899, 0.0586899, 0.0586899)));
    assert_eq!(pos.epochs.iter().filter(|e| e.quality == 1).count(), 2189);
    assert_eq!(pos.epochs.iter().filter(|e| e.quality == 2).count(), 8);
    assert!(pos.epochs.windows(2).all(|w| (w[1].t_s - w[0].t_s - 0.25).abs() < 1e-6));

    // As a GNSS source with a Q filter; as a reference.
    let src: GnssSource = yaml("format: rtklib_pos\npath: x\nmax_quality: 1\n");
    let (fixes, warnings) = ok(load_gnss(&src, &data!("rtklibexplorer-drive0708/original/gnss_1934_sf.pos")));
    assert_eq!(fixes.len(), 2189);
    assert!(warnings.iter().any(|w| w.message.starts_with("8 epoch(s) dropped")), "{warnings:?}");
    // sdn 0.0099 < floor 0.01 is raised silently.
    assert_eq!(fixes[0].pos_std_m, Vector3::new(0.01, 0.01, 0.01));
    let rsrc: ReferenceSource = yaml("format: rtklib_pos\npath: x\n");
    let (refs, _) = ok(load_reference(&rsrc, &data!("rtklibexplorer-drive0708/original/gnss_1934_sf.pos")));
    assert_eq!(refs.len(), 2197);
}

#[test]
fn readers_real_rtklib_txt_matches_pos() {
    let pos = ok(read_rtklib_pos(&data!("rtklibexplorer-drive0708/original/gnss_1934_sf.pos")));
    let src: GnssSource = yaml(
        "format: text\npath: x\nweek_column: 0\ntime_column: 1\nlat_column: 2\nlon_column: 3\nheight_column: 4\n\
         quality_column: 5\npos_std_columns: [7, 8, 9]\nvel_columns: [10, 11, 12]\nvel_frame: enu\n\
         vel_std_columns: [13, 14, 15]\n",
    );
    let (fixes, warnings) = ok(load_gnss(&src, &data!("rtklibexplorer-drive0708/gnss_rtk_4hz.txt")));
    assert!(warnings.is_empty(), "{warnings:?}");
    assert_eq!(fixes.len(), 2197);
    for (f, e) in fixes.iter().zip(&pos.epochs) {
        assert!((f.t_s - e.t_s).abs() < 1e-6);
        assert_eq!(f.pos, e.pos);
        assert_eq!(f.vel_n, e.vel_n);
        assert_eq!(f.quality, Some(e.quality));
    }
    let rsrc: ReferenceSource = yaml(
        "format: text\npath: x\nweek_column: 0\ntime_column: 1\nlat_column: 2\nlon_column: 3\nheight_column: 4\n\
         vel_columns: [10, 11, 12]\nvel_frame: enu\n",
    );
    let (refs, _) = ok(load_reference(&rsrc, &data!("rtklibexplorer-drive0708/gnss_rtk_4hz.txt")));
    assert_eq!(refs.len(), 2197);
    assert!((refs[0].t_s - 243_258.499).abs() < 1e-9);
    assert_eq!(refs[0].vel_n, Some(Vector3::new(0.01, -0.002, -0.009)));
    assert!(refs[0].rpy_rad.is_none());
}

#[test]
fn readers_imu_kfgins_and_errors() {
    use std::io::Cursor;
    let src: ImuSource = yaml("format: kfgins\npath: x\nrate_hz: 200\n");
    let text = "456300.000 1e-5 2e-5 3e-5 0.01 0.02 -0.049 9\n456300.005 1e-5 2e-5 3e-5 0.01 0.02 -0.049\n\
                456300.020 1e-5 2e-5 3e-5 0.01 0.02 -0.049\n";
    let mut r =
        ok(ImuReader::from_reader(&src, Path::new("imu.txt"), Box::new(Cursor::new(text.to_string()))));
    let v: Vec<_> = r.by_ref().map(ok).collect();
    assert_eq!(v.len(), 3);
    assert_eq!(v[0].dt_s, 0.005);
    assert_eq!(v[0].dtheta_rad, Vector3::new(1e-5, 2e-5, 3e-5));
    // A 0.015 s interval at 200 Hz is a gap: the sample covers its nominal 0.005 s and the
    // run bridges the 0.010 s before it (crate::imu_gaps).
    assert!((v[2].dt_s - 0.005).abs() < 1e-12, "{}", v[2].dt_s);
    assert_eq!(v[2].t_s, 456300.020);
    assert_eq!(r.warnings().len(), 1);
    assert!(r.warnings()[0].message.starts_with("1 IMU interval"), "{:?}", r.warnings());
    assert_eq!(r.warnings()[0].line, Some(3));

    // No rate: first dt from the first interval.
    let src2: ImuSource = yaml("format: kfgins\npath: x\n");
    let mut r =
        ok(ImuReader::from_reader(&src2, Path::new("imu.txt"), Box::new(Cursor::new(text.to_string()))));
    let v: Vec<_> = r.by_ref().map(ok).collect();
    assert_eq!(v.len(), 3);
    assert!((v[0].dt_s - 0.005).abs() < 1e-9);

    let cases = [
        ("1 0 0 0 0 0 0\n1 0 0 0 0 0 0\n", "imu.txt:2: duplicate time"),
        ("1 0 0 0 0 0 0\n0.5 0 0 0 0 0 0\n", "time goes backwards: 0.5 s after 1 s at line 1"),
        ("1 0 0 0 0 0\n", "imu.txt:1: too few columns: expected at least 7"),
        ("1 0 0 abc 0 0 0\n", "imu.txt:1: column 'dtheta_z': not a number: \"abc\""),
        ("1 0 0 0 0 inf 0\n", "column 'dvel_y': not a finite number"),
    ];
    for (text, want) in cases {
        let mut r =
            ok(ImuReader::from_reader(&src, Path::new("imu.txt"), Box::new(Cursor::new(text.to_string()))));
        let err = r.by_ref().find_map(Result::err).map(|e| e.to_string()).unwrap_or_default();
        assert!(err.contains(want), "{err:?} should contain {want:?}");
        assert!(r.next().is_none());
    }

    // Generic CSV, deg/s and g, with a header line.
    let csv: ImuSource = yaml(
        "format: text\npath: x\nrate_hz: 100\nheader_lines: 1\ntime_column: 6\ngyro_columns: [3, 4, 5]\n\
         accel_columns: [0, 1, 2]\ngyro_unit: deg_per_s\naccel_unit: g\naxes: flu\n",
    );
    let text = "ax,ay,az,gx,gy,gz,t\r\n0,0,1,0,0,90,10.00\r\n0,0,1,0,0,90,10.01\r\n";
    let v: Vec<_> =
        ok(ImuReader::from_reader(&csv, Path::new("imu.csv"), Box::new(Cursor::new(text.to_string()))))
            .map(ok)
            .collect();
    assert_eq!(v.len(), 2);
    // flu: z up → body down negated; 90 deg/s over 0.01 s about up = −π/2·0.01 about down.
    assert!((v[1].dtheta_rad.z + std::f64::consts::FRAC_PI_2 * 0.01).abs() < 1e-12);
    assert!((v[1].dvel_mps.z + STANDARD_GRAVITY_MPS2 * 0.01).abs() < 1e-12);
}

#[test]
fn readers_load_errors_name_the_file() {
    let src: GnssSource = yaml("format: kfgins\npath: x\n");
    let e =
        load_gnss(&src, Path::new("/nonexistent/gnss.txt")).err().map(|e| e.to_string()).unwrap_or_default();
    assert!(e.starts_with("/nonexistent/gnss.txt: cannot open"), "{e}");
    let bad: GnssSource = yaml("format: kfgins\npath: x\nheight: msl\n");
    let e = load_gnss(&bad, Path::new("g.txt")).err().map(|e| e.to_string()).unwrap_or_default();
    assert!(e.contains("undulation_m"), "{e}");
}

#[test]
fn readers_gnss_floor_warning() {
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let p = dir.path().join("g.txt");
    std::fs::write(&p, "1 30 114 20 0 0 0\n2 30 114 20 0.5 0.5 1\n3 30 114 20 0 1 1\n")
        .unwrap_or_else(|e| panic!("{e}"));
    let src: GnssSource = yaml("format: kfgins\npath: x\npos_std_floor_m: 0.1\n");
    let (fixes, warnings) = ok(load_gnss(&src, &p));
    assert_eq!(fixes[0].pos_std_m, Vector3::new(0.1, 0.1, 0.1));
    assert_eq!(fixes[2].pos_std_m, Vector3::new(0.1, 1.0, 1.0));
    assert_eq!(warnings.len(), 1);
    assert_eq!(warnings[0].line, Some(1));
    assert!(warnings[0].message.starts_with("2 epoch(s) with a zero position std"), "{warnings:?}");
}
