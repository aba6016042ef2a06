//! Numerical verification of measurement Jacobians through the error-state retraction.
//!
//! For any [`Measurement`] and any nominal state, [`check_measurement_jacobian`] compares the
//! analytic H (placed over the blocks the measurement declares, zero elsewhere) with central
//! differences of the residual taken through [`ErrorState::inject`]:
//! H_num[:, j] = −(r(x ⊕ εe_j) − r(x ⊕ −εe_j)) / 2ε, since r = z − h(x). A wrong sign, a
//! missing term or an undeclared block that the residual depends on all fail, with a message
//! naming the measurement, the block and the entry.
//!
//! The check also rejects what a plain comparison lets through: a non-finite residual, H or R
//! (`|a − ν| > tol` is false for NaN), a declared block over which the analytic H is zero
//! everywhere (a `linearize` that writes nothing agrees with a numerical zero), and an R that
//! is not symmetric positive definite or, when [`JacobianCheck::expected_sigma`] is given, is
//! not diag(σ²) of the configured σ. [`check_truth_perturbation`] pins the sign convention
//! independently of H: staged with z = h(truth) computed by hand, the residual must vanish at
//! the truth and be ≈ −H·δx at truth ⊕ δx.
//!
//! [`check_process_jacobian`] does the same for a [`ProcessModel`]'s Φ: the nominal state and
//! its ±ε perturbations are propagated over one short interval with the same input, the results
//! are differenced through [`ErrorState::difference`] (the inverse of the retraction, x ⊖ y) and the
//! numerical F is compared block by block with the model's (Φ − I)/dt.

use crate::{ErrorState, IntervalInput, Linearization, Measurement, ProcessModel, StateLayout, Transition};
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
    /// Declared blocks over which H may legitimately be zero at the checked state (e.g. a
    /// lever-arm term with a zero lever arm); every other declared block must have a nonzero
    /// analytic H entry.
    pub zero_blocks_allowed: Vec<String>,
    /// The configured measurement standard deviations: R must then equal diag(σ²) (relative
    /// tolerance 1e-12). None: R is only required to be symmetric positive definite.
    pub expected_sigma: Option<Vec<f64>>,
}

impl Default for JacobianCheck {
    fn default() -> Self {
        Self {
            steps: Vec::new(),
            default_step: 1e-6,
            rtol: 1e-4,
            atol: 1e-6,
            zero_blocks_allowed: Vec::new(),
            expected_sigma: None,
        }
    }
}

impl JacobianCheck {
    /// Sets the step of a block.
    pub fn with_step(mut self, block: &str, step: f64) -> Self {
        self.steps.push((block.to_string(), step));
        self
    }

    /// Allows H to be zero over `block`.
    pub fn allowing_zero_block(mut self, block: &str) -> Self {
        self.zero_blocks_allowed.push(block.to_string());
        self
    }

    /// Requires R = diag(σ²) for the given σ.
    pub fn with_expected_sigma(mut self, sigma: &[f64]) -> Self {
        self.expected_sigma = Some(sigma.to_vec());
        self
    }

    fn step_for(&self, block: &str) -> f64 {
        self.steps.iter().find(|(b, _)| b == block).map(|(_, s)| *s).unwrap_or(self.default_step)
    }
}

