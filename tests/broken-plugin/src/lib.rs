//! A test fixture: a plug-in from a user crate with a deliberately wrong Jacobian. It registers
//! itself with `register_measurement!` and is listed nowhere; `tests/registry_unlisted_plugin.rs`
//! links this crate (`use navfuse_broken_plugin as _;`) and asserts that the registry check
//! finds it and fails it.

use estimator_core::{BlockId, Linearization, Measurement, MeasurementError, StateLayout};
use ins_models::state::{names, InsState};
use serde::{Deserialize, Serialize};

/// "The vertical velocity is zero" (z = 0, h(x) = v_D, y = −v̂_D) with the sign of H flipped:
/// the right H is +1 over the down component of `vel` (v ← v + δv); this one says −1.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BrokenVerticalVelocity {
    /// 1σ of the vertical velocity (m/s).
    #[serde(default = "default_std")]
    pub std_mps: f64,
    #[serde(skip)]
    blocks: Vec<BlockId>,
}

fn default_std() -> f64 {
    0.1
}

impl Measurement<InsState> for BrokenVerticalVelocity {
    fn name(&self) -> &str {
        "broken_vertical_velocity"
    }

    fn dim(&self) -> usize {
        1
    }

    fn bind(&mut self, layout: &StateLayout) -> Result<(), MeasurementError> {
        self.blocks = vec![layout.require(names::VEL)?];
        Ok(())
    }

    fn blocks(&self) -> &[BlockId] {
        &self.blocks
    }

    fn prepare(&mut self, _t_s: f64, _tol_s: f64, _x: &InsState) -> bool {
        true
    }

    fn linearize(&self, x: &InsState, lin: &mut Linearization) -> Result<(), MeasurementError> {
        lin.residual[0] = -x.pva.vel_n.z;
        lin.h[(0, 0)] = 0.0;
        lin.h[(0, 1)] = 0.0;
        lin.h[(0, 2)] = -1.0; // deliberately wrong: ∂v_D/∂δv_D = +1
        lin.set_r_diagonal(&[self.std_mps]);
        Ok(())
    }
}

measurements::register_measurement! {
    name: "broken_vertical_velocity",
    example: "broken_vertical_velocity: { std_mps: 0.1 }",
    impl InsMeasurement for BrokenVerticalVelocity {}
}
