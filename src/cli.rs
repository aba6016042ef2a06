//! The `navfuse` command-line tool: `navfuse::cli::main()` parses the arguments and runs the command
//! (src/main.rs calls it; a user binary that links extra plug-ins can call it too).

use clap::{Parser, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};
use navfuse::scenarios::evaluation::{comparison_table, Metrics};
use navfuse::scenarios::{self, LoadedScenario, RunOptions, RunSummary, ScenarioError};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::{Duration, Instant};

/// The scenario run when navfuse is started without a command.
const DEFAULT_SCENARIO: &str = "scenarios/kingston/default.yaml";

#[derive(Parser)]
#[command(
    name = "navfuse",
    version,
    about = "GNSS/INS fusion: loosely coupled error-state EKF with motion constraints"
)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
    /// Folder of the recorded drives that scenarios name with `${NAVFUSE_DATA}` (default: the
    /// `NAVFUSE_DATA` environment variable, else `shared/data/` beside an ancestor folder, i.e.
    /// `../shared/data/` beside the repository).
    #[arg(long, global = true, value_name = "DIR")]
    data_dir: Option<PathBuf>,
    /// Exit 0 even when the integrity monitor finds the solution untrustworthy (`run`, the
    /// default run, `batch`, `study`); `summary.json` says so either way.
    #[arg(long, global = true)]
    allow_degraded: bool,
}

#[derive(Subcommand)]
enum Command {
    /// Run a navfuse scenario or a KF-GINS configuration (detected by its keys).
    Run {
        /// Scenario (.yaml) or KF-GINS configuration file.
        file: PathBuf,
        /// Output directory (default: the scenario's `output.dir`, or KF-GINS's `outputpath`).
        /// Locked while the run writes; the files are staged and moved in when it completes
        /// (a failed run leaves the folder as it was); an input there is never overwritten.
        #[arg(long)]
        out: Option<PathBuf>,
        /// Simulated GNSS outages FIRST,PERIOD,DURATION (s, relative to the first IMU epoch),
        /// overriding the scenario's `gnss_outages`.
        #[arg(long, value_name = "FIRST,PERIOD,DURATION")]
        gnss_outages: Option<String>,
        /// Smooth the run with the scenario's `smoother.method` (RTS when it has none, as
        /// `smoother: { method: rts }`): writes solution_smoothed.nav and
        /// solution_smoothed_std.txt and scores them.
        #[arg(long)]
        smooth: bool,
        /// Smooth the run with this method (`rts` or `two_filter`), overriding the
        /// scenario's `smoother.method` (implies --smooth).
        #[arg(long, value_name = "METHOD")]
        smooth_method: Option<String>,
    },
    /// Score a solution (KF-GINS .nav layout) against a reference trajectory.
    Eval {
        /// Solution file in the KF-GINS .nav layout (navfuse's solution.nav or KF-GINS's own).
        #[arg(long)]
        solution: PathBuf,
        /// Reference file: KF-GINS .nav (11 columns) or RTKLIB .pos, by extension, unless
        /// `--scenario` gives its format.
        #[arg(long)]
        reference: Option<PathBuf>,
        /// Take the reference source (format, columns) from this scenario's `data.reference`.
        #[arg(long)]
        scenario: Option<PathBuf>,
        /// Score a solution that stops early instead of failing.
        #[arg(long)]
        allow_partial: bool,
    },
    /// Print the navfuse scenario equivalent to a KF-GINS configuration.
    ImportKfgins {
        /// KF-GINS configuration (kf-gins.yaml).
        config: PathBuf,
    },
    /// Run the paper's study: every solution of a study file with full GNSS and with outages,
    /// then `study.md` and the figures.
    Study {
        /// Study file (e.g. scenarios/kingston/study.yaml).
        file: PathBuf,
        /// Output directory.
        #[arg(long, default_value = "out/study")]
        out: PathBuf,
    },
    /// Simulate a land-vehicle drive: KF-GINS-format IMU, GNSS, truth and odometer files, a
    /// KF-GINS configuration and a navfuse scenario.
    Simulate {
        /// Simulation configuration (YAML); without it, the built-in ICM20602 1800 s drive.
        config: Option<PathBuf>,
        /// Output directory.
        #[arg(long, default_value = "out/simulation")]
        out: PathBuf,
        /// Override the configuration's random seed.
        #[arg(long)]
        seed: Option<u64>,
        /// Replace files of an earlier simulation in the output directory.
        #[arg(long)]
        force: bool,
    },
    /// List the measurement plug-ins that scenario files can name (built-in and linked user
    /// crates) with the module that registers each and an example `measurements:` entry.
    Measurements,
    /// Run many scenarios or KF-GINS configurations in parallel, each into OUT/<stem>/, then
    /// print a combined table and write OUT/batch_summary.json.
    Batch {
        /// Scenario (.yaml) or KF-GINS configuration files.
        #[arg(required_unless_present_any = ["list", "merge"], conflicts_with_all = ["list", "merge"])]
        files: Vec<PathBuf>,
        /// Output directory of the batch.
        #[arg(long, required_unless_present = "merge", conflicts_with = "merge")]
        out: Option<PathBuf>,
        /// Worker threads (default: one per core).
        #[arg(long)]
        threads: Option<usize>,
        /// A job list: one scenario path a line, relative to the list file, `#` comments.
        #[arg(long, value_name = "FILE")]
        list: Option<PathBuf>,
        /// Run only job N of the list (0-based) and write OUT/parts/part-N.json (default: from
        /// SLURM_ARRAY_TASK_ID, JOB_COMPLETION_INDEX or AWS_BATCH_JOB_ARRAY_INDEX; none: all jobs).
        #[arg(long, value_name = "N", requires = "list")]
        index: Option<usize>,
        /// Build the table and batch_summary.json of DIR from its job parts (DIR/parts/).
        #[arg(long, value_name = "DIR", conflicts_with = "list")]
        merge: Option<PathBuf>,
    },
}

