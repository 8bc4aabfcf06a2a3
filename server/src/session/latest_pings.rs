//! The newest ping of each of a vehicle's sonars, as it came: what a live viewer shows
//! (Foxglove's sonar images). Kept behind an `Arc`, so a reader takes it without a copy.

use std::sync::Arc;

use seamap_core::sensors::{SonarPing, SonarRole};

/// A vehicle's newest pings.
#[derive(Debug, Clone, Default)]
pub struct LatestPings {
    horizontal: Option<Arc<SonarPing>>,
    vertical: Option<Arc<SonarPing>>,
}

impl LatestPings {
    /// The newest ping of the sonar, if one came.
    pub fn get(&self, role: SonarRole) -> Option<Arc<SonarPing>> {
        match role {
            SonarRole::Horizontal => self.horizontal.clone(),
            SonarRole::Vertical => self.vertical.clone(),
        }
    }

    /// A ping the vehicle's pipeline took.
    pub(super) fn set(&mut self, role: SonarRole, ping: Arc<SonarPing>) {
        match role {
            SonarRole::Horizontal => self.horizontal = Some(ping),
            SonarRole::Vertical => self.vertical = Some(ping),
        }
    }
}
