//! Height constraint during GNSS outages (SPEC §4; paper eq. 11, z_h = h_k − h_ref): on a
//! road of little slope the height stays close to the last good one, which bounds the
//! vertical drift of the free inertial solution (Groves 2013 §16.3; Niu et al.).
//!
//! # GNSS availability and the reference height
//!
//! [`attach`](crate::InsMeasurement::attach) takes the scenario's GNSS fixes (outages already
//! removed). At time t GNSS is *available* when a fix lies in [t − `gnss_gap_s`, t] and *lost*
//! otherwise. [`prepare`](Measurement::prepare) sees the state at every filter epoch: while
//! GNSS is available it records the filter height as h_ref (so h_ref ends as the filter height
//! at the last epoch GNSS was available); while it is lost it applies the constraint, at most
//! once per `interval_s`. Before the first fix there is no h_ref and nothing is applied.
//!
//! # Model and Jacobian
//!
//! z = h_ref, h(x) = h (ellipsoidal height of the IMU centre), y = h_ref − ĥ. The position
//! error is δr = (N, E, D) metres with r ← r + D_R⁻¹δr, so h_true = ĥ − δr_D and
//! H = ∂h/∂δr = [0, 0, −1] over the `pos` block.
//!
//! # Hills
//!
//! The flat-road assumption of the paper (`grade_std: 0`) bounds the vertical drift on flat
//! roads but drags the solution on hills. With `grade_std` (the 1σ road grade, e.g. 0.02) the
//! constraint's std grows with the horizontal distance d travelled since the GNSS was lost:
//! σ = √(std_m² + (grade_std·d)²), d integrated from the filter's horizontal speed.

use crate::nhc::{validate_non_negative, Throttle};
use crate::{gate_from, validate_gate, validate_positive, SensorData, SeriesCursor};
use estimator_core::{BlockId, Gate, Linearization, Measurement, MeasurementError, StateLayout};
use ins_models::state::{names, InsState};
use ins_models::GnssFix;
use serde::{Deserialize, Serialize};

fn default_std() -> f64 {
    0.5
}

fn default_interval() -> f64 {
    1.0
}

fn default_gap() -> f64 {
    1.5
}

/// Height hold during GNSS outages (YAML name `height`).
///
/// ```
/// use measurements::HeightConstraint;
/// let m: HeightConstraint = yaml_serde::from_str("std_m: 0.3").unwrap();
/// assert_eq!((m.std_m, m.interval_s, m.gnss_gap_s), (0.3, 1.0, 1.5));
/// ```
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HeightConstraint {
    /// 1σ of the height constraint (m).
    #[serde(default = "default_std")]
    pub std_m: f64,
    /// Minimum time between two updates (s).
    #[serde(default = "default_interval")]
    pub interval_s: f64,
    /// GNSS counts as lost when no fix lies within this time before the epoch (s).
    #[serde(default = "default_gap")]
    pub gnss_gap_s: f64,
    /// 1σ of the road grade (-): the std grows by `grade_std` × the distance travelled since
    /// the GNSS was lost; 0 = flat roads.
    #[serde(default)]
    pub grade_std: f64,
    /// χ² gate probability; no gating when absent.
    #[serde(default)]
    pub gate_probability: Option<f64>,
    #[serde(skip)]
    rt: Runtime,
}

#[derive(Debug, Clone, Default)]
struct Runtime {
    /// At the first fix later than the last epoch seen (only the time of the last fix before
    /// it is kept).
    gnss: SeriesCursor<GnssFix>,
    last_fix_s: Option<f64>,
    h_ref_m: Option<f64>,
    /// Horizontal distance travelled since the GNSS was lost (m), and the last epoch seen.
    distance_m: f64,
    last_epoch_s: Option<f64>,
    /// Staged reference height and its std.
    staged: Option<(f64, f64)>,
    blocks: Vec<BlockId>,
    throttle: Throttle,
}

impl Default for HeightConstraint {
    fn default() -> Self {
        Self {
            std_m: default_std(),
            interval_s: default_interval(),
            gnss_gap_s: default_gap(),
            grade_std: 0.0,
            gate_probability: None,
            rt: Runtime::default(),
        }
    }
}

impl HeightConstraint {
    /// Stages a reference height directly (tests, interactive use).
    pub fn stage(&mut self, h_ref_m: f64) {
        self.rt.staged = Some((h_ref_m, self.std_m));
    }

    /// The current reference height, if GNSS was ever available.
    pub fn reference_height_m(&self) -> Option<f64> {
        self.rt.h_ref_m
    }
}