pub fn main() -> ExitCode {
    let cli = Cli::parse();
    match dispatch(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("navfuse: error: {e}");
            ExitCode::FAILURE
        }
    }
}

fn dispatch(cli: Cli) -> Result<(), ScenarioError> {
    if let Some(d) = &cli.data_dir {
        data_location::set_data_dir(d);
    }
    match cli.command {
        None => default_run(cli.allow_degraded),
        Some(Command::Run { file, out, gnss_outages, smooth, smooth_method }) => {
            let outages = gnss_outages
                .map(|s| scenarios::outages::OutageSchedule::parse_cli(&s))
                .transpose()
                .map_err(ScenarioError::Other)?;
            let (mut loaded, warnings) = load_any(&file)?;
            if smooth && loaded.scenario.smoother.is_none() {
                loaded.scenario.smoother = Some(scenarios::schema::SmootherConfig {
                    method: scenarios::schema::SmootherMethod::Rts,
                    disagreement_sigma: None,
                });
            }
            if let Some(m) = smooth_method {
                let method = match m.as_str() {
                    "rts" => scenarios::schema::SmootherMethod::Rts,
                    "two_filter" => scenarios::schema::SmootherMethod::TwoFilter,
                    other => {
                        return Err(ScenarioError::Other(format!(
                            "--smooth-method: unknown method '{other}' (rts or two_filter)"
                        )))
                    }
                };
                let disagreement_sigma = loaded.scenario.smoother.and_then(|s| s.disagreement_sigma);
                loaded.scenario.smoother =
                    Some(scenarios::schema::SmootherConfig { method, disagreement_sigma });
            }
            let summary = run_with_progress(&loaded, out, outages, &warnings)?;
            print_summary(&summary);
            exit_policy(&summary, cli.allow_degraded)
        }
        Some(Command::Eval { solution, reference, scenario, allow_partial }) => {
            eval(&solution, reference.as_deref(), scenario.as_deref(), allow_partial)
        }
        Some(Command::ImportKfgins { config }) => {
            let (loaded, warnings) = scenarios::import::load_kfgins(&config)?;
            for w in warnings {
                eprintln!("navfuse: warning: {w}");
            }
            print!("{}", scenarios::load::to_yaml_string(&loaded.scenario)?);
            Ok(())
        }
        Some(Command::Study { file, out }) => {
            let mut progress = |step: &str| eprintln!("navfuse study: {step}");
            let report = navfuse::study::run_study(&file, &out, Some(&mut progress))?;
            println!("navfuse study — {}: {} solutions", report.name, report.rows.len());
            for row in &report.rows {
                let m = row.full.navfuse.as_ref();
                let o = row.outages.outages.as_ref().and_then(|o| o.max_horizontal_m);
                println!(
                    "  {:<40} horizontal RMSE {}  outage max drift mean {}  {}",
                    row.label,
                    m.map(|m| format!("{:7.3} m", m.horizontal_rmse_m)).unwrap_or_else(|| "      -".into()),
                    o.map(|o| format!("{:7.3} m", o.mean)).unwrap_or_else(|| "      -".into()),
                    row.integrity_label(),
                );
            }
            println!("  report: {}", report.markdown_path.display());
            refuse_untrusted(report.untrusted_cause(), cli.allow_degraded)
        }
        Some(Command::Simulate { config, out, seed, force }) => {
            use navfuse::simulator::{simulate, SimulationConfig};
            let mut cfg = match &config {
                Some(p) => SimulationConfig::from_file(p).map_err(|e| ScenarioError::Other(e.to_string()))?,
                None => SimulationConfig::icm20602_drive_1800s(),
            };
            if let Some(seed) = seed {
                cfg.seed = seed;
            }
            if !force {
                navfuse::simulator::refuse_overwrite(&cfg, &out)
                    .map_err(|e| ScenarioError::Other(e.to_string()))?;
            }
            let o = simulate(&cfg, &out).map_err(|e| ScenarioError::Other(e.to_string()))?;
            println!(
                "navfuse simulate — {:.0} s, {} IMU samples, {} GNSS epochs ({} in outages, {} outliers)",
                o.duration_s, o.imu_samples, o.gnss_epochs, o.gnss_outage_epochs, o.gnss_outliers
            );
            println!("  scenario: {}", o.scenario_path.display());
            println!("  KF-GINS configuration: {}", o.kfgins_config_path.display());
            Ok(())
        }
        Some(Command::Measurements) => {
            for r in navfuse::registered_measurements() {
                println!("{:<16} {:<28} example: {}", r.name, r.module, r.example_yaml);
            }
            Ok(())
        }
        Some(Command::Batch { files, out, threads, list, index, merge }) => {
            use scenarios::job_array::{merge_parts, run_list, ListRun};
            let out = out.or_else(|| merge.clone()).unwrap_or_default();
            let report = match (&merge, &list) {
                (Some(dir), _) => merge_parts(dir)?,
                (None, Some(l)) => match run_list(l, index, &out, threads, cli.allow_degraded)? {
                    ListRun::All(report) => report,
                    ListRun::Job(part, from) => {
                        println!(
                            "navfuse batch: job {} of {} ({from}): {}",
                            part.index, part.jobs, part.row.input
                        );
                        let path = scenarios::job_array::part_path(&out, part.index);
                        println!("  part: {}", path.display());
                        return part.row.error.map_or(Ok(()), |e| Err(ScenarioError::Other(e)));
                    }
                },
                (None, None) => scenarios::batch::run_batch_with(&files, &out, threads, cli.allow_degraded)?,
            };
            print!("{}", scenarios::batch::summary_table(&report));
            println!("  summary: {}", report.summary_path);
            match report.failures() {
                0 => Ok(()),
                k => Err(ScenarioError::Other(format!("batch: {k} of {} runs failed", report.rows.len()))),
            }
        }
    }
}

