//! The adaptive process noise (`imu_model.adaptive_q`) on a simulated drive whose IMU has
//! exactly the filter's noise model, with that model optionally mis-stated in the scenario.
//!
//! The drive is the one of the integration test `sage_husa_r_and_q_stay_psd_and_bounded`:
//! 60 s static, then `--laps` rectangles of 300 s sides and 20 s turns (1280 s a lap),
//! ICM-20602 at 10 Hz, 1 Hz GNSS position, truth at 1 Hz. The simulator's scenario states the
//! IMU's true noise; `--random-walk-factor` multiplies its ARW and VRW and `--bias-std-factor`
//! its gyro and accelerometer bias std, so the true Q scale of those blocks becomes
//! 1/factor² (the adaptation should move towards it).
//!
//! For each block set (`--blocks`, default: each block alone, then all six) it runs the filter
//! without adaptation, with Sage–Husa and with IAE (bounds [0.01, 100]) and prints one line
//! per run: the horizontal RMSE, the smaller of the north/east shares inside 3σ, roll/pitch and
//! yaw inside 3σ, and per adapted block the mean scale and its range.
//!
//! ```text
//! cargo run --release --example adaptive_q_study                       # 2 h, seed 2, true model
//! cargo run --release --example adaptive_q_study -- --bias-std-factor 0.1 --blocks '[gyro_bias, accel_bias]'
//! cargo run --release --example adaptive_q_study -- --laps 68          # 24 h (≈ 1 min a run)
//! ```
//!
//! The stop 27 figures of the adaptive Q (CHANGELOG, issue 17; seed 2, 2 h) come from:
//! - true model, every block (`--blocks '[velocity, attitude, gyro_bias, accel_bias,
//!   gyro_scale, accel_scale]'`): RMSE 0.255 m for all three; velocity and attitude mean
//!   scales 1.07 and 1.05 (Sage–Husa);
//! - `--bias-std-factor 0.1 --blocks '[gyro_bias]'`: 0.513 m without adaptation (78.3 %
//!   inside 3σ), 0.266 m Sage–Husa, 0.263 m IAE; `--bias-std-factor 10`: 0.370 m without;
//! - `--random-walk-factor 10 --blocks '[velocity, attitude]'`: 0.276 m without, 0.261 m
//!   Sage–Husa, 0.271 m IAE; `--random-walk-factor 0.1`: 0.255 m for all three.
//!
//! Everything is written to a temporary directory that is removed at the end.

use clap::Parser;
use navfuse::scenarios::{self, RunOptions, RunSummary};
use navfuse::simulator::simulate::imu_model::ImuGrade;
use navfuse::simulator::simulate::simulate;
use navfuse::simulator::simulate::test_drives::TestDrive;
use navfuse::simulator::simulate::trajectory::Segment::*;
use std::error::Error;

#[derive(Parser, Debug)]
#[command(about = "Adaptive Q on a simulated drive with the IMU noise model optionally mis-stated")]
struct Args {
    /// Rectangular laps of 1280 s after the 70 s start (6 ≈ 2 h, 68 ≈ 24 h).
    #[arg(long, default_value_t = 6)]
    laps: usize,
    /// The simulator's seed.
    #[arg(long, default_value_t = 2)]
    seed: u64,
    /// Factor on the scenario's ARW and VRW (1: the true values).
    #[arg(long, default_value_t = 1.0)]
    random_walk_factor: f64,
    /// Factor on the scenario's gyro and accelerometer bias std (1: the true values).
    #[arg(long, default_value_t = 1.0)]
    bias_std_factor: f64,
    /// A block set in the YAML list form, e.g. `[gyro_bias, accel_bias]`; repeatable.
    #[arg(long)]
    blocks: Vec<String>,
}

/// The blocks `adaptive_q` can adapt, each alone and then together (the default `--blocks`).
const DEFAULT_BLOCKS: [&str; 7] = [
    "[velocity]",
    "[attitude]",
    "[gyro_bias]",
    "[accel_bias]",
    "[gyro_scale]",
    "[accel_scale]",
    "[velocity, attitude, gyro_bias, accel_bias, gyro_scale, accel_scale]",
];

/// `text` with the three-axis entry `key: [x, y, z]` of the IMU model multiplied by `factor`.
fn scale_entry(text: &str, key: &str, factor: f64) -> Result<String, Box<dyn Error>> {
    let line = text
        .lines()
        .find(|l| l.trim_start().starts_with(&format!("{key}:")))
        .ok_or_else(|| format!("the simulated scenario has no `{key}`"))?;
    let (head, list) = line.split_once('[').ok_or_else(|| format!("`{line}`: no [x, y, z] list"))?;
    let values: Vec<f64> = list
        .trim_end()
        .trim_end_matches(']')
        .split(',')
        .map(|v| v.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|e| format!("`{line}`: {e}"))?;
    let scaled: Vec<String> = values.iter().map(|v| format!("{:?}", v * factor)).collect();
    Ok(text.replace(line, &format!("{head}[{}]", scaled.join(", "))))
}

