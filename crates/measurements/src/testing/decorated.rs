//! The Jacobian check of a plug-in under the decorators ([`check_decorated_plugin_yaml`]):
//! every `robust:` and `adaptive:` method, alone and together, leaves the plug-in's model alone.
//!
//! A [`Decorated`] entry takes its name, blocks, data, residual and H from the plug-in it wraps
//! and changes only R, to R = D R₀ D with D = diag(√sᵢ) the adapted scale (module
//! [`crate::decorators`]; the robust weights enter only the R of the update itself, after the
//! gate). The check walks the plain plug-in and its decorated copy in lock-step over the same
//! random state and synthetic data and, at every epoch where they fire:
//! - they fire at the same epochs;
//! - the residual and H are the plain plug-in's, bit for bit;
//! - R is the plain R₀ scaled by the decorator's current scale, Rᵢⱼ = R₀ᵢⱼ √(sᵢ sⱼ);
//! - the decorated plug-in passes the generic Jacobian check
//!   ([`estimator_core::testing::check_measurement_jacobian`]) with the same steps.
//!
//! After each checked epoch the decorated copy is shown an accepted update whose innovation is
//! three times the residual (the core's order: [`Measurement::reweight`],
//! [`Measurement::innovation`], [`Measurement::finish`]), so that the later epochs are checked
//! at an adapted scale away from its start, not only at the start-up.

use super::{attach_synthetic, check_at_case_with, plugin_from_yaml, CHECKS_PER_STATE, WALK_S};
use crate::decorators::Decorated;
use crate::{InsMeasurement, SensorData};
use estimator_core::testing::check_measurement_jacobian;
use estimator_core::{Innovation, Linearization, Measurement, UpdateOutcome};
use ins_models::rng::Rng;
use nalgebra::DMatrix;

/// The decorations [`check_decorated_plugin_yaml`] applies, one at a time (the `robust:` and
/// `adaptive:` keys of an entry): each robust method, each adaptive method, and IGG-III or
/// Huber with an adaptive method.
pub const DECORATIONS: &[&str] = &[
    "robust: { method: huber }",
    "robust: { method: igg3, k0: 2.0, k1: 6.0 }",
    "adaptive: { method: sage_husa, forgetting: 0.98, bounds: [0.01, 100] }",
    "adaptive: { method: iae, window: 8 }",
    "adaptive: { method: vb, forgetting: 0.95 }",
    "robust: { method: igg3 }, adaptive: { method: sage_husa }",
    "robust: { method: igg3 }, adaptive: { method: iae, window: 8 }",
    "robust: { method: huber }, adaptive: { method: vb }",
];

/// `entry` (one `measurements:` entry, `name: { … }`) wrapped in `decoration` (its `robust:`
/// and/or `adaptive:` keys), read as the `decorated:` form of a scenario reads it, validated.
pub fn decorate(entry: &str, decoration: &str) -> Result<Decorated, String> {
    let yaml = format!("{{ inner: {{ {entry} }}, {decoration} }}");
    let m: Decorated = yaml_serde::from_str(&yaml).map_err(|e| format!("decoration {yaml:?}: {e}"))?;
    m.validate().map_err(|e| format!("{entry:?} with {decoration}: {e}"))?;
    Ok(m)
}

/// Checks `entry` under every decoration of [`DECORATIONS`] at `cases` random states (seeded
/// by `seed`) on the synthetic data of its registration (or
/// [`synthetic_sensor_data`](super::synthetic_sensor_data)), as the module documentation
/// says. Returns the number of decorated epochs checked; an error names the plug-in, the
/// decoration, the epoch and what differs.
///
/// ```
/// let n = measurements::testing::check_decorated_plugin_yaml_with("zupt: { std_mps: 0.02 }", 2, 1).unwrap();
/// assert!(n > 0);
/// ```
pub fn check_decorated_plugin_yaml_with(entry: &str, cases: u32, seed: u64) -> Result<u32, String> {
    let mut checks = 0;
    for decoration in DECORATIONS {
        let mut rng = Rng::new(seed, 0x7e57);
        let mut n = 0;
        for _ in 0..cases {
            let case = super::SyntheticCase::random(&mut rng);
            let plain = plugin_from_yaml(entry)?;
            let data = super::data_for(plain.name())(&case);
            n += check_decorated_at_case(plain, decorate(entry, decoration)?, &case, &data)
                .map_err(|e| format!("{e} (decorated with {decoration})"))?;
        }
        if n == 0 {
            return Err(format!("{entry:?} with {decoration} never fired at {cases} random states"));
        }
        checks += n;
    }
    Ok(checks)
}