/// Folder of the default run's output when it falls back to the simulated drive.
const SIMULATED_DEFAULT_OUT: &str = "out/simulated-default";

/// `navfuse` without a command: the Kingston default scenario when the recorded drive is found,
/// otherwise the built-in simulated drive (generated into a temporary folder), saying which.
fn default_run(allow_degraded: bool) -> Result<(), ScenarioError> {
    let path = Path::new(DEFAULT_SCENARIO);
    if !path.exists() {
        return Err(ScenarioError::Other(format!(
            "{DEFAULT_SCENARIO} not found: run navfuse from the repository root, or give a command (navfuse --help)"
        )));
    }
    let drive = "kingston2008-navinst";
    let missing = match data_location::data_dir(&[path]) {
        Ok(Some((d, _))) if d.join(drive).join("imu_10hz.txt").is_file() => None,
        Ok(Some((d, by))) => Some(format!("{} not found (data folder from {by})", d.join(drive).display())),
        Ok(None) => Some(format!("no {} beside the repository", data_location::DEFAULT_RELATIVE)),
        Err(e) => Some(e.to_string()),
    };
    match missing {
        None => {
            println!("navfuse: default run: {DEFAULT_SCENARIO} on the recorded Kingston drive");
            let (loaded, warnings) = load_any(path)?;
            let summary = run_with_progress(&loaded, None, None, &warnings)?;
            print_summary(&summary);
            exit_policy(&summary, allow_degraded)
        }
        Some(why) => {
            println!(
                "navfuse: default run: the recorded Kingston drive is not here ({why}; set {} or --data-dir); \
                 running the built-in simulated drive instead",
                data_location::DATA_ENV
            );
            simulated_default_run(allow_degraded)
        }
    }
}

