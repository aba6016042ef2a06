//! # navfuse-py
//!
//! The native module `navfuse._navfuse` of the Python package `navfuse` (PyO3, abi3). It holds
//! the thin calls into the Rust crates; the Python API (`navfuse.run`, `run_arrays`,
//! `simulate`, `eval`, the `Scenario` and `Result` classes, pandas DataFrames) is in
//! `python/navfuse/__init__.py`. Every call that runs or reads data releases the GIL
//! (`Python::detach`), and every error is a `navfuse.NavfuseError` whose message is the
//! CLI's one-line message (what `navfuse` prints after `navfuse: error: `).

mod columns;
mod scenario_text;
mod updates;

use pyo3::exceptions::PyException;
use pyo3::prelude::*;
use pyo3::types::PyBytes;
use scenarios::error::ScenarioError;
use scenarios::pipeline::inputs::{MemoryInputs, MemoryRun};
use scenarios::readers::array::ArrayTable;
use std::path::{Path, PathBuf};

pyo3::create_exception!(_navfuse, NavfuseError, PyException, "A navfuse error: the CLI's one-line message.");

fn err(e: impl std::fmt::Display) -> PyErr {
    NavfuseError::new_err(e.to_string())
}

/// Reads a scenario file as `navfuse run` does (a KF-GINS configuration is converted):
/// returns `(yaml_text, warnings)`.
#[pyfunction]
fn load_text(py: Python<'_>, path: PathBuf) -> PyResult<(String, Vec<String>)> {
    py.detach(|| scenario_text::load_text(&path)).map_err(err)
}

/// Applies the overrides (JSON object of dotted keys) to scenario text and validates it
/// (schema, values, data paths); returns the text that will run.
#[pyfunction]
#[pyo3(signature = (text, anchor, overrides_json=None))]
fn check(py: Python<'_>, text: String, anchor: PathBuf, overrides_json: Option<String>) -> PyResult<String> {
    py.detach(|| {
        let text = scenario_text::with_overrides(&anchor, &text, overrides_json.as_deref())?;
        scenario_text::parse(&anchor, &text)?;
        Ok::<_, ScenarioError>(text)
    })
    .map_err(err)
}

/// Scenario text as JSON (the YAML's structure), for `Scenario.to_dict`.
#[pyfunction]
fn to_json(text: String, anchor: PathBuf) -> PyResult<String> {
    let tree: serde_json::Value = scenarios::load::from_yaml_str(&anchor, &text).map_err(err)?;
    Ok(tree.to_string())
}

/// Sets the folder of the recorded drives (`--data-dir`) for this process.
#[pyfunction]
fn set_data_dir(dir: PathBuf) {
    data_location::set_data_dir(dir);
}

/// A column table for Python: `[(name, float64 bytes), …]`.
type PyColumns<'py> = Vec<(String, Bound<'py, PyBytes>)>;

fn py_columns<'py>(py: Python<'py>, names: Vec<String>, values: &[Vec<f64>]) -> PyColumns<'py> {
    names.into_iter().zip(values).map(|(n, v)| (n, PyBytes::new(py, columns::as_bytes(v)))).collect()
}

/// The per-update records: `(names, columns)` with `measurement` an index into `names`.
type PyUpdates<'py> = (Vec<String>, PyColumns<'py>);

/// In-memory tables handed in by Python: `(source, float64 bytes, columns)` with `source` one of
/// `imu`, `gnss`, `reference`, `speed`.
type PyTables = Vec<(String, Vec<u8>, usize)>;

/// The tables as the pipeline's in-memory inputs.
fn memory_inputs(tables: PyTables) -> Result<MemoryInputs, String> {
    let mut m = MemoryInputs::default();
    for (name, bytes, cols) in tables {
        let values = columns::from_bytes(&bytes).map_err(|e| format!("{name} array: {e}"))?;
        let t = Some(ArrayTable::new(&name, values, cols)?);
        match name.as_str() {
            "imu" => m.imu = t,
            "gnss" => m.gnss = t,
            "reference" => m.reference = t,
            "speed" => m.speed = t,
            _ => return Err(format!("{name} array: not a data source (imu, gnss, reference, speed)")),
        }
    }
    Ok(m)
}

