//! The paper's two environments, which name matching parameter sets across stages, and
//! the paper's tank rig.

use crate::error::FieldError;

/// Where the paper's parameters were tuned.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Environment {
    /// The test tank (clear water).
    Tank,
    /// The marina (turbid water).
    Marina,
}

impl Environment {
    /// Parses "tank" or "marina"; `what` names the parameter set in the error.
    pub fn parse(what: &'static str, name: &str) -> Result<Self, FieldError> {
        match name {
            "tank" => Ok(Self::Tank),
            "marina" => Ok(Self::Marina),
            other => Err(FieldError::new(
                what,
                "preset",
                format_args!("must be \"tank\" or \"marina\", got {other:?}"),
            )),
        }
    }
}

/// The paper's tank rig, as shipped in `deploy/rigs/tank.toml`.
pub const TANK_RIG: &str = include_str!("../../../deploy/rigs/tank.toml");

/// [`TANK_RIG`], read.
pub fn tank_rig() -> crate::sensors::VehicleRig {
    crate::sensors::VehicleRig::parse_toml(TANK_RIG, "deploy/rigs/tank.toml")
        .expect("the shipped rig is valid (tested)")
}