/// The built-in simulated drive (`navfuse simulate`'s default), simulated into a temporary
/// folder that is removed afterwards, run with its scenario into [`SIMULATED_DEFAULT_OUT`].
fn simulated_default_run(allow_degraded: bool) -> Result<(), ScenarioError> {
    use navfuse::simulator::{simulate, SimulationConfig};
    let tmp = tempfile::Builder::new().prefix("navfuse-simulated-drive-").tempdir().map_err(|e| {
        ScenarioError::Io {
            file: std::env::temp_dir(),
            message: format!("cannot create a temporary folder: {e}"),
        }
    })?;
    let cfg = SimulationConfig::icm20602_drive_1800s();
    let o = simulate(&cfg, tmp.path()).map_err(|e| ScenarioError::Other(e.to_string()))?;
    println!(
        "navfuse: simulated drive ({:.0} s, {} IMU samples at {} Hz, {} GNSS epochs, seed {}) in {}",
        o.duration_s,
        o.imu_samples,
        cfg.imu.rate_hz,
        o.gnss_epochs,
        cfg.seed,
        tmp.path().display()
    );
    let (loaded, warnings) = load_any(&o.scenario_path)?;
    let summary = run_with_progress(&loaded, Some(PathBuf::from(SIMULATED_DEFAULT_OUT)), None, &warnings)?;
    print_summary(&summary);
    exit_policy(&summary, allow_degraded)
}

/// Loads a navfuse scenario or a KF-GINS configuration.
fn load_any(path: &Path) -> Result<(LoadedScenario, Vec<String>), ScenarioError> {
    if scenarios::import::is_kfgins_file(path)? {
        let loaded = scenarios::import::load_kfgins(path)?;
        for note in scenarios::import::kfgins_path_notes(&loaded.0) {
            eprintln!("navfuse: {note}");
        }
        Ok(loaded)
    } else {
        Ok((scenarios::load_scenario(path)?, Vec::new()))
    }
}