/// Runs scenario text (anchored at `anchor`) on its files or on the in-memory `tables` that
/// replace some of them; writes into `out_dir` only (nothing at all without it: the solution
/// is then kept in memory when `keep_solution`). Returns the summary as JSON (what
/// `summary.json` holds), the per-update records when `record_updates`, and the solution's
/// columns when no `out_dir` and `keep_solution`.
#[pyfunction]
#[pyo3(signature = (text, anchor, out_dir=None, gnss_outages=None, record_updates=true, tables=None, keep_solution=true))]
#[allow(clippy::too_many_arguments)]
fn run<'py>(
    py: Python<'py>,
    text: String,
    anchor: PathBuf,
    out_dir: Option<PathBuf>,
    gnss_outages: Option<String>,
    record_updates: bool,
    tables: Option<PyTables>,
    keep_solution: bool,
) -> PyResult<(String, Option<PyUpdates<'py>>, Option<PyColumns<'py>>)> {
    let (summary, solution, recorder) = py
        .detach(|| {
            let loaded = scenario_text::parse(&anchor, &text)?;
            let outages = gnss_outages
                .map(|s| scenarios::outages::OutageSchedule::parse_cli(&s))
                .transpose()
                .map_err(ScenarioError::Other)?;
            let memory = MemoryRun {
                inputs: memory_inputs(tables.unwrap_or_default()).map_err(ScenarioError::Other)?,
                keep_solution: keep_solution && out_dir.is_none(),
            };
            let opts = scenarios::RunOptions { out_dir, progress: None, gnss_outages: outages };
            let observers: scenarios::RunObservers =
                if record_updates { vec![Box::new(updates::UpdateRecorder::default())] } else { Vec::new() };
            let (mut summary, mut back) = scenarios::run::run_in_memory(&loaded, opts, observers, &memory)?;
            let recorder = back.pop().and_then(|o| {
                let any: Box<dyn std::any::Any> = o;
                any.downcast::<updates::UpdateRecorder>().ok()
            });
            let solution = summary.solution.take();
            let json = serde_json::to_string(&summary).map_err(|e| ScenarioError::Other(e.to_string()))?;
            Ok::<_, ScenarioError>((json, solution, recorder))
        })
        .map_err(err)?;
    let updates = recorder.map(|r| {
        let as_f64 = |v: &[u32]| v.iter().map(|&x| f64::from(x)).collect::<Vec<f64>>();
        let flag = |v: &[bool]| v.iter().map(|&x| f64::from(u8::from(x))).collect::<Vec<f64>>();
        let cols = vec![
            r.t_s.clone(),
            as_f64(&r.measurement),
            as_f64(&r.dim),
            r.nis.clone(),
            r.threshold.clone(),
            flag(&r.accepted),
            flag(&r.reacquired),
            flag(&r.over_bound),
        ];
        let names = ["t_s", "measurement", "dim", "nis", "threshold", "accepted", "reacquired", "over_bound"];
        (r.names.clone(), py_columns(py, names.iter().map(|s| s.to_string()).collect(), &cols))
    });
    let solution = solution.map(|t| py_columns(py, t.names, &t.values));
    Ok((summary, updates, solution))
}

/// Reads a CSV file with a header (`solution.csv`) into `[(name, float64 bytes), …]`.
#[pyfunction]
fn read_csv<'py>(py: Python<'py>, path: PathBuf) -> PyResult<PyColumns<'py>> {
    let c = py.detach(|| columns::read_csv(&path)).map_err(err)?;
    Ok(py_columns(py, c.names, &c.values))
}

