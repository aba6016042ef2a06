//! Batch speed-up: 8 simulated 15 min drives (200 Hz ICM-20602 IMU, 1 Hz GNSS, seeds 1–8,
//! navfuse scenarios with the truth as reference) through `scenarios::batch::run_batch` on 1
//! and on 2 threads, alternately and back to back in this process, outputs at every epoch.
//!
//! `cargo bench --bench batch` (a `harness = false` bench; options after `--`: `--rounds N`,
//! default 2, each round runs the batch on 1 then on 2 threads; `--out DIR`, default
//! `target/full-job/batch-out`, e.g. a RAM disk to time the runs without the disk's write-back;
//! `--csv`: write `solution.csv` as well; `--no-sync`: do not wait for the write-back of the
//! previous batch before timing the next). By default each run writes the outputs KF-GINS
//! writes, at every epoch — `solution.nav`, `solution_std.txt`, `solution_imu_err.txt`, about
//! 0.57 GB per batch — and not the CSV, which repeats them all with more digits (1.4 GB per
//! batch with it, more than this machine's disk takes in at the 2-thread rate). The datasets are simulated
//! once into `target/full-job/batch/` (delete it to redo them). Prints the wall time of every
//! batch, the speed-up of each round, and checks that the results do not depend on the thread
//! count.

use navfuse::simulator::trajectory::Segment;
use navfuse::simulator::{simulate, SimulationConfig};
use scenarios::batch::{run_batch, summary_table, BatchReport};
use std::path::{Path, PathBuf};

/// The first 900 s of the built-in drive: its segments up to the last stop that fits, then a
/// static period.
fn drive_900s(seed: u64) -> SimulationConfig {
    let mut cfg = SimulationConfig::icm20602_drive_1800s();
    let dur = Segment::duration_s;
    let (mut t, mut keep, mut t_keep) = (0.0, 0, 0.0);
    for (i, s) in cfg.trajectory.segments.iter().enumerate() {
        if t + dur(s) > 900.0 {
            break;
        }
        t += dur(s);
        if matches!(s, Segment::Stop { .. } | Segment::Static { .. }) {
            (keep, t_keep) = (i + 1, t);
        }
    }
    cfg.trajectory.segments.truncate(keep);
    cfg.trajectory.segments.push(Segment::Static { duration_s: 900.0 - t_keep });
    cfg.seed = seed;
    cfg.name = Some(format!("sim-900s-seed{seed}"));
    cfg
}

fn datasets(csv: bool) -> Vec<PathBuf> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("target").join("full-job").join("batch");
    (1..=8)
        .map(|seed| {
            let dir = root.join(format!("seed{seed}"));
            let scenario = dir.join("scenario.yaml");
            if !scenario.exists() {
                let out = simulate(&drive_900s(seed), &dir).expect("simulation");
                eprintln!("simulated seed {seed}: {} IMU samples → {}", out.imu_samples, dir.display());
            }
            // One output directory per run: name the file after the seed (and the CSV choice).
            let named =
                dir.join(if csv { format!("seed{seed}-csv.yaml") } else { format!("seed{seed}.yaml") });
            let text = std::fs::read_to_string(&scenario).expect("read scenario");
            let text = text.replace("every_n_epochs: 1 }", &format!("every_n_epochs: 1, csv: {csv} }}"));
            assert!(text.contains(&format!("csv: {csv}")), "the simulator's output line changed");
            std::fs::write(&named, text).expect("write scenario");
            named
        })
        .collect()
}

/// Waits until the page cache has written everything back (`sync`), so that a timed batch does
/// not pay for the write-back of the one before it: back to back, the 2-thread batch ran while
/// the kernel flushed the 1-thread batch's files, on the same two cores (BENCHMARKS.md §5).
fn write_back() {
    match std::process::Command::new("sync").status() {
        Ok(s) if s.success() => {}
        other => eprintln!("warning: `sync` failed ({other:?}); the batches are timed without it"),
    }
}

fn results(r: &BatchReport) -> Vec<(String, u64, Option<f64>, Option<f64>)> {
    r.rows.iter().map(|x| (x.name.clone(), x.epochs, x.horizontal_rmse_m, x.vertical_rmse_m)).collect()
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let rounds: usize = args
        .iter()
        .position(|a| a == "--rounds")
        .and_then(|i| args.get(i + 1))
        .and_then(|v| v.parse().ok())
        .unwrap_or(2);
    let files = datasets(args.iter().any(|a| a == "--csv"));
    // `--out DIR`: where the runs write (default `target/full-job/batch-out`); a RAM disk
    // (`/dev/shm/...`) takes the disk's write-back out of the timing (BENCHMARKS.md §5).
    let out = args
        .iter()
        .position(|a| a == "--out")
        .and_then(|i| args.get(i + 1))
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|| {
            Path::new(env!("CARGO_MANIFEST_DIR")).join("target").join("full-job").join("batch-out")
        });
    let sync = !args.iter().any(|a| a == "--no-sync");
    let mut first: Option<BatchReport> = None;
    for round in 1..=rounds {
        let mut wall = [0.0; 2];
        for (k, threads) in [1usize, 2].into_iter().enumerate() {
            if sync {
                write_back();
            }
            let r = run_batch(&files, &out, Some(threads)).expect("batch");
            assert_eq!(r.failures(), 0, "{}", summary_table(&r));
            wall[k] = r.wall_time_s;
            println!("round {round}: {threads} thread(s): {:.2} s", r.wall_time_s);
            match &first {
                None => {
                    print!("{}", summary_table(&r));
                    first = Some(r);
                }
                Some(f) => assert_eq!(results(f), results(&r), "results depend on the thread count"),
            }
        }
        println!("round {round}: speed-up 2 threads vs 1: {:.2}×", wall[0] / wall[1]);
    }
    println!("results identical on 1 and 2 threads: yes");
}