fn run_with_progress(
    loaded: &LoadedScenario,
    out: Option<PathBuf>,
    gnss_outages: Option<scenarios::outages::OutageSchedule>,
    warnings: &[String],
) -> Result<RunSummary, ScenarioError> {
    for w in warnings {
        eprintln!("navfuse: warning: {w}");
    }
    let started = Instant::now();
    let mut bar: Option<ProgressBar> = None;
    let progress = move |f: f64| {
        // Only runs longer than a second get a bar.
        if bar.is_none() && started.elapsed() > Duration::from_secs(1) {
            let b = ProgressBar::new(1000);
            b.set_style(
                ProgressStyle::with_template(
                    "{spinner} [{elapsed_precise}] {wide_bar} {percent:>3}% eta {eta}",
                )
                .unwrap_or_else(|_| ProgressStyle::default_bar()),
            );
            bar = Some(b);
        }
        if let Some(b) = &bar {
            b.set_position((f * 1000.0) as u64);
            if f >= 1.0 {
                b.finish_and_clear();
            }
        }
    };
    let summary = scenarios::run(
        loaded,
        RunOptions { out_dir: out, progress: Some(Box::new(progress)), gnss_outages },
    )?;
    for w in &summary.warnings {
        eprintln!("navfuse: warning: {w}");
    }
    Ok(summary)
}

fn print_summary(s: &RunSummary) {
    println!("navfuse — {} ({})", s.name, s.scenario);
    println!(
        "  {} IMU epochs, {:.1} s of data in {:.2} s; {}",
        s.imu_epochs,
        s.time_span_s.1 - s.time_span_s.0,
        s.wall_time_s,
        s.layout
    );
    for m in &s.measurements {
        println!(
            "  {:<16} accepted {:>6}  rejected {:>5}  mean NIS {}",
            m.name,
            m.accepted,
            m.rejected,
            m.mean_nis_accepted().map(|v| format!("{v:.2} (dof {})", m.dim)).unwrap_or_else(|| "-".into())
        );
    }
    let mut rows: Vec<(&str, &Metrics)> = Vec::new();
    if let Some(g) = &s.gnss_alone {
        rows.push(("GNSS alone", g));
    }
    if let Some(n) = &s.navfuse {
        rows.push(("navfuse", n));
    }
    if let Some(n) = s.smoothed.as_ref().and_then(|m| m.navfuse.as_ref()) {
        rows.push(("navfuse smoothed", n));
    }
    if !rows.is_empty() {
        println!();
        print!("{}", comparison_table(&rows));
    }
    if let Some(o) = &s.outages {
        println!("\n  GNSS outages: {} ({} fixes removed)", o.outages.len(), s.gnss_fixes_removed);
        for (name, sp) in [
            ("max horizontal drift", o.max_horizontal_m),
            ("end horizontal drift", o.end_horizontal_m),
            ("max vertical drift", o.max_vertical_m),
        ] {
            if let Some(sp) = sp {
                println!(
                    "    {name:<22} mean {:>7.3} m  rms {:>7.3} m  max {:>7.3} m",
                    sp.mean, sp.rms, sp.max
                );
            }
        }
    }
    if let Some(sm) = &s.smoothed {
        print!("{}", navfuse::scenarios::smoothing::table_lines(sm));
    }
    print!("\n{}", s.integrity.table_lines());
    if let Some(d) = &s.output_dir {
        println!("\n  outputs in {d}: {}", s.output_files.join(", "));
    }
}

/// A run whose solution cannot be trusted fails with the monitor's one-line cause, unless
/// `--allow-degraded`.
fn exit_policy(s: &RunSummary, allow_degraded: bool) -> Result<(), ScenarioError> {
    refuse_untrusted(s.integrity.cause.clone(), allow_degraded)
}

