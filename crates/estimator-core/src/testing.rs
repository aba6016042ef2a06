//! Numerical verification of measurement Jacobians through the error-state retraction.
//!
//! For any [`Measurement`] and any nominal state, [`check_measurement_jacobian`] compares the
//! analytic H (placed over the blocks the measurement declares, zero elsewhere) with central
//! differences of the residual taken through [`ErrorState::inject`]:
//! H_num[:, j] = −(r(x ⊕ εe_j) − r(x ⊕ −εe_j)) / 2ε, since r = z − h(x). A wrong sign, a
//! missing term or an undeclared block that the residual depends on all fail, with a message
//! naming the measurement, the block and the entry.

use crate::{ErrorState, Linearization, Measurement, StateLayout};
use nalgebra::DMatrix;

/// Step sizes and tolerances of a Jacobian check.
#[derive(Debug, Clone)]
pub struct JacobianCheck {
    /// Perturbation per block name (in the block's units); blocks not listed use
    /// `default_step`.
    pub steps: Vec<(String, f64)>,
    /// Default perturbation.
    pub default_step: f64,
    /// Relative tolerance.
    pub rtol: f64,
    /// Absolute tolerance.
    pub atol: f64,
}

impl Default for JacobianCheck {
    fn default() -> Self {
        Self { steps: Vec::new(), default_step: 1e-6, rtol: 1e-4, atol: 1e-6 }
    }
}

impl JacobianCheck {
    /// Sets the step of a block.
    pub fn with_step(mut self, block: &str, step: f64) -> Self {
        self.steps.push((block.to_string(), step));
        self
    }

    fn step_for(&self, block: &str) -> f64 {
        self.steps.iter().find(|(b, _)| b == block).map(|(_, s)| *s).unwrap_or(self.default_step)
    }
}

/// The analytic Jacobian of a measurement expanded to all n error-state columns.
pub fn full_jacobian<S>(m: &dyn Measurement<S>, layout: &StateLayout, lin: &Linearization) -> DMatrix<f64> {
    let mut h = DMatrix::zeros(lin.h.nrows(), layout.dim());
    let mut j = 0;
    for b in m.blocks() {
        for c in layout.block(*b).range() {
            for i in 0..lin.h.nrows() {
                h[(i, c)] = lin.h[(i, j)];
            }
            j += 1;
        }
    }
    h
}

/// Checks a staged measurement's Jacobian at `x` (call [`Measurement::prepare`] first).
/// Returns the numerical Jacobian on success, or a message naming the first mismatch.
pub fn check_measurement_jacobian<S: ErrorState + Clone>(
    m: &dyn Measurement<S>,
    layout: &StateLayout,
    x: &S,
    check: &JacobianCheck,
) -> Result<DMatrix<f64>, String> {
    let dim = m.dim();
    let k: usize = m.blocks().iter().map(|b| layout.block(*b).dim).sum();
    let mut lin = Linearization::new(dim, k);
    m.linearize(x, &mut lin).map_err(|e| format!("measurement '{}': linearize failed: {e}", m.name()))?;
    let h_an = full_jacobian(m, layout, &lin);
    let n = layout.dim();
    let mut h_num = DMatrix::zeros(dim, n);
    let mut dx = vec![0.0; n];
    let mut lin_p = Linearization::new(dim, k);
    let mut lin_m = Linearization::new(dim, k);
    for j in 0..n {
        let (block, _) = layout.locate(j).ok_or_else(|| format!("component {j} outside the layout"))?;
        let eps = check.step_for(&block.name);
        let mut xp = x.clone();
        dx[j] = eps;
        xp.inject(layout, &dx);
        let mut xm = x.clone();
        dx[j] = -eps;
        xm.inject(layout, &dx);
        dx[j] = 0.0;
        m.linearize(&xp, &mut lin_p).map_err(|e| format!("linearize at +ε failed: {e}"))?;
        m.linearize(&xm, &mut lin_m).map_err(|e| format!("linearize at −ε failed: {e}"))?;
        for i in 0..dim {
            h_num[(i, j)] = -(lin_p.residual[i] - lin_m.residual[i]) / (2.0 * eps);
        }
    }
    for j in 0..n {
        let (block, comp) = layout.locate(j).ok_or_else(|| format!("component {j} outside the layout"))?;
        let declared = m.blocks().iter().any(|b| layout.block(*b).range().contains(&j));
        for i in 0..dim {
            let (a, nu) = (h_an[(i, j)], h_num[(i, j)]);
            let tol = check.atol + check.rtol * a.abs().max(nu.abs());
            if (a - nu).abs() > tol {
                let what = if declared {
                    "analytic and numerical Jacobians differ"
                } else {
                    "the residual depends on a block the measurement does not declare"
                };
                return Err(format!(
                    "measurement '{}': {what}: row {i}, block '{}' component {comp} (state index {j}): analytic {a:.6e}, numerical {nu:.6e}",
                    m.name(),
                    block.name
                ));
            }
        }
    }
    Ok(h_num)
}