/// Checks that a linearisation is finite, that R is symmetric positive definite (and, when
/// `expected_sigma` is given, diag(σ²)), naming the measurement and the entry on failure.
pub fn check_linearization_values(
    name: &str,
    lin: &Linearization,
    expected_sigma: Option<&[f64]>,
) -> Result<(), String> {
    if let Some(i) = lin.residual.iter().position(|v| !v.is_finite()) {
        return Err(format!("measurement '{name}': residual[{i}] = {} is not finite", lin.residual[i]));
    }
    if let Some(k) = lin.h.iter().position(|v| !v.is_finite()) {
        let (i, j) = (k % lin.h.nrows(), k / lin.h.nrows());
        return Err(format!("measurement '{name}': H[({i}, {j})] = {} is not finite", lin.h[(i, j)]));
    }
    let r = &lin.r;
    if let Some(k) = r.iter().position(|v| !v.is_finite()) {
        let (i, j) = (k % r.nrows(), k / r.nrows());
        return Err(format!("measurement '{name}': R[({i}, {j})] = {} is not finite", r[(i, j)]));
    }
    for i in 0..r.nrows() {
        for j in 0..i {
            if (r[(i, j)] - r[(j, i)]).abs() > 1e-12 * (r[(i, i)] * r[(j, j)]).sqrt() {
                return Err(format!("measurement '{name}': R is not symmetric at ({i}, {j})"));
            }
        }
    }
    if r.clone().cholesky().is_none() {
        return Err(format!("measurement '{name}': R is not positive definite: {r}"));
    }
    if let Some(sigma) = expected_sigma {
        if sigma.len() != r.nrows() {
            return Err(format!(
                "measurement '{name}': {} expected σ for an R of dimension {}",
                sigma.len(),
                r.nrows()
            ));
        }
        for i in 0..r.nrows() {
            for j in 0..r.ncols() {
                let want = if i == j { sigma[i] * sigma[i] } else { 0.0 };
                if (r[(i, j)] - want).abs() > 1e-12 * want.abs().max(f64::MIN_POSITIVE) {
                    return Err(format!(
                        "measurement '{name}': R[({i}, {j})] = {:.6e}, the configured σ give {want:.6e}",
                        r[(i, j)]
                    ));
                }
            }
        }
    }
    Ok(())
}

