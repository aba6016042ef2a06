//! KF-GINS compatibility: the Kingston drive converted to KF-GINS's own file formats (IMU
//! increments in FRD, 7-column GNSS with ellipsoidal heights, kf-gins.yaml) runs unchanged
//! through `navfuse run CONFIG` and gives the same accuracy as the native scenario.

use navfuse::scenarios::{self, evaluation, RunOptions};
use std::fmt::Write as _;
use std::path::Path;
use std::process::Command;

fn write_kfgins_dataset(dir: &Path) {
    let loaded = scenarios::load_scenario(Path::new("scenarios/kingston/kfgins-parity.yaml")).unwrap();
    let data = &loaded.scenario.data;
    let (imu, _) = scenarios::readers::load_imu(&data.imu, &loaded.resolve(&data.imu.path)).unwrap();
    let mut text = String::new();
    for s in &imu {
        let (a, v) = (s.dtheta_rad, s.dvel_mps);
        writeln!(
            text,
            "{:.6} {:.12e} {:.12e} {:.12e} {:.12e} {:.12e} {:.12e}",
            s.t_s, a.x, a.y, a.z, v.x, v.y, v.z
        )
        .unwrap();
    }
    std::fs::write(dir.join("IMU.txt"), text).unwrap();
    let g = data.gnss.as_ref().unwrap();
    let (fixes, _) = scenarios::readers::load_gnss(g, &loaded.resolve(&g.path)).unwrap();
    let mut text = String::new();
    for f in &fixes {
        writeln!(
            text,
            "{:.3} {:.10} {:.10} {:.4} {:.4} {:.4} {:.4}",
            f.t_s,
            f.pos.lat_rad.to_degrees(),
            f.pos.lon_rad.to_degrees(),
            f.pos.h_m,
            f.pos_std_m.x,
            f.pos_std_m.y,
            f.pos_std_m.z
        )
        .unwrap();
    }
    std::fs::write(dir.join("GNSS.txt"), text).unwrap();
    let r = data.reference.as_ref().unwrap();
    let (reference, _) = scenarios::readers::load_reference(r, &loaded.resolve(&r.path)).unwrap();
    let mut text = String::new();
    for p in &reference {
        let (v, a) = (p.vel_n.unwrap(), p.rpy_rad.unwrap() * navfuse::ins::units::DEG_PER_RAD);
        writeln!(
            text,
            "1485 {:.3} {:.10} {:.10} {:.4} {:.4} {:.4} {:.4} {:.6} {:.6} {:.6}",
            p.t_s,
            p.pos.lat_rad.to_degrees(),
            p.pos.lon_rad.to_degrees(),
            p.pos.h_m,
            v.x,
            v.y,
            v.z,
            a.x,
            a.y,
            a.z
        )
        .unwrap();
    }
    std::fs::write(dir.join("truth.nav"), text).unwrap();
    let config = "\
# KF-GINS configuration file, written as KF-GINS users write it
imupath: \"./IMU.txt\"
gnsspath: \"./GNSS.txt\"
outputpath: \"./result\"
imudatalen: 7
imudatarate: 10
starttime: 152143.09
endtime: -1
initpos: [ 44.2324907396, -76.4664920036, 39.9407 ]
initvel: [ -0.00186, 0.00294, -0.00015 ]
initatt: [ -0.226226, -0.320468, 199.718397 ]
initgyrbias: [ 0, 0, 0 ]
initaccbias: [ 0, 0, 0 ]
initgyrscale: [ 0, 0, 0 ]
initaccscale: [ 0, 0, 0 ]
initposstd: [ 1.0, 1.0, 2.0 ]
initvelstd: [ 0.05, 0.05, 0.05 ]
initattstd: [ 0.1, 0.1, 0.5 ]
imunoise:
  arw: [0.15, 0.15, 0.15]
  vrw: [0.12, 0.12, 0.12]
  gbstd: [1.0, 1.0, 1.0]
  abstd: [1000.0, 1000.0, 1000.0]
  gsstd: [300.0, 300.0, 300.0]
  asstd: [300.0, 300.0, 300.0]
  corrtime: 1.0
antlever: [ 0.0, 0.0, 0.0 ]
";
    std::fs::write(dir.join("kf-gins.yaml"), config).unwrap();
    std::fs::create_dir_all(dir.join("result")).unwrap();
}

