//! A GNSS file that turns bad while the run streams it stops the run with its file and line
//! (`scenarios::streams`: the GNSS file is read in blocks during the run, not only at attach).
//! Here rather than in `scenarios` because it needs a simulated drive.

use simulator::{simulate, SimulationConfig};

#[test]
fn a_read_error_during_the_run_stops_it_with_file_and_line() {
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let mut cfg = SimulationConfig::icm20602_drive_1800s();
    cfg.trajectory.segments.truncate(3);
    // 10 Hz GNSS: the file is longer than the readers' first block, so the change below is
    // read during the run.
    if let Some(g) = cfg.gnss.as_mut() {
        g.rate_hz = 10.0;
    }
    let sim = simulate(&cfg, dir.path()).unwrap_or_else(|e| panic!("{e}"));
    let gnss = sim.gnss_path.clone().unwrap_or_else(|| panic!("no GNSS file"));
    let mut loaded = scenarios::load_scenario(&sim.scenario_path).unwrap_or_else(|e| panic!("{e}"));
    loaded.scenario.output.dir = None;
    let text = std::fs::read_to_string(&gnss).unwrap_or_else(|e| panic!("{e}"));
    let lines: Vec<&str> = text.lines().collect();
    // Line 1001 (beyond the first 64 KiB read at attach) gets a NaN latitude once the run
    // has started.
    let bad_line = 1001;
    let offset: usize = lines.iter().take(bad_line - 1).map(|l| l.len() + 1).sum();
    assert!(offset > 70_000 && lines.len() > bad_line + 100, "{offset} B");
    let changed: String = lines
        .iter()
        .enumerate()
        .map(|(k, l)| {
            if k + 1 == bad_line {
                let mut cols: Vec<&str> = l.split_ascii_whitespace().collect();
                cols[1] = "nan";
                cols.join(" ") + "\n"
            } else {
                format!("{l}\n")
            }
        })
        .collect();
    let mut done = false;
    let path = gnss.clone();
    let opts = scenarios::RunOptions {
        progress: Some(Box::new(move |_| {
            if !done {
                std::fs::write(&path, &changed).unwrap_or_else(|e| panic!("{e}"));
                done = true;
            }
        })),
        ..Default::default()
    };
    let e = scenarios::run(&loaded, opts).err().map(|e| e.to_string()).unwrap_or_default();
    assert!(e.contains(&format!("gnss.txt:{bad_line}")) && e.contains("lat"), "{e}");
    // The unchanged file runs.
    std::fs::write(&gnss, &text).unwrap_or_else(|e| panic!("{e}"));
    let summary = scenarios::run(&loaded, scenarios::RunOptions::default()).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(summary.gnss_fixes, lines.len());
}
