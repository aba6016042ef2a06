//! The filter's observer seam on a recorded drive (Kingston `default.yaml`): a test observer
//! records every update's innovation ν and S and every propagation interval, attached through
//! `scenarios::run_observed`. Checked against the run's own statistics:
//!
//! - one record per tested update of every measurement (accepted + rejected of the summary);
//! - νᵀS⁻¹ν recomputed from the recorded ν and S equals the NIS the gate used, and the sum
//!   over the accepted records equals the summary's NIS sum;
//! - S is symmetric positive definite and S − R (= H P⁻ Hᵀ) has a non-negative diagonal;
//! - the propagation intervals tile the run without a hole (t0 of each = t1 of the previous), each
//!   with P⁻, so that a smoother sees Φ and Q of every interval.

use navfuse::core::observer::{Propagation, StepEnd, Update};
use navfuse::core::FilterObserver;
use navfuse::ins::state::InsState;
use navfuse::scenarios::{self, RunOptions};
use std::any::Any;
use std::path::Path;

struct Record {
    index: usize,
    name: String,
    accepted: bool,
    nis: f64,
    innovation: Vec<f64>,
    s: nalgebra::DMatrix<f64>,
    r_diag: Vec<f64>,
}

#[derive(Default)]
struct Recorder {
    updates: Vec<Record>,
    intervals: u64,
    holes: u64,
    without_p: u64,
    last_t1_s: Option<f64>,
    steps: u64,
}

impl FilterObserver<InsState> for Recorder {
    fn on_propagate(&mut self, p: &Propagation<'_, InsState>) {
        if let Some(t1) = self.last_t1_s {
            self.holes += u64::from((p.t0_s - t1).abs() > 1e-9);
        }
        self.last_t1_s = Some(p.t1_s);
        self.without_p += u64::from(p.covariance.is_none());
        assert_eq!(p.transition.phi.nrows(), p.layout.dim());
        self.intervals += 1;
    }
    fn on_update(&mut self, u: &Update<'_, InsState>) {
        self.updates.push(Record {
            index: u.index,
            name: u.name.to_string(),
            accepted: u.gate.accepted,
            nis: u.gate.nis,
            innovation: u.innovation.iter().copied().collect(),
            s: u.s.clone_owned(),
            r_diag: (0..u.r.nrows()).map(|i| u.r[(i, i)]).collect(),
        });
    }
    fn on_step_end(&mut self, _e: &StepEnd<'_, InsState>) {
        self.steps += 1;
    }
}

#[test]
fn observer_records_every_update_of_a_kingston_run() {
    let Some(_) = data_location::drive_for_test("kingston2008-navinst") else { return };
    let dir = tempfile::tempdir().unwrap();
    let loaded = scenarios::load_scenario(Path::new("scenarios/kingston/default.yaml")).unwrap();
    let opts = RunOptions { out_dir: Some(dir.path().to_path_buf()), ..RunOptions::default() };
    let (summary, observers) =
        scenarios::run_observed(&loaded, opts, vec![Box::new(Recorder::default())]).unwrap();
    let any: &dyn Any = observers[0].as_ref();
    let rec = any.downcast_ref::<Recorder>().unwrap();

    assert!(rec.steps >= summary.imu_epochs, "{} steps for {} IMU epochs", rec.steps, summary.imu_epochs);
    assert!(rec.intervals >= rec.steps);
    assert_eq!(rec.holes, 0, "propagation intervals with a hole before them");
    assert_eq!(rec.without_p, 0, "intervals without P⁻ (covariance_every = 1)");
    for (k, stats) in summary.measurements.iter().enumerate() {
        let mine: Vec<&Record> = rec.updates.iter().filter(|r| r.index == k).collect();
        assert_eq!(mine.len() as u64, stats.accepted + stats.rejected, "{}: records", stats.name);
        assert!(mine.iter().all(|r| r.name == stats.name));
        let mut nis_accepted = 0.0;
        for r in &mine {
            let m = r.innovation.len();
            assert_eq!((r.s.nrows(), r.s.ncols()), (m, m));
            assert!((&r.s - r.s.transpose()).amax() <= 1e-12 * r.s.amax(), "{}: S not symmetric", r.name);
            let chol =
                r.s.clone().cholesky().unwrap_or_else(|| panic!("{}: S not positive definite", r.name));
            let nu = nalgebra::DVector::from_column_slice(&r.innovation);
            let nis = nu.dot(&chol.solve(&nu));
            assert!((nis - r.nis).abs() <= 1e-9 * (1.0 + r.nis), "{}: NIS {nis} vs gate {}", r.name, r.nis);
            for i in 0..m {
                assert!(r.s[(i, i)] - r.r_diag[i] >= -1e-12 * r.s[(i, i)], "{}: (HPHᵀ)_ii < 0", r.name);
            }
            if r.accepted {
                nis_accepted += r.nis;
            }
        }
        let rel = (nis_accepted - stats.nis_sum_accepted).abs() / stats.nis_sum_accepted.max(1e-300);
        assert!(rel < 1e-9, "{}: NIS sum {nis_accepted} vs summary {}", stats.name, stats.nis_sum_accepted);
        eprintln!(
            "{}: {} updates recorded, mean NIS of the accepted {:.3}",
            stats.name,
            mine.len(),
            nis_accepted / stats.accepted.max(1) as f64
        );
    }
    assert!(rec.updates.iter().any(|r| r.name == "gnss_position" && r.accepted), "no GNSS update recorded");
}
