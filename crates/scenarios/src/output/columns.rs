//! The description of the state vector the writers need: block names, sizes and print units.

use serde::{Deserialize, Serialize};

/// What a writer needs to know about the state vector to label and scale the σ columns.
///
/// Blocks are listed in the filter's layout order (the order of `SolutionRecord::sigma`). The
/// PVA blocks are recognised by their names `pos`, `vel` and `att`; every other block also has
/// nominal values (`SolutionRecord::extra_values`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StateColumns {
    /// The blocks, in layout order.
    pub blocks: Vec<BlockColumns>,
}

/// One block of the error state.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BlockColumns {
    /// `"pos"`, `"vel"`, `"att"`, `"gyro_bias"`, `"accel_bias"`, `"gyro_scale"`,
    /// `"accel_scale"`, … (used in the CSV column names).
    pub name: String,
    /// Number of states in the block.
    pub dim: usize,
    /// The unit its values and σ are printed in.
    pub unit: OutputUnit,
}

/// The printed unit of a block (values are SI inside, converted by [`OutputUnit::scale`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum OutputUnit {
    /// m → m.
    Metre,
    /// m/s → m/s.
    MetrePerSecond,
    /// rad → deg.
    RadianAsDeg,
    /// rad/s → deg/h.
    RadPerSecAsDegPerHour,
    /// m/s² → mGal (1 mGal = 10⁻⁵ m/s²).
    MPerS2AsMilliGal,
    /// 1 → ppm.
    UnitlessAsPpm,
    /// s → s.
    Second,
    /// Printed as is.
    Unitless,
}

/// The names of the blocks that make up the PVA part of the state.
pub const PVA_BLOCK_NAMES: [&str; 3] = ["pos", "vel", "att"];

impl OutputUnit {
    /// Factor from the SI value to the printed value.
    pub fn scale(self) -> f64 {
        match self {
            OutputUnit::Metre | OutputUnit::MetrePerSecond | OutputUnit::Second | OutputUnit::Unitless => 1.0,
            OutputUnit::RadianAsDeg => ins_models::units::DEG_PER_RAD,
            OutputUnit::RadPerSecAsDegPerHour => ins_models::units::DEG_PER_RAD * 3600.0,
            OutputUnit::MPerS2AsMilliGal => 1e5,
            OutputUnit::UnitlessAsPpm => 1e6,
        }
    }

    /// Human-readable unit label (`"deg/h"`).
    pub fn label(self) -> &'static str {
        match self {
            OutputUnit::Metre => "m",
            OutputUnit::MetrePerSecond => "m/s",
            OutputUnit::RadianAsDeg => "deg",
            OutputUnit::RadPerSecAsDegPerHour => "deg/h",
            OutputUnit::MPerS2AsMilliGal => "mGal",
            OutputUnit::UnitlessAsPpm => "ppm",
            OutputUnit::Second => "s",
            OutputUnit::Unitless => "",
        }
    }

    /// Unit suffix of a CSV column name (`"deg_per_h"`; empty for [`OutputUnit::Unitless`]).
    pub fn csv_suffix(self) -> &'static str {
        match self {
            OutputUnit::Metre => "m",
            OutputUnit::MetrePerSecond => "mps",
            OutputUnit::RadianAsDeg => "deg",
            OutputUnit::RadPerSecAsDegPerHour => "deg_per_h",
            OutputUnit::MPerS2AsMilliGal => "mgal",
            OutputUnit::UnitlessAsPpm => "ppm",
            OutputUnit::Second => "s",
            OutputUnit::Unitless => "",
        }
    }

    /// Decimals printed for values and σ in this unit.
    pub fn decimals(self) -> usize {
        match self {
            OutputUnit::Metre | OutputUnit::MetrePerSecond => 4,
            OutputUnit::RadianAsDeg => 6,
            OutputUnit::RadPerSecAsDegPerHour => 4,
            OutputUnit::MPerS2AsMilliGal | OutputUnit::UnitlessAsPpm => 3,
            OutputUnit::Second => 6,
            OutputUnit::Unitless => 9,
        }
    }
}