impl Measurement<InsState> for HeightConstraint {
    fn name(&self) -> &str {
        "height"
    }

    fn dim(&self) -> usize {
        1
    }

    fn bind(&mut self, layout: &StateLayout) -> Result<(), MeasurementError> {
        self.rt.blocks = vec![layout.require(names::POS)?];
        Ok(())
    }

    fn blocks(&self) -> &[BlockId] {
        &self.rt.blocks
    }

    fn gate(&self) -> Gate {
        gate_from(self.gate_probability, None)
    }

    fn prepare(&mut self, t_s: f64, tol_s: f64, x: &InsState) -> bool {
        let rt = &mut self.rt;
        while let Some(t_fix) = rt.gnss.next_time() {
            if t_fix > t_s + tol_s {
                break;
            }
            rt.last_fix_s = Some(t_fix);
            rt.gnss.pop();
        }
        if rt.gnss.error().is_some() {
            // Reported by `linearize`.
            rt.staged = None;
            return true;
        }
        let available = rt.last_fix_s.is_some_and(|lf| t_s - lf <= self.gnss_gap_s + tol_s);
        rt.staged = None;
        let dt = rt.last_epoch_s.map_or(0.0, |t0| (t_s - t0).max(0.0));
        rt.last_epoch_s = Some(t_s);
        if available {
            if x.pva.pos.h_m.is_finite() {
                rt.h_ref_m = Some(x.pva.pos.h_m);
            }
            rt.distance_m = 0.0;
            return false;
        }
        let v = x.pva.vel_n;
        let speed = (v.x * v.x + v.y * v.y).sqrt();
        if speed.is_finite() {
            rt.distance_m += speed * dt;
        }
        match rt.h_ref_m {
            Some(h) if rt.throttle.fire(t_s, self.interval_s, tol_s) => {
                let grade = self.grade_std * rt.distance_m;
                rt.staged = Some((h, (self.std_m * self.std_m + grade * grade).sqrt()));
                true
            }
            _ => false,
        }
    }

    fn linearize(&self, x: &InsState, lin: &mut Linearization) -> Result<(), MeasurementError> {
        self.rt.gnss.check()?;
        let (h_ref, std) =
            self.rt.staged.ok_or_else(|| MeasurementError::Data("no reference height staged".into()))?;
        lin.residual[0] = h_ref - x.pva.pos.h_m;
        lin.h[(0, 0)] = 0.0;
        lin.h[(0, 1)] = 0.0;
        lin.h[(0, 2)] = -1.0;
        lin.set_r_diagonal(&[std]);
        Ok(())
    }
}