/// Reads a text file of numbers (a simulated drive's `imu.txt`, …) as the pipeline's readers
/// do: `(float64 bytes row after row, columns)`.
#[pyfunction]
fn read_table<'py>(py: Python<'py>, path: PathBuf) -> PyResult<(Bound<'py, PyBytes>, usize)> {
    let (values, cols) = py.detach(|| columns::read_text_table(&path)).map_err(err)?;
    Ok((PyBytes::new(py, columns::as_bytes(&values)), cols))
}

/// The built-in simulation configuration (`navfuse simulate` without a file) as JSON.
#[pyfunction]
fn default_simulation() -> PyResult<String> {
    serde_json::to_string(&navfuse::simulator::SimulationConfig::icm20602_drive_1800s()).map_err(err)
}

/// Simulates a drive into `out_dir` from configuration text (YAML or JSON; `None`: the
/// built-in drive), as `navfuse simulate`; returns what was written (JSON).
#[pyfunction]
#[pyo3(signature = (out_dir, config_text=None, config_name=None, seed=None, force=false))]
fn simulate(
    py: Python<'_>,
    out_dir: PathBuf,
    config_text: Option<String>,
    config_name: Option<PathBuf>,
    seed: Option<u64>,
    force: bool,
) -> PyResult<String> {
    use navfuse::simulator::{refuse_overwrite, simulate, SimulationConfig};
    py.detach(|| {
        let mut cfg = match &config_text {
            Some(t) => SimulationConfig::from_yaml_str(
                config_name.as_deref().unwrap_or(Path::new("<simulation config>")),
                t,
            )
            .map_err(|e| e.to_string())?,
            None => SimulationConfig::icm20602_drive_1800s(),
        };
        if let Some(s) = seed {
            cfg.seed = s;
        }
        if !force {
            refuse_overwrite(&cfg, &out_dir).map_err(|e| e.to_string())?;
        }
        let o = simulate(&cfg, &out_dir).map_err(|e| e.to_string())?;
        serde_json::to_string(&o).map_err(|e| e.to_string())
    })
    .map_err(err)
}

/// `navfuse eval`: the metrics of a solution (`.nav`) against a reference file or a
/// scenario's reference; returns `(metrics JSON, warnings)`.
#[pyfunction]
#[pyo3(signature = (solution, reference=None, scenario=None, allow_partial=false))]
fn eval(
    py: Python<'_>,
    solution: PathBuf,
    reference: Option<PathBuf>,
    scenario: Option<PathBuf>,
    allow_partial: bool,
) -> PyResult<(String, Vec<String>)> {
    py.detach(|| {
        let (m, w) = navfuse::cli::evaluate_solution(
            &solution,
            reference.as_deref(),
            scenario.as_deref(),
            allow_partial,
        )
        .map_err(|e| e.to_string())?;
        Ok::<_, String>((serde_json::to_string(&m).map_err(|e| e.to_string())?, w))
    })
    .map_err(err)
}

/// The native module.
#[pymodule]
fn _navfuse(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("NavfuseError", m.py().get_type::<NavfuseError>())?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add_function(wrap_pyfunction!(load_text, m)?)?;
    m.add_function(wrap_pyfunction!(check, m)?)?;
    m.add_function(wrap_pyfunction!(set_data_dir, m)?)?;
    m.add_function(wrap_pyfunction!(to_json, m)?)?;
    m.add_function(wrap_pyfunction!(run, m)?)?;
    m.add_function(wrap_pyfunction!(read_csv, m)?)?;
    m.add_function(wrap_pyfunction!(read_table, m)?)?;
    m.add_function(wrap_pyfunction!(default_simulation, m)?)?;
    m.add_function(wrap_pyfunction!(simulate, m)?)?;
    m.add_function(wrap_pyfunction!(eval, m)?)?;
    Ok(())
}
