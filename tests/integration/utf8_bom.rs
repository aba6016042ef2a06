//! A UTF-8 byte-order mark (issue 12, "slow or unclear"): a Kingston run whose IMU and GNSS
//! files (copies) start with a BOM gives the same solution, byte for byte, as without.

use crate::fault_injection;

use fault_injection::{clean, run_on_copy};

const SCENARIO: &str = "scenarios/kingston/default.yaml";

#[test]
fn a_bom_at_the_start_of_the_imu_and_gnss_files_changes_nothing() {
    let plain_dir = tempfile::tempdir().unwrap();
    let Some(plain) = run_on_copy(plain_dir.path(), SCENARIO, &clean, "") else { return };
    let bom = |name: &str, text: String| match name {
        "imu_10hz.txt" | "gnss_bestgps_1hz.txt" => format!("\u{feff}{text}"),
        _ => text,
    };
    let bom_dir = tempfile::tempdir().unwrap();
    let with_bom = run_on_copy(bom_dir.path(), SCENARIO, &bom, "").unwrap();
    for f in ["imu_10hz.txt", "gnss_bestgps_1hz.txt"] {
        let head = std::fs::read(bom_dir.path().join(f)).unwrap();
        assert_eq!(&head[..3], b"\xEF\xBB\xBF", "{f} of the copy starts with a BOM");
    }
    let (a, b) = (plain.summary.imu_epochs, with_bom.summary.imu_epochs);
    assert!(a > 30_000, "{a} IMU epochs");
    assert_eq!(a, b, "IMU epochs");
    let fixes = |r: &fault_injection::FaultRun| r.summary.measurements[0].accepted;
    assert_eq!(fixes(&plain), fixes(&with_bom), "GNSS fixes accepted");
    for f in ["solution.nav", "solution_std.txt"] {
        let x = std::fs::read(plain_dir.path().join("out").join(f)).unwrap();
        let y = std::fs::read(bom_dir.path().join("out").join(f)).unwrap();
        assert!(!x.is_empty(), "{f} is empty");
        assert!(x == y, "{f} differs with a BOM ({} vs {} bytes)", x.len(), y.len());
    }
    let (ra, rb) = (plain.rmse(|_| true), with_bom.rmse(|_| true));
    eprintln!(
        "{a} IMU epochs, {} fixes accepted, horizontal RMSE {ra:.3} m with and without a BOM",
        fixes(&plain)
    );
    assert!(ra < 5.0 && ra == rb, "horizontal RMSE {ra} m without, {rb} m with a BOM");
}