crate::register_measurement! {
    name: "height",
    example: "height: { std_m: 0.5 }",
    impl InsMeasurement for HeightConstraint {
        fn validate(&self) -> Result<(), String> {
            validate_positive("std_m", self.std_m)?;
            validate_non_negative("interval_s", self.interval_s)?;
            validate_positive("gnss_gap_s", self.gnss_gap_s)?;
            validate_non_negative("grade_std", self.grade_std)?;
            validate_gate("gate_probability", self.gate_probability)
        }

        fn attach(&mut self, data: &SensorData) -> Result<(), MeasurementError> {
            if data.gnss.is_empty() {
                return Err(MeasurementError::Config(
                    "height needs a 'gnss' data source (it holds the last height before each GNSS loss)".into(),
                ));
            }
            self.rt.gnss = SeriesCursor::open(&data.gnss);
            self.rt.gnss.check()?;
            self.rt.last_fix_s = None;
            self.rt.h_ref_m = None;
            Ok(())
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nhc::tests::level_state;
    use crate::InsMeasurement;
    use ins_models::Geodetic;
    use nalgebra::Vector3;

    fn fix(t_s: f64) -> GnssFix {
        GnssFix {
            t_s,
            pos: Geodetic::from_deg(45.0, 7.0, 200.0),
            pos_std_m: Vector3::repeat(1.0),
            vel_n: None,
            vel_std_mps: None,
            quality: None,
        }
    }

    #[test]
    fn residual_is_reference_minus_height() {
        let (layout, x) = level_state(Vector3::zeros(), 0.0, Vector3::zeros());
        let mut m = HeightConstraint::default();
        m.bind(&layout).unwrap();
        m.stage(201.5);
        let mut lin = Linearization::new(1, 3);
        m.linearize(&x, &mut lin).unwrap();
        assert!((lin.residual[0] - 1.5).abs() < 1e-9);
        assert_eq!(lin.h.as_slice(), &[0.0, 0.0, -1.0]);
        assert!((lin.r[(0, 0)] - 0.25).abs() < 1e-15);
    }

    #[test]
    fn applied_only_during_gnss_loss_with_the_last_available_height() {
        let (layout, mut x) = level_state(Vector3::zeros(), 0.0, Vector3::zeros());
        let mut m = HeightConstraint::default();
        m.bind(&layout).unwrap();
        // Fixes at 0..=10 s, an outage until 30 s, then fixes again until 40 s.
        let fixes: Vec<GnssFix> = (0..=10).chain(30..=40).map(|t| fix(f64::from(t))).collect();
        m.attach(&SensorData { gnss: fixes.into(), ..Default::default() }).unwrap();
        let mut applied = Vec::new();
        for k in 0..400 {
            let t = -1.0 + f64::from(k) * 0.1;
            x.pva.pos.h_m = 200.0 + t; // a climbing filter height
            if m.prepare(t, 1e-3, &x) {
                applied.push((t, m.rt.staged.unwrap().0));
            }
        }
        // Nothing before the first fix, nor while GNSS is available (gap ≤ 1.5 s after 10 s);
        // then once a second from 11.6 s with h_ref = the height at 11.5 s; none after 30 s.
        let (t0, h0) = applied[0];
        assert!((t0 - 11.6).abs() < 1e-6, "{applied:?}");
        assert!(applied.iter().all(|(_, h)| (h - h0).abs() < 1e-12));
        assert!((h0 - 211.5).abs() < 1e-6, "{h0}");
        assert!(applied.iter().all(|(t, _)| *t > 11.5 && *t < 30.0));
        assert_eq!(applied.len(), 19, "{applied:?}");
        assert!((m.reference_height_m().unwrap() - (200.0 + 38.9)).abs() < 1e-6);
    }

    #[test]
    fn std_grows_with_the_distance_on_hilly_roads() {
        // Horizontal speed 10 m/s (north 6, east 8); the vertical 0.5 m/s does not count.
        let (layout, mut x) = level_state(Vector3::new(6.0, 8.0, 0.5), 0.0, Vector3::zeros());
        let mut m: HeightConstraint =
            yaml_serde::from_str("std_m: 0.5\ngrade_std: 0.02\ninterval_s: 0.0").unwrap();
        m.bind(&layout).unwrap();
        let fixes: Vec<GnssFix> = (0..=10).map(|t| fix(f64::from(t))).collect();
        m.attach(&SensorData { gnss: fixes.into(), ..Default::default() }).unwrap();
        let mut last = None;
        for k in 0..=300 {
            let t = f64::from(k) * 0.1;
            x.pva.pos.h_m = 200.0;
            if m.prepare(t, 1e-3, &x) {
                last = Some((t, m.rt.staged.unwrap().1));
            }
        }
        // Lost from 11.5 s; at 30 s the vehicle has gone ≈ 10 m/s × 18.5 s = 185 m.
        let (t, std) = last.unwrap();
        let d = 10.0 * (t - 11.5);
        assert!((std - (0.25f64 + (0.02 * d).powi(2)).sqrt()).abs() < 0.05, "{t} {std} {d}");
        assert!((m.rt.distance_m - 185.0).abs() < 1e-6, "distance {}", m.rt.distance_m);
    }

    #[test]
    fn a_fix_at_the_epoch_or_within_the_tolerance_after_it_counts() {
        let (layout, x) = level_state(Vector3::zeros(), 0.0, Vector3::zeros());
        for (t_s, tol_s) in [(10.0, 0.0), (9.9995, 1e-3)] {
            let mut m = HeightConstraint::default();
            m.bind(&layout).unwrap();
            m.attach(&SensorData { gnss: vec![fix(10.0)].into(), ..Default::default() }).unwrap();
            assert!(!m.prepare(t_s, tol_s, &x), "GNSS available at {t_s}");
            assert_eq!(m.reference_height_m(), Some(x.pva.pos.h_m), "epoch {t_s}, tolerance {tol_s}");
        }
    }

    #[test]
    fn needs_gnss_data_and_valid_keys() {
        let mut m = HeightConstraint::default();
        assert!(m.attach(&SensorData::default()).is_err());
        assert!(yaml_serde::from_str::<HeightConstraint>("std_mps: 1.0").is_err());
        let bad: HeightConstraint = yaml_serde::from_str("gnss_gap_s: 0.0").unwrap();
        assert!(bad.validate().unwrap_err().contains("gnss_gap_s"));
    }
}
