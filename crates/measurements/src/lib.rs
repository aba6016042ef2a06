//! # measurements
//!
//! Measurement plug-ins for the navfuse INS filter. Each model is one file implementing
//! [`estimator_core::Measurement`] over [`ins_models::state::InsState`], plus one macro call
//! that registers it for scenario files and in the [`registry`] with an example configuration:
//!
//! ```ignore
//! measurements::register_measurement! {
//!     name: "my_constraint",
//!     example: "my_constraint: { std_m: 0.5 }",
//!     impl InsMeasurement for MyConstraint {}
//! }
//! ```
//!
//! Scenario files then name it in their `measurements:` list:
//!
//! ```yaml
//! measurements:
//!   - gnss_position: { gate_probability: 0.9999 }
//!   - my_constraint: { std_m: 0.5 }
//! ```
//!
//! `navfuse measurements` lists the registered plug-ins with their examples, and
//! [`testing::check_registry`] checks the Jacobian of every one of them, this crate's and
//! a user crate's alike; [`testing::check_plugin_yaml`] checks one from its YAML.
//!
//! Models here: [`GnssPosition`], [`GnssVelocity`], and the motion constraints [`Nhc`],
//! [`Zupt`], [`Zaru`], [`HeadingZaru`], [`HeightConstraint`] and the [`Odometer`].

pub mod attach;
mod body_acceleration;
mod data;
pub mod decorators;
pub mod gnss_position;
pub mod gnss_velocity;
pub mod height;
pub mod nhc;
pub mod odometer;
pub mod registry;
pub mod sources;
pub mod synthetic;
pub mod testing;
pub mod zaru;
pub mod zupt;

pub use attach::{AttachContext, TimeBase};
pub use data::{SampleStream, SensorData, Series, SeriesCursor, SeriesError, Timed};

pub use gnss_position::GnssPosition;
pub use gnss_velocity::GnssVelocity;
pub use height::HeightConstraint;
pub use nhc::Nhc;
pub use odometer::Odometer;
pub use zaru::{HeadingZaru, Zaru};
pub use zupt::Zupt;

use estimator_core::{Gate, Measurement, MeasurementError};
use ins_models::state::{ExtraBlockSpec, InsState};

/// A measurement plug-in of the INS filter that scenario files can name (typetag registry).
///
/// The trait adds to [`Measurement`] the two steps a scenario needs: validation of the
/// configuration read from YAML and attachment to the scenario's sensor data.
#[typetag::serde]
pub trait InsMeasurement: Measurement<InsState> + std::fmt::Debug {
    /// Checks the configuration; the message names the offending key.
    fn validate(&self) -> Result<(), String> {
        Ok(())
    }

    /// Connects the measurement to the scenario's data (GNSS fixes, speeds, …): a data-driven
    /// plug-in opens its own [`SeriesCursor`] over a [`Series`] here (an error opening it is
    /// returned).
    fn attach(&mut self, _data: &SensorData) -> Result<(), MeasurementError> {
        Ok(())
    }

    /// Connects the measurement to a run with its [`AttachContext`] (the data, path
    /// resolution against the scenario file, the time base, a warnings sink reaching the
    /// run's output and `summary.json`). This is what the pipeline calls; the default calls
    /// [`attach`](Self::attach) with the data, so a plug-in overrides one or the other.
    fn attach_in(&mut self, ctx: &mut AttachContext<'_>) -> Result<(), MeasurementError> {
        self.attach(ctx.data)
    }

    /// State blocks this measurement adds to the filter (e.g. an odometer scale factor). The
    /// pipeline appends them to the layout after the INS blocks, before binding.
    fn extra_blocks(&self) -> Vec<ExtraBlockSpec> {
        Vec::new()
    }

    /// The GNSS antenna lever arm l^b (body FRD, m) this measurement applies, if it is a GNSS
    /// measurement; the pipeline uses it to score the GNSS alone at the IMU point.
    fn gnss_lever_arm_m(&self) -> Option<[f64; 3]> {
        None
    }

    /// How this measurement sets the position std of a GNSS fix, if it is the GNSS position
    /// measurement; the integrity monitor compares the fixes' scatter with it (a `std_scale`
    /// or `std_m` that understates the noise is named as the likely cause of a failure).
    fn gnss_fix_std(&self) -> Option<FixStd> {
        None
    }