#[test]
fn kfgins_config_and_files_run_unchanged_with_kfgins_accuracy() {
    let Some(_) = data_location::drive_for_test("kingston2008-navinst") else { return };
    let dir = tempfile::tempdir().unwrap();
    write_kfgins_dataset(dir.path());
    // Run from the dataset's directory, as KF-GINS users do (paths are relative to it), with
    // no --out: the results go to the configuration's outputpath.
    let out = Command::new(env!("CARGO_BIN_EXE_navfuse"))
        .current_dir(dir.path())
        .args(["run", "kf-gins.yaml"])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "navfuse failed: {stderr}");
    let nav = dir.path().join("result/solution.nav");
    // The same configuration named by a relative path from its parent directory.
    let parent = dir.path().parent().unwrap();
    let rel = dir.path().file_name().unwrap().to_str().unwrap();
    let out2 = Command::new(env!("CARGO_BIN_EXE_navfuse"))
        .current_dir(parent)
        .args(["run", &format!("{rel}/kf-gins.yaml"), "--out", &format!("{rel}/result2")])
        .output()
        .unwrap();
    assert!(out2.status.success(), "relative config path: {}", String::from_utf8_lossy(&out2.stderr));
    let sol = evaluation::read_nav_solution(&nav).unwrap();
    let loaded = scenarios::load_scenario(Path::new("scenarios/kingston/kfgins-parity.yaml")).unwrap();
    let src = loaded.scenario.data.reference.clone().unwrap();
    let (reference, _) = scenarios::readers::load_reference(&src, &loaded.resolve(&src.path)).unwrap();
    let m = evaluation::evaluate_nav(&sol, None, reference);
    // KF-GINS on these inputs: 2.20 m / 1.62 m; within 5 % of it.
    assert!(m.horizontal_rmse_m <= 2.20 * 1.05, "horizontal {}", m.horizontal_rmse_m);
    assert!(m.vertical_rmse_m <= 1.62 * 1.05, "vertical {}", m.vertical_rmse_m);

    // Same numbers as the native text-format scenario (the formats carry the same data).
    let native = scenarios::run(&loaded, RunOptions::default()).unwrap();
    let n = native.navfuse.unwrap();
    assert!(
        (n.horizontal_rmse_m - m.horizontal_rmse_m).abs() < 0.01,
        "{} vs {}",
        n.horizontal_rmse_m,
        m.horizontal_rmse_m
    );

    // `navfuse eval` scores the written solution against a KF-GINS truth file.
    let out = Command::new(env!("CARGO_BIN_EXE_navfuse"))
        .current_dir(dir.path())
        .args(["eval", "--solution", "result/solution.nav", "--reference", "truth.nav"])
        .output()
        .unwrap();
    let table = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(table.contains(&format!("{:.3}", m.horizontal_rmse_m)), "{table}");

    // `import-kfgins` prints a scenario that loads and names the same lever arm.
    let out = Command::new(env!("CARGO_BIN_EXE_navfuse"))
        .current_dir(dir.path())
        .args(["import-kfgins", "kf-gins.yaml"])
        .output()
        .unwrap();
    assert!(out.status.success());
    let yaml = String::from_utf8(out.stdout).unwrap();
    std::fs::write(dir.path().join("imported.yaml"), &yaml).unwrap();
    let imported = scenarios::load_scenario(&dir.path().join("imported.yaml")).unwrap();
    assert_eq!(imported.scenario.measurements.len(), 1);
    assert_eq!(imported.scenario.time.start_s, Some(152143.09));
}