/// [`check_decorated_plugin_yaml_with`] at 8 random states.
pub fn check_decorated_plugin_yaml(entry: &str) -> Result<u32, String> {
    check_decorated_plugin_yaml_with(entry, 8, 1)
}

/// Walks `plain` and `decorated` (the same plug-in) in lock-step at one random state (module
/// documentation). Returns the number of epochs checked.
pub fn check_decorated_at_case(
    plain: Box<dyn InsMeasurement>,
    mut decorated: Decorated,
    case: &super::SyntheticCase,
    data: &SensorData,
) -> Result<u32, String> {
    let (mut plain, layout, mut x, check) = check_at_case_with(plain, case, data)?;
    let name = plain.name().to_string();
    attach_synthetic(&mut decorated, data).map_err(|e| format!("{e} (decorated)"))?;
    decorated.bind(&layout).map_err(|e| format!("'{name}' decorated: bind failed: {e}"))?;
    let dim = plain.dim();
    let k: usize = plain.blocks().iter().map(|b| layout.block(*b).dim).sum();
    let (mut lp, mut ld) = (Linearization::new(dim, k), Linearization::new(dim, k));
    let mut checks = 0;
    for step in 0..=(WALK_S * 10.0) as u32 {
        let t = f64::from(step) * 0.1;
        x.t_s = t;
        x.imu_raw = case.imu_at(t);
        let (fp, fd) = (plain.prepare(t, 1e-3, &x), decorated.prepare(t, 1e-3, &x));
        if fp != fd {
            return Err(format!("'{name}' at t = {t} s: fires {fp} plain, {fd} decorated"));
        }
        if !fp {
            continue;
        }
        let _ = decorated.observed_covariance_scale();
        plain.linearize(&x, &mut lp).map_err(|e| format!("'{name}' at t = {t} s: {e}"))?;
        decorated.linearize(&x, &mut ld).map_err(|e| format!("'{name}' decorated at t = {t} s: {e}"))?;
        if (&lp.residual, &lp.h) != (&ld.residual, &ld.h) {
            return Err(format!(
                "'{name}' at t = {t} s: the decorated residual or H differs from the plain one: {} {} vs {} {}",
                lp.residual, lp.h, ld.residual, ld.h
            ));
        }
        let scale = decorated.scale();
        let expected = DMatrix::from_fn(dim, dim, |i, j| lp.r[(i, j)] * (scale[i] * scale[j]).sqrt());
        if (&ld.r - &expected).amax() > 1e-12 * expected.amax() {
            return Err(format!(
                "'{name}' at t = {t} s: decorated R {} is not the plain R scaled by {scale:?}: {expected}",
                ld.r
            ));
        }
        check_measurement_jacobian(&decorated, &layout, &x, &check)
            .map_err(|e| format!("'{name}' decorated at t = {t} s: {e}"))?;
        checks += 1;
        accept_once(&mut decorated, t, &ld);
        if checks >= 2 * CHECKS_PER_STATE {
            break;
        }
    }
    Ok(checks)
}