    /// The record of the adapted noise of a decorated measurement ([`decorators::Decorated`]):
    /// asking for it turns the recording on. None for a plain plug-in.
    fn noise_log(&self) -> Option<decorators::NoiseLog> {
        None
    }

    /// True when the entry adapts its R (`adaptive:`, [`decorators::Decorated`]); the Q/R
    /// guard of `imu_model.adaptive_q` reads it.
    fn adapts_r(&self) -> bool {
        false
    }

    /// The plug-in a decorator wraps (None for a plain plug-in); see [`undecorated`].
    fn decorated_inner(&self) -> Option<&dyn InsMeasurement> {
        None
    }
}

/// How a GNSS position measurement sets the 1σ (N, E, D, m) of a fix from the std in the file
/// ([`InsMeasurement::gnss_fix_std`]).
///
/// ```
/// use measurements::FixStd;
/// use nalgebra::Vector3;
/// let file = Vector3::new(0.5, 0.5, 1.0);
/// assert_eq!(FixStd::Scaled(3.0).apply(file), [1.5, 1.5, 3.0]);
/// assert_eq!(FixStd::Fixed([0.2, 0.2, 0.4]).apply(file), [0.2, 0.2, 0.4]);
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FixStd {
    /// The file's std times a factor (`gnss_position.std_scale`).
    Scaled(f64),
    /// A fixed std whatever the file says (`gnss_position.std_m`).
    Fixed([f64; 3]),
}

impl Default for FixStd {
    /// The file's std as it is.
    fn default() -> Self {
        Self::Scaled(1.0)
    }
}

impl FixStd {
    /// The 1σ applied to a fix whose file std is `file_std_m`.
    pub fn apply(&self, file_std_m: nalgebra::Vector3<f64>) -> [f64; 3] {
        match *self {
            Self::Scaled(k) => (file_std_m * k).into(),
            Self::Fixed(s) => s,
        }
    }
}

/// The plug-in under its decorators (`m` itself for a plain plug-in).
pub fn undecorated(m: &dyn InsMeasurement) -> &dyn InsMeasurement {
    match m.decorated_inner() {
        Some(inner) => undecorated(inner),
        None => m,
    }
}

/// Consecutive rejections after which a gated measurement re-acquires when the rejected data
/// agree among themselves (30: half a minute of 1 Hz fixes; shorter self-consistent stretches
/// — a receiver holding its last fix for a few seconds, interpolated fills — stay rejected) (`gate_reacquire_after` unset; see [`estimator_core::reacquire`]).
pub const DEFAULT_REACQUIRE_AFTER: u32 = 30;

/// A gate from an optional χ² probability (None: no gating) and the number of consecutive
/// self-consistent rejections after which the filter is taken to be wrong and re-acquires
/// (None: [`DEFAULT_REACQUIRE_AFTER`]; 0: never).
pub fn gate_from(probability: Option<f64>, reacquire_after: Option<u32>) -> Gate {
    match probability {
        Some(p) => Gate::ChiSquare {
            probability: p,
            reacquire_after: reacquire_after.unwrap_or(DEFAULT_REACQUIRE_AFTER),
        },
        None => Gate::None,
    }
}

/// Validates an optional gate probability key.
pub fn validate_gate(key: &str, p: Option<f64>) -> Result<(), String> {
    match p {
        Some(p) if !(p > 0.0 && p < 1.0) => Err(format!("'{key}' must be in (0, 1), got {p}")),
        _ => Ok(()),
    }
}

/// Validates an optional absolute residual bound key (> 0 when given).
pub fn validate_bound(key: &str, v: Option<f64>) -> Result<(), String> {
    match v {
        Some(v) => validate_positive(key, v),
        None => Ok(()),
    }
}

/// Validates a lever arm key.
pub fn validate_vec3(key: &str, v: &[f64; 3]) -> Result<(), String> {
    if v.iter().all(|x| x.is_finite()) {
        Ok(())
    } else {
        Err(format!("'{key}' must be finite, got {v:?}"))
    }
}