/// One line of the table for the run `s` of `method` on `blocks`.
fn report_line(method: &str, blocks: &str, s: &RunSummary) -> Result<String, Box<dyn Error>> {
    let m = s.navfuse.as_ref().ok_or("the run has no evaluation against the truth")?;
    let within = m.within_3sigma_pct.as_ref().ok_or("the run has no 3σ shares")?;
    let pos = within.pos.as_ref().ok_or("the run has no position 3σ shares")?;
    let att = within.att.as_ref().map(|a| format!("{:.2}/{:.2}", a.roll.min(a.pitch), a.yaw));
    let mut line = format!(
        "{method:9} {blocks:14} rmse {:.3} m  pos3σ {:.2} %  att3σ {} %",
        m.horizontal_rmse_m,
        pos.n.min(pos.e),
        att.unwrap_or_else(|| "-".into())
    );
    if let Some(q) = s.plugin_reports.iter().find(|r| r.measurement == "imu_model.adaptive_q") {
        let blocks = q.report["blocks"].as_object().ok_or("adaptive_q report without blocks")?;
        line += " |";
        for (name, b) in blocks {
            let f = |k: &str| b[k].as_f64().unwrap_or(f64::NAN);
            line += &format!(" {name} {:.2} [{:.2}, {:.2}]", f("mean_scale"), f("min_scale"), f("max_scale"));
        }
    }
    Ok(line)
}

fn main() -> Result<(), Box<dyn Error>> {
    let args = Args::parse();
    let dir = tempfile::tempdir()?;
    let mut segments = vec![Static { duration_s: 60.0 }, Accelerate { duration_s: 10.0, accel_mps2: 1.0 }];
    for _ in 0..args.laps {
        for _ in 0..4 {
            segments.push(Cruise { duration_s: 300.0 });
            segments.push(Turn { duration_s: 20.0, yaw_rate_deg_per_s: 4.5 });
        }
    }
    let mut cfg = TestDrive::new("day", args.seed, segments).imu(ImuGrade::Icm20602, 10.0).build();
    cfg.truth_rate_hz = 1.0;
    let sim = simulate(&cfg, &dir.path().join("sim"))?;
    let mut plain = std::fs::read_to_string(&sim.scenario_path)?;
    for key in ["arw_deg_per_sqrt_h", "vrw_m_per_s_per_sqrt_h"] {
        plain = scale_entry(&plain, key, args.random_walk_factor)?;
    }
    for key in ["gyro_bias_std_deg_per_h", "accel_bias_std_mgal"] {
        plain = scale_entry(&plain, key, args.bias_std_factor)?;
    }
    println!(
        "{:.0} s drive, seed {}, ARW/VRW ×{}, bias std ×{}",
        sim.duration_s, args.seed, args.random_walk_factor, args.bias_std_factor
    );
    let block_sets: Vec<String> = if args.blocks.is_empty() {
        DEFAULT_BLOCKS.iter().map(|b| b.to_string()).collect()
    } else {
        args.blocks.clone()
    };
    let run = |text: &str| -> Result<RunSummary, Box<dyn Error>> {
        let mut loaded = scenarios::parse_scenario(&sim.scenario_path, text)?;
        loaded.scenario.output.dir = None;
        Ok(scenarios::run(&loaded, RunOptions { out_dir: None, progress: None, gnss_outages: None })?)
    };
    println!("{}", report_line("none", "-", &run(&plain)?)?);
    for blocks in &block_sets {
        for method in ["sage_husa", "iae"] {
            let spec = format!("{{ method: {method}, bounds: [0.01, 100], blocks: {blocks} }}");
            let text = plain.replacen("imu_model:\n", &format!("imu_model:\n  adaptive_q: {spec}\n"), 1);
            println!("{}", report_line(method, blocks, &run(&text)?)?);
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::scale_entry;

    #[test]
    fn scale_entry_multiplies_the_three_axes_of_its_key_only() {
        let text =
            "imu_model:\n  arw_deg_per_sqrt_h: [0.2, 0.3, 0.4]\n  vrw_m_per_s_per_sqrt_h: [1.0, 1.0, 1.0]\n";
        let out = scale_entry(text, "arw_deg_per_sqrt_h", 10.0).unwrap();
        assert!(out.contains("  arw_deg_per_sqrt_h: [2.0, 3.0, 4.0]\n"), "{out}");
        assert!(out.contains("  vrw_m_per_s_per_sqrt_h: [1.0, 1.0, 1.0]\n"), "{out}");
        assert!(scale_entry(text, "gyro_bias_std_deg_per_h", 10.0).is_err());
        assert!(
            scale_entry("imu_model:\n  arw_deg_per_sqrt_h: [a, 1, 1]\n", "arw_deg_per_sqrt_h", 2.0).is_err()
        );
    }
}