/// Shows `m` an accepted update at `t_s` with the innovation 3 × the residual of `lin` and
/// S = R + diag(R)/100 (a P⁻ small beside R: informative for the adaptation), as the filter
/// calls it: reweight, innovation, finish.
fn accept_once(m: &mut Decorated, t_s: f64, lin: &Linearization) {
    let nu = &lin.residual * 3.0;
    let s = &lin.r + DMatrix::from_diagonal(&lin.r.diagonal()) * 0.01;
    let mut r = lin.r.clone();
    m.reweight(&nu, s.as_view(), &mut r);
    let outcome = UpdateOutcome { t_s, nis: 0.0, dof: nu.len(), accepted: true };
    let columns: Vec<usize> = (0..lin.h.ncols()).collect();
    m.innovation(&Innovation { outcome, residual: &nu, s: s.as_view(), h: &lin.h, r: &r, columns: &columns });
    m.finish(&outcome);
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The first error of the lock-step walk of `plain` against `decorated_entry` under
    /// `decoration`, over up to 16 random states.
    fn first_error(plain: &str, decorated_entry: &str, decoration: &str) -> Option<String> {
        let mut rng = Rng::new(1, 0x7e57);
        (0..16).find_map(|_| {
            let case = super::super::SyntheticCase::random(&mut rng);
            let p = plugin_from_yaml(plain).unwrap();
            let data = super::super::data_for(p.name())(&case);
            check_decorated_at_case(p, decorate(decorated_entry, decoration).unwrap(), &case, &data).err()
        })
    }

    /// The walk tells a decorated plug-in that is not the plain one apart, by what differs:
    /// its R (another std), its residual and H (another lever arm), its epochs (another
    /// interval).
    #[test]
    fn a_decorated_plugin_that_is_not_the_plain_one_is_named() {
        let robust = "robust: { method: huber }";
        let e = first_error(
            "gnss_position: { std_scale: 1.0 }",
            "gnss_position: { std_scale: 1.000001 }",
            robust,
        );
        assert!(e.as_deref().is_some_and(|e| e.contains("is not the plain R")), "{e:?}");
        // The tolerance is relative: a ZUPT's R of 4·10⁻⁴ m²/s² off by 2·10⁻⁸ of itself.
        let e = first_error("zupt: { std_mps: 0.02 }", "zupt: { std_mps: 0.0200000002 }", robust);
        assert!(e.as_deref().is_some_and(|e| e.contains("is not the plain R")), "{e:?}");
        let e = first_error("gnss_position: {}", "gnss_position: { lever_arm_m: [1.0, 0.0, 0.0] }", robust);
        assert!(e.as_deref().is_some_and(|e| e.contains("residual or H differs")), "{e:?}");
        let e = first_error("zupt: { interval_s: 0.1 }", "zupt: { interval_s: 1.0 }", robust);
        assert!(e.as_deref().is_some_and(|e| e.contains("fires true plain, false decorated")), "{e:?}");
        assert_eq!(first_error("gnss_position: {}", "gnss_position: {}", DECORATIONS[7]), None);
    }

    /// The count: a plug-in that fires at every fix (the 21 fixes of the synthetic data) is
    /// checked at 2 × [`CHECKS_PER_STATE`] epochs per state, under each decoration.
    #[test]
    fn the_decorated_check_counts_every_epoch_it_checked() {
        let n = check_decorated_plugin_yaml_with("gnss_position: {}", 2, 1);
        assert_eq!(n, Ok(2 * 2 * CHECKS_PER_STATE * DECORATIONS.len() as u32));
    }

    /// The accepted updates of one walk (one fewer than its checked epochs) move every
    /// adaptive scale (the later epochs are checked away from the start-up), and leave a
    /// robust-only decoration's scale at 1.
    #[test]
    fn one_accepted_update_moves_the_adaptive_scale() {
        for decoration in DECORATIONS {
            let mut d = decorate("zupt: { std_mps: 0.02 }", decoration).unwrap();
            let case = super::super::SyntheticCase::random(&mut Rng::new(2, 0));
            d.bind(&case.state(&d).unwrap().0).unwrap();
            let before = d.scale();
            let mut lin = Linearization::new(3, 3);
            lin.residual.fill(0.01);
            lin.r = DMatrix::from_diagonal_element(3, 3, 4e-4 * before[0]);
            for k in 1..2 * CHECKS_PER_STATE {
                accept_once(&mut d, f64::from(k), &lin);
            }
            let adapts = decoration.contains("adaptive");
            assert_eq!(d.scale() != before, adapts, "{decoration}: {before:?} → {:?}", d.scale());
        }
    }
}