/// Validates a positive scale factor / std key.
pub fn validate_positive(key: &str, v: f64) -> Result<(), String> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(format!("'{key}' must be > 0, got {v}"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The σ of a fix: the file's × the scale, or the fixed σ; only the GNSS position
    /// measurement answers (the integrity monitor takes the first plug-in that does).
    #[test]
    fn the_fix_std_is_the_gnss_position_measurements() {
        let file = nalgebra::Vector3::new(0.5, 0.25, 2.0);
        assert_eq!(FixStd::Scaled(4.0).apply(file), [2.0, 1.0, 8.0]);
        assert_eq!(FixStd::default().apply(file), [0.5, 0.25, 2.0]);
        assert_eq!(FixStd::Fixed([0.1, 0.2, 0.3]).apply(file), [0.1, 0.2, 0.3]);
        let plugin = |yaml: &str| testing::plugin_from_yaml(yaml).unwrap();
        assert_eq!(
            plugin("gnss_position: { std_m: [0.1, 0.2, 0.3] }").gnss_fix_std(),
            Some(FixStd::Fixed([0.1, 0.2, 0.3]))
        );
        assert_eq!(plugin("gnss_position: { std_scale: 2.0 }").gnss_fix_std(), Some(FixStd::Scaled(2.0)));
        for r in registry::registered().into_iter().filter(|r| r.name != "gnss_position") {
            assert_eq!(plugin(r.example_yaml).gnss_fix_std(), None, "{}", r.name);
        }
    }

    #[test]
    fn validators_accept_their_range_and_name_the_key() {
        assert!(validate_gate("g", None).is_ok());
        assert!(validate_gate("g", Some(0.5)).is_ok());
        for p in [0.0, 1.0, -0.1, 1.5, f64::NAN] {
            assert!(validate_gate("g", Some(p)).unwrap_err().contains("'g'"), "gate {p}");
        }
        assert!(validate_bound("b", None).is_ok());
        assert!(validate_bound("b", Some(2.0)).is_ok());
        assert!(validate_positive("s", 1e-9).is_ok());
        for v in [0.0, -1.0, f64::INFINITY, f64::NAN] {
            assert!(validate_bound("b", Some(v)).unwrap_err().contains("'b'"), "bound {v}");
            assert!(validate_positive("s", v).unwrap_err().contains("'s'"), "positive {v}");
        }
        assert!(validate_vec3("l", &[1.0, -2.0, 0.0]).is_ok());
        for bad in [[f64::NAN, 0.0, 0.0], [0.0, f64::INFINITY, 0.0], [0.0, 0.0, f64::NEG_INFINITY]] {
            assert!(validate_vec3("l", &bad).unwrap_err().contains("'l'"), "{bad:?}");
        }
    }

    /// A plain plug-in keeps the trait's defaults: no extra block, no GNSS lever arm, no
    /// noise log, nothing under it; `attach_in` hands the context's data to `attach` (an
    /// odometer without speeds refuses it).
    #[test]
    fn a_plain_plugin_keeps_the_trait_defaults_and_attach_in_calls_attach() {
        let z = Zupt::default();
        assert!(z.extra_blocks().is_empty());
        assert_eq!(z.gnss_lever_arm_m(), None);
        assert!(z.noise_log().is_none());
        assert!(z.decorated_inner().is_none());
        // A plain plug-in does not adapt its R: the Q/R guard of `imu_model.adaptive_q`
        // (scenarios::load) is applied only to the entries that do.
        assert!(!z.adapts_r());
        assert_eq!(undecorated(&z).name(), "zupt");
        let data = SensorData::default();
        let time = attach::TimeBase { start_s: 0.0, end_s: None };
        let mut ctx = AttachContext::new(&data, "/tmp", time);
        let err = Odometer::default().attach_in(&mut ctx).unwrap_err().to_string();
        assert!(err.contains("speed"), "{err}");
        assert!(Zupt::default().attach_in(&mut ctx).is_ok());
    }

    #[test]
    fn gate_from_probability_and_reacquisition() {
        assert_eq!(gate_from(None, Some(3)), Gate::None);
        let default = Gate::ChiSquare { probability: 0.99, reacquire_after: DEFAULT_REACQUIRE_AFTER };
        assert_eq!(gate_from(Some(0.99), None), default);
        assert_eq!(gate_from(Some(0.99), Some(0)), Gate::ChiSquare { probability: 0.99, reacquire_after: 0 });
    }
}
