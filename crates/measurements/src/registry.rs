//! The self-registration of measurement plug-ins: [`register_measurement!`](crate::register_measurement)
//! registers a plug-in for scenario files (typetag, by its YAML name) and in an inventory of
//! [`Registration`]s (the `inventory` crate) together with an example configuration and the
//! synthetic data its Jacobian check runs on.
//!
//! Everything that enumerates plug-ins — `navfuse measurements`, the registry Jacobian check
//! ([`crate::testing::check_registry`]) — walks [`registered`], so a plug-in of this crate and a
//! plug-in of a user crate that is linked into the binary are covered alike, with nobody listing
//! them. (A crate that nothing references is not linked: a user binary names its plug-in crates
//! with `use my_plugins as _;`.)

use crate::synthetic::SyntheticCase;
use crate::SensorData;

/// One registered measurement plug-in (created by [`register_measurement!`](crate::register_measurement)).
#[derive(Debug)]
pub struct Registration {
    /// The YAML name (`measurements: [- <name>: {...}]`).
    pub name: &'static str,
    /// An example entry of a scenario's `measurements:` list, e.g. `nhc: { std_mps: [0.1, 0.1] }`;
    /// it must load, validate and fire on the synthetic data (the registry check runs it).
    pub example_yaml: &'static str,
    /// The synthetic sensor data of its Jacobian check at a random state
    /// ([`crate::testing::synthetic_sensor_data`] unless the registration gives its own).
    pub synthetic_data: fn(&SyntheticCase) -> SensorData,
    /// The module that registered it (`module_path!()`, e.g. `measurements::nhc`).
    pub module: &'static str,
}

inventory::collect!(Registration);

/// Every registered plug-in linked into this program, sorted by name.
pub fn registered() -> Vec<&'static Registration> {
    let mut all: Vec<&'static Registration> = inventory::iter::<Registration>.into_iter().collect();
    all.sort_by(|a, b| a.name.cmp(b.name).then(a.module.cmp(b.module)));
    all
}

/// The registration of `name`, if one is linked.
pub fn find(name: &str) -> Option<&'static Registration> {
    inventory::iter::<Registration>.into_iter().find(|r| r.name == name)
}

/// Not public API: the crates the registration macro expands to.
#[doc(hidden)]
pub mod __private {
    pub use inventory;
    pub use typetag;
}

/// Registers a measurement plug-in for scenario files and in the [`registry`](crate::registry):
/// wrap the `impl InsMeasurement for T { … }` block (it may be empty) and give the YAML name
/// and an example configuration.
///
/// ```ignore
/// measurements::register_measurement! {
///     name: "my_constraint",
///     example: "my_constraint: { std_m: 0.5 }",
///     impl InsMeasurement for MyConstraint {
///         fn validate(&self) -> Result<(), String> { measurements::validate_positive("std_m", self.std_m) }
///     }
/// }
/// ```
///
/// An optional `synthetic_data: path::to_fn,` (a `fn(&SyntheticCase) -> SensorData`) after the
/// example gives a plug-in that reads other data its own data for the Jacobian check. The
/// expansion names `typetag` and `inventory` through this crate: the user crate needs neither.
#[macro_export]
macro_rules! register_measurement {
    (
        name: $name:literal,
        example: $example:expr,
        $(synthetic_data: $synthetic:expr,)?
        impl InsMeasurement for $ty:ty { $($body:tt)* }
    ) => {
        const _: () = {
            use $crate::registry::__private::typetag;
            #[typetag::serde(name = $name)]
            impl $crate::InsMeasurement for $ty {
                $($body)*
            }
            $crate::registry::__private::inventory::submit! {
                $crate::registry::Registration {
                    name: $name,
                    example_yaml: $example,
                    synthetic_data: $crate::register_measurement!(@data $($synthetic)?),
                    module: ::core::module_path!(),
                }
            }
        };
    };
    (@data) => { $crate::testing::synthetic_sensor_data };
    (@data $synthetic:expr) => { $synthetic };
}