/// [`exit_policy`] on a one-line cause (a run's, or a study's over its runs).
fn refuse_untrusted(cause: Option<String>, allow_degraded: bool) -> Result<(), ScenarioError> {
    match &cause {
        Some(c) if !allow_degraded => {
            Err(ScenarioError::Other(format!("{c} (the outputs are written; --allow-degraded to accept)")))
        }
        _ => Ok(()),
    }
}

fn eval(
    solution: &Path,
    reference: Option<&Path>,
    scenario: Option<&Path>,
    allow_partial: bool,
) -> Result<(), ScenarioError> {
    let (metrics, warnings) = evaluate_solution(solution, reference, scenario, allow_partial)?;
    for w in warnings {
        eprintln!("navfuse: warning: {w}");
    }
    print!("{}", comparison_table(&[(&solution.display().to_string(), &metrics)]));
    Ok(())
}

/// `navfuse eval` without printing: the metrics of `solution` against the reference (a file, or
/// the scenario's reference source), with the reader's warnings; the same coverage checks and
/// errors as the command (used by the Python package too).
pub fn evaluate_solution(
    solution: &Path,
    reference: Option<&Path>,
    scenario: Option<&Path>,
    allow_partial: bool,
) -> Result<(Metrics, Vec<String>), ScenarioError> {
    use navfuse::scenarios::readers::{load_reference, ReferenceSource};
    // The ends of the run that made the solution: its summary.json, the scenario's time.end_s.
    let mut run_ends: Vec<(f64, String)> = scenarios::output::run_end_beside(solution).into_iter().collect();
    let src: ReferenceSource = match (scenario, reference) {
        (Some(sc), _) => {
            let l = scenarios::load_scenario(sc)?;
            run_ends.extend(l.scenario.time.end_s.map(|t| (t, format!("time.end_s of {}", sc.display()))));
            let mut r = l
                .scenario
                .data
                .reference
                .clone()
                .ok_or_else(|| l.invalid("data.reference", "the scenario has no reference source"))?;
            r.path = match reference {
                Some(p) => p.to_path_buf(),
                None => l.resolve(&r.path),
            };
            r
        }
        (None, Some(p)) => {
            let format = match p.extension().and_then(|e| e.to_str()) {
                Some("pos") => "rtklib_pos",
                _ => "kfgins_nav",
            };
            serde_json::from_value(serde_json::json!({ "format": format, "path": p }))
                .map_err(|e| ScenarioError::Other(format!("reference source: {e}")))?
        }
        (None, None) => return Err(ScenarioError::Other("eval needs --reference or --scenario".into())),
    };
    let (reference, warnings) = load_reference(&src, &src.path)?;
    let warnings = warnings.iter().map(|w| w.to_string()).collect();
    let sol = scenarios::evaluation::read_nav_solution(solution)
        .map_err(|e| ScenarioError::Other(e.to_string()))?;
    // The σ file next to the solution, if there is one (navfuse's or KF-GINS's name).
    let dir = solution.parent().unwrap_or(Path::new("."));
    let std = ["solution_std.txt", "KF_GINS_STD.txt"]
        .iter()
        .map(|n| dir.join(n))
        .find(|p| p.exists())
        .map(|p| scenarios::evaluation::read_nav_std(&p).map_err(|e| ScenarioError::Other(e.to_string())))
        .transpose()?;
    let cov = |e: scenarios::evaluation::CoverageError| ScenarioError::Other(e.to_string());
    scenarios::evaluation::check_coverage(solution, &sol, &reference, &run_ends, allow_partial)
        .map_err(cov)?;
    let span = scenarios::evaluation::coverage::time_span_s(&reference);
    let metrics = scenarios::evaluation::evaluate_nav(&sol, std.as_deref(), reference);
    scenarios::evaluation::check_scored(solution, &sol, span, metrics.epochs).map_err(cov)?;
    Ok((metrics, warnings))
}
