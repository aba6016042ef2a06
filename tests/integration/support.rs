//! Helpers shared by the root integration tests.

use navfuse::scenarios::{self, RunOptions, RunSummary};
use navfuse::simulator::{simulate, SimulationConfig};

/// Simulates `cfg` into a temporary directory and runs its scenario with the line `line` of
/// the scenario the simulator wrote (which must be there) replaced by `with`.
pub fn simulate_and_run(cfg: &SimulationConfig, line: &str, with: &str, options: RunOptions) -> RunSummary {
    let dir = tempfile::tempdir().unwrap();
    let sim = simulate(cfg, dir.path()).unwrap();
    let text = std::fs::read_to_string(&sim.scenario_path).unwrap();
    assert!(text.contains(line), "no line {line:?} in {text}");
    let loaded = scenarios::parse_scenario(&sim.scenario_path, &text.replace(line, with)).unwrap();
    scenarios::run(&loaded, options).unwrap()
}