impl BlockColumns {
    /// A block description.
    pub fn new(name: impl Into<String>, dim: usize, unit: OutputUnit) -> Self {
        Self { name: name.into(), dim, unit }
    }

    /// True for the `pos`, `vel` and `att` blocks.
    pub fn is_pva(&self) -> bool {
        PVA_BLOCK_NAMES.contains(&self.name.as_str())
    }

    /// Name of axis `i` in column names: `n/e/d` for `pos`/`vel`, `roll/pitch/yaw` for `att`,
    /// `pitch/yaw` for the NHC mount misalignment (`nhc_mount`), `x/y/z` for other 3-blocks,
    /// nothing for scalars, the index otherwise.
    pub fn axis_name(&self, i: usize) -> String {
        const NED: [&str; 3] = ["n", "e", "d"];
        const RPY: [&str; 3] = ["roll", "pitch", "yaw"];
        const XYZ: [&str; 3] = ["x", "y", "z"];
        match (self.name.as_str(), self.dim) {
            ("pos" | "vel", 3) => NED[i.min(2)].to_string(),
            ("att", 3) => RPY[i.min(2)].to_string(),
            (measurements::nhc::MOUNT_BLOCK, 2) => RPY[1 + i.min(1)].to_string(),
            (_, 1) => String::new(),
            (_, 3) => XYZ[i.min(2)].to_string(),
            _ => i.to_string(),
        }
    }

    /// Column name `{prefix}{name}_{axis}_{unit}` of axis `i` (empty parts left out).
    pub fn column_name(&self, prefix: &str, i: usize) -> String {
        let mut s = format!("{prefix}{}", self.name);
        let axis = self.axis_name(i);
        if !axis.is_empty() {
            s.push('_');
            s.push_str(&axis);
        }
        let unit = self.unit.csv_suffix();
        if !unit.is_empty() {
            s.push('_');
            s.push_str(unit);
        }
        s
    }
}

impl StateColumns {
    /// A description from its blocks.
    pub fn new(blocks: Vec<BlockColumns>) -> Self {
        Self { blocks }
    }

    /// The 9 PVA states: `pos` (m), `vel` (m/s), `att` (φ, printed in deg).
    pub fn pva() -> Self {
        Self::new(vec![
            BlockColumns::new("pos", 3, OutputUnit::Metre),
            BlockColumns::new("vel", 3, OutputUnit::MetrePerSecond),
            BlockColumns::new("att", 3, OutputUnit::RadianAsDeg),
        ])
    }

    /// The KF-GINS 21-state layout: PVA, gyro bias (deg/h), accel bias (mGal), gyro scale
    /// (ppm), accel scale (ppm).
    pub fn kf_gins_21() -> Self {
        let mut c = Self::pva();
        c.blocks.extend([
            BlockColumns::new("gyro_bias", 3, OutputUnit::RadPerSecAsDegPerHour),
            BlockColumns::new("accel_bias", 3, OutputUnit::MPerS2AsMilliGal),
            BlockColumns::new("gyro_scale", 3, OutputUnit::UnitlessAsPpm),
            BlockColumns::new("accel_scale", 3, OutputUnit::UnitlessAsPpm),
        ]);
        c
    }

    /// Total number of error states (length of `SolutionRecord::sigma`).
    pub fn total_dim(&self) -> usize {
        self.blocks.iter().map(|b| b.dim).sum()
    }

    /// Number of nominal values of the non-PVA blocks (length of
    /// `SolutionRecord::extra_values`).
    pub fn extra_dim(&self) -> usize {
        self.blocks.iter().filter(|b| !b.is_pva()).map(|b| b.dim).sum()
    }
}
