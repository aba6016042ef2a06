//! A GNSS file that changes while a run reads it (`scenarios::pipeline::inputs`): a small file
//! is read once into memory, so the change is not seen; a streamed one is re-read during the
//! run and the change stops it with its file and line. Here rather than in `scenarios` because
//! it needs a simulated drive.

use simulator::{simulate, SimulationConfig};

/// A small GNSS file is read once into memory ((`scenarios::pipeline::inputs`)): a change
/// during the run is not seen. Streamed, it is re-read during the run and the change stops
/// the run with file and line.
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
    // Changes the file once the run has started (at the first progress call).
    let changing = || {
        let mut done = false;
        let (path, changed) = (gnss.clone(), changed.clone());
        scenarios::RunOptions {
            progress: Some(Box::new(move |_| {
                if !done {
                    std::fs::write(&path, &changed).unwrap_or_else(|e| panic!("{e}"));
                    done = true;
                }
            })),
            ..Default::default()
        }
    };
    // Read once into memory (the default for a small file): the change is not seen.
    let summary = scenarios::run(&loaded, changing()).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(summary.gnss_fixes, lines.len());
    std::fs::write(&gnss, &text).unwrap_or_else(|e| panic!("{e}"));
    // Streamed (every file above 0 bytes, and no reference: with one all the fixes are kept
    // in memory): the change stops the run with file and line.
    loaded.scenario.data.reference = None;
    let before = scenarios::pipeline::inputs::set_stream_above_bytes(0);
    let e = scenarios::run(&loaded, changing()).err().map(|e| e.to_string()).unwrap_or_default();
    scenarios::pipeline::inputs::set_stream_above_bytes(before);
    assert!(e.contains(&format!("gnss.txt:{bad_line}")) && e.contains("lat"), "{e}");
    // The unchanged file runs.
    std::fs::write(&gnss, &text).unwrap_or_else(|e| panic!("{e}"));
    let summary = scenarios::run(&loaded, scenarios::RunOptions::default()).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(summary.gnss_fixes, lines.len());
}