/// `x ⊕ (+ε e_j)` and `x ⊕ (−ε e_j)`; `dx` is a zeroed scratch vector of the layout's dimension
/// and is left zeroed.
fn perturbed<S: ErrorState + Clone>(
    x: &S,
    layout: &StateLayout,
    dx: &mut [f64],
    j: usize,
    eps: f64,
) -> (S, S) {
    let mut xp = x.clone();
    dx[j] = eps;
    xp.inject(layout, dx);
    let mut xm = x.clone();
    dx[j] = -eps;
    xm.inject(layout, dx);
    dx[j] = 0.0;
    (xp, xm)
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
    check_linearization_values(m.name(), &lin, check.expected_sigma.as_deref())?;
    let h_an = full_jacobian(m, layout, &lin);
    for b in m.blocks() {
        let block = layout.block(*b);
        if check.zero_blocks_allowed.contains(&block.name) {
            continue;
        }
        if block.range().all(|c| (0..dim).all(|i| h_an[(i, c)] == 0.0)) {
            return Err(format!(
                "measurement '{}': H is zero over the declared block '{}' (a linearisation that writes nothing agrees with a numerical zero)",
                m.name(),
                block.name
            ));
        }
    }
    let n = layout.dim();
    let mut h_num = DMatrix::zeros(dim, n);
    let mut dx = vec![0.0; n];
    let mut lin_p = Linearization::new(dim, k);
    let mut lin_m = Linearization::new(dim, k);
    for j in 0..n {
        let (block, _) = layout.locate(j).ok_or_else(|| format!("component {j} outside the layout"))?;
        let eps = check.step_for(&block.name);
        let (xp, xm) = perturbed(x, layout, &mut dx, j, eps);
        m.linearize(&xp, &mut lin_p).map_err(|e| format!("linearize at +ε failed: {e}"))?;
        m.linearize(&xm, &mut lin_m).map_err(|e| format!("linearize at −ε failed: {e}"))?;
        if lin_p.residual.iter().chain(lin_m.residual.iter()).any(|v| !v.is_finite()) {
            return Err(format!(
                "measurement '{}': the residual is not finite at ±ε in block '{}'",
                m.name(),
                block.name
            ));
        }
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
            if (a - nu).abs().partial_cmp(&tol).is_none_or(|o| o == std::cmp::Ordering::Greater) {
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

/// Checks the sign convention of a staged measurement independently of H: `m` must be staged
/// with a datum computed by hand as z = h(`truth`); then the residual at the truth must be
/// below `atol` (each component) and, at x̂ = truth ⊕ δx, equal −H(truth)·δx to within
/// `rtol`·|H·δx| + `atol` (first order: x_true = x̂ ⊕ (−δx)). A residual with the wrong sign of
/// a term (say the lever arm), even when H has the same wrong sign, fails the first check; an
/// H whose sign disagrees with the residual fails the second. Returns the residual at truth ⊕
/// δx.
pub fn check_truth_perturbation<S: ErrorState + Clone>(
    m: &dyn Measurement<S>,
    layout: &StateLayout,
    truth: &S,
    dx: &[f64],
    rtol: f64,
    atol: f64,
) -> Result<nalgebra::DVector<f64>, String> {
    let dim = m.dim();
    let k: usize = m.blocks().iter().map(|b| layout.block(*b).dim).sum();
    let mut lin = Linearization::new(dim, k);
    m.linearize(truth, &mut lin).map_err(|e| format!("measurement '{}': linearize failed: {e}", m.name()))?;
    check_linearization_values(m.name(), &lin, None)?;
    for i in 0..dim {
        let r = lin.residual[i];
        if r.abs().partial_cmp(&atol).is_none_or(|o| o == std::cmp::Ordering::Greater) {
            return Err(format!(
                "measurement '{}': residual[{i}] = {r:.6e} at the truth (z = h(truth) staged), not 0",
                m.name()
            ));
        }
    }
    let h = full_jacobian(m, layout, &lin);
    let mut x = truth.clone();
    x.inject(layout, dx);
    let mut lin_x = Linearization::new(dim, k);
    m.linearize(&x, &mut lin_x).map_err(|e| format!("measurement '{}': linearize failed: {e}", m.name()))?;
    let predicted = -(&h * nalgebra::DVector::from_column_slice(dx));
    let scale = predicted.norm();
    for i in 0..dim {
        let (got, want) = (lin_x.residual[i], predicted[i]);
        let tol = atol + rtol * scale;
        if (got - want).abs().partial_cmp(&tol).is_none_or(|o| o == std::cmp::Ordering::Greater) {
            return Err(format!(
                "measurement '{}': at truth ⊕ δx residual[{i}] = {got:.6e}, −H·δx = {want:.6e} (tolerance {tol:.1e})",
                m.name()
            ));
        }
    }
    Ok(lin_x.residual)
}

/// Step sizes, interval and tolerances of a process-model Jacobian check
/// ([`check_process_jacobian`]).
///
/// An entry (i, j) passes when |F_an − F_num| ≤ atol + rtol·max(|F_an|, |F_num|) +
/// resolution(block of i) / (ε_j · dt). The last term is the round-off floor of the numerical
/// derivative: a propagated state is only known to its block's `resolution` (e.g. ≈ 1e-9 m for
/// a latitude/longitude in f64), and the difference is divided by ε_j·dt.
#[derive(Debug, Clone)]
pub struct ProcessCheck {
    /// Perturbation per block name (block units); blocks not listed use `default_step`.
    pub steps: Vec<(String, f64)>,
    /// Default perturbation.
    pub default_step: f64,
    /// Length of the propagation interval used (s); a longer input is cut to it with
    /// [`IntervalInput::split_at`], a shorter one is used as it is. Short intervals keep the
    /// O(dt²) terms that a first-order Φ = I + F·dt leaves out small; they are removed to first
    /// order anyway by Richardson extrapolation over dt and dt/2.
    pub dt_s: f64,
    /// Round-off resolution of a propagated block (block units), per row block name; blocks not
    /// listed use `default_resolution`.
    pub resolution: Vec<(String, f64)>,
    /// Default resolution.
    pub default_resolution: f64,
    /// Relative tolerance.
    pub rtol: f64,
    /// Absolute tolerance (units of F: row-block units per column-block unit per second).
    pub atol: f64,
    /// (row block, column block) pairs that are not compared, e.g. the −1/τ diagonal of a
    /// Gauss–Markov block whose nominal value the process model holds constant (the error
    /// model's decay is a statistical model, not a derivative of the nominal propagation).
    pub skip: Vec<(String, String)>,
    /// Gauss–Markov blocks and their correlation times τ (s): the nominal propagation holds
    /// such a block constant, so its numerical F is zero, and the (block, block) entries of
    /// the analytic F are compared with −I/τ instead (the decay is a statistical model, not
    /// a derivative of the nominal propagation; a wrong sign or factor of the decay fails).
    pub decay: Vec<(String, f64)>,
}

impl Default for ProcessCheck {
    fn default() -> Self {
        Self {
            steps: Vec::new(),
            default_step: 1e-6,
            dt_s: 1e-3,
            resolution: Vec::new(),
            default_resolution: 1e-15,
            rtol: 1e-4,
            atol: 1e-9,
            skip: Vec::new(),
            decay: Vec::new(),
        }
    }
}

impl ProcessCheck {
    /// Sets the step of a block.
    pub fn with_step(mut self, block: &str, step: f64) -> Self {
        self.steps.push((block.to_string(), step));
        self
    }

    /// Sets the resolution of a block.
    pub fn with_resolution(mut self, block: &str, resolution: f64) -> Self {
        self.resolution.push((block.to_string(), resolution));
        self
    }

    /// Excludes the entries of the (row block, column block) pair from the comparison.
    pub fn skipping(mut self, row_block: &str, col_block: &str) -> Self {
        self.skip.push((row_block.to_string(), col_block.to_string()));
        self
    }

    /// Declares `block` a Gauss–Markov block of correlation time `tau_s`: its diagonal block
    /// of F must be −I/τ.
    pub fn with_decay(mut self, block: &str, tau_s: f64) -> Self {
        self.decay.push((block.to_string(), tau_s));
        self
    }

    fn decay_of(&self, row: &str, col: &str) -> Option<f64> {
        if row != col {
            return None;
        }
        self.decay.iter().find(|(b, _)| b == row).map(|(_, t)| *t)
    }

    fn step_for(&self, block: &str) -> f64 {
        self.steps.iter().find(|(b, _)| b == block).map(|(_, s)| *s).unwrap_or(self.default_step)
    }

    fn resolution_for(&self, block: &str) -> f64 {
        self.resolution.iter().find(|(b, _)| b == block).map(|(_, s)| *s).unwrap_or(self.default_resolution)
    }

    fn skipped(&self, row: &str, col: &str) -> bool {
        self.skip.iter().any(|(r, c)| r == row && c == col)
    }
}

/// Numerical F of one interval: columns of (x(dt; x ⊕ εe_j) ⊖ x(dt; x ⊕ −εe_j)) / 2ε, minus I,
/// divided by dt; also returns the analytic F = (Φ − I)/dt of the unperturbed propagation.
fn numerical_f<S, P>(
    process: &P,
    layout: &StateLayout,
    x: &S,
    input: &P::Input,
    check: &ProcessCheck,
) -> Result<(DMatrix<f64>, DMatrix<f64>, f64), String>
where
    S: ErrorState + Clone,
    P: ProcessModel<S> + Clone,
{
    let n = layout.dim();
    let dt = input.end_time() - input.start_time();
    let mut tr = Transition::new(n);
    let propagate = |x0: &S, tr: &mut Transition| -> Result<S, String> {
        let mut p = process.clone();
        let mut x1 = x0.clone();
        p.propagate(&mut x1, input, tr).map_err(|e| format!("propagation failed: {e}"))?;
        Ok(x1)
    };
    let x_ref = propagate(x, &mut tr)?;
    let f_an = (&tr.phi - DMatrix::identity(n, n)) / dt;
    let mut scratch = Transition::new(n);
    let mut dx = vec![0.0; n];
    let (mut dp, mut dm) = (vec![0.0; n], vec![0.0; n]);
    let mut f_num = DMatrix::zeros(n, n);
    for j in 0..n {
        let (block, _) = layout.locate(j).ok_or_else(|| format!("component {j} outside the layout"))?;
        let eps = check.step_for(&block.name);
        let (xp, xm) = perturbed(x, layout, &mut dx, j, eps);
        let (xp, xm) = (propagate(&xp, &mut scratch)?, propagate(&xm, &mut scratch)?);
        xp.difference(layout, &x_ref, &mut dp);
        xm.difference(layout, &x_ref, &mut dm);
        for i in 0..n {
            let phi_ij = (dp[i] - dm[i]) / (2.0 * eps);
            f_num[(i, j)] = (phi_ij - if i == j { 1.0 } else { 0.0 }) / dt;
        }
    }
    Ok((f_an, f_num, dt))
}

/// Checks a process model's Φ at `x` for one interval of `input` (cut to `check.dt_s`) against
/// central differences of the nominal propagation through the retraction and its inverse.
///
/// The model's F_an = (Φ − I)/dt is compared with F_num, the Richardson extrapolation
/// 2·F_num(dt/2) − F_num(dt) of the numerical (Φ_num − I)/dt, which removes the first-order
/// (F²·dt/2, time variation inside the interval) terms that Φ ≈ I + F·dt leaves out. Both are
/// evaluated at the same state, so F is compared, not Φ. A wrong sign, a missing term or a
/// coupling the model leaves out fails with a message naming the row and column blocks and the
/// entry. Returns the numerical F on success.
pub fn check_process_jacobian<S, P>(
    process: &P,
    layout: &StateLayout,
    x: &S,
    input: &P::Input,
    check: &ProcessCheck,
) -> Result<DMatrix<f64>, String>
where
    S: ErrorState + Clone,
    P: ProcessModel<S> + Clone,
{
    let (t0, t1) = (input.start_time(), input.end_time());
    if t1.partial_cmp(&t0) != Some(std::cmp::Ordering::Greater) {
        return Err(format!("the input interval [{t0}, {t1}] is empty"));
    }
    let full = if t1 - t0 > check.dt_s * (1.0 + 1e-9) { input.split_at(t0 + check.dt_s).0 } else { *input };
    let half = full.split_at(full.start_time() + 0.5 * (full.end_time() - full.start_time())).0;
    let (f_an, f_full, dt) = numerical_f(process, layout, x, &full, check)?;
    let (_, f_half, _) = numerical_f(process, layout, x, &half, check)?;
    let f_num = 2.0 * f_half - f_full;
    let n = layout.dim();
    for j in 0..n {
        let (cb, cc) = layout.locate(j).ok_or_else(|| format!("component {j} outside the layout"))?;
        let eps = check.step_for(&cb.name);
        for i in 0..n {
            let (rb, rc) = layout.locate(i).ok_or_else(|| format!("component {i} outside the layout"))?;
            if check.skipped(&rb.name, &cb.name) {
                continue;
            }
            let (a, mut nu) = (f_an[(i, j)], f_num[(i, j)]);
            if let Some(tau) = check.decay_of(&rb.name, &cb.name) {
                nu = if rc == cc { -1.0 / tau } else { 0.0 };
            }
            // Round-off floor: the half interval's difference, amplified ×2 by the extrapolation
            // and ×2 by its shorter interval, dominates.
            let floor = 6.0 * check.resolution_for(&rb.name) / (eps * dt);
            let tol = check.atol + check.rtol * a.abs().max(nu.abs()) + floor;
            if (a - nu).abs().partial_cmp(&tol).is_none_or(|o| o == std::cmp::Ordering::Greater) {
                return Err(format!(
                    "process model: F[{}, {}] entry ({rc}, {cc}) (state indices {i}, {j}): analytic {a:.6e}, numerical {nu:.6e} (tolerance {tol:.1e})",
                    rb.name, cb.name
                ));
            }
        }
    }
    Ok(f_num)
}
